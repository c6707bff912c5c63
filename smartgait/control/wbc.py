"""The Whole-Body Controller: one small dense QP per tick over accelerations and contact
forces, the joint torques recovered from the dynamics."""

from __future__ import annotations

import math
import time

import numpy as np
from pydrake.common.value import AbstractValue

from smartgait.control.body_planner import BODY_REFERENCE_SIZE
from smartgait.control.qp_workspace import DaqpWorkspace
from smartgait.control.static_support import make_control_plant
from smartgait.control.wbc_qp import WbcProblem, WbcQp, WbcWeights
from smartgait.gait.swing_planner import FOOT_REFERENCE_SIZE
from smartgait.geometry import orientation_error
from smartgait.messages import BODY_STATE_SIZE, GaitRhythm, WbcStatus
from smartgait.robot.all_legs import FloatingBaseFeet
from smartgait.robot.description import RobotDescription
from smartgait.scenario import ControllerConfig
from smartgait.timing import TimedLeafSystem

FRICTION_MARGIN = 0.8
"""The QP's friction pyramid uses this share of the ground's friction coefficient."""
MAX_FORCE_PER_WEIGHT = 2.0
"""A foot's normal force is bounded by this many times the robot's weight."""
TOUCH_DOWN_RAMP = 0.03
"""A foot's force bound ramps up over this long after touch-down [s]."""
SLIP_SPEED = 0.3
"""[m/s] A stance foot moving horizontally faster than this (the estimate: body twist and
joint speeds) is slipping: a foot dragged over the ground, not one the ground holds.
Walking's stance feet stay below 0.05 m/s; a foot pulled with 60 N moves at 1-3 m/s."""
SLIP_END_SPEED = 0.05
"""[m/s] A slipping foot counts as held by the ground again once slower than this."""
SLIP_SETTLE_TIME = 0.05
"""[s] A foot that touched down less than this long ago is not judged: it is still
settling from its swing."""
HOLD_STIFFNESS = 1500.0
"""[N/m] A slipping foot's hold: the force pulling it back to its foothold per metre
away (60 N at 4 cm). Stiffer (6000 N/m) tipped the robot over under a 60 N drag."""
HOLD_DAMPING = 60.0
"""[N s/m] The hold's damping on the foot's velocity."""
MIN_HELD_STANCE = 3
"""A slipping foot leaves the stance set only while at least this many others stand."""
CONTACT_DAMPING = 20.0
"""Stance feet: commanded foot acceleration = -this x foot velocity [1/s]."""
FORCE_ESTIMATE_BANDWIDTH = 100.0
"""[1/s] The foot force estimate's low-pass filter (a 10 ms time constant)."""
JOINT_LIMIT_MARGIN = 0.03
"""[rad] A leg with a joint this near its limit keeps its last force estimate: the
limit's reaction is a generalized force the estimate would take for its foot's (a
shank swung against its limit read 800 N on a foot in the air)."""
MIN_LEG_JACOBIAN_SINGULAR_VALUE = 0.01
"""[m] A leg whose 3 x 3 foot Jacobian block may have a smallest singular value below
this (by a lower bound on it, 2 |det| / |B|_F^2) keeps its last force estimate: a
torque error of 0.1 N m would read as 10 N and more (a leg folded to a shank angle of
2.65 rad comes down to 1e-5 m; 0.07 m standing)."""

# The status vector's entries, by position: looked up by name once, written directly (the
# namedview's attribute access cost more than the rest of the status handling).
_SOLVED, _FAILED_SOLVES, _CONSECUTIVE_FAILURES, _SOLVE_TIME, _SLIPPING_FEET = (
    WbcStatus.get_fields().index(name)
    for name in (
        "solved",
        "failed_solves",
        "consecutive_failures",
        "solve_time_s",
        "slipping_feet",
    )
)


class WholeBodyController(TimedLeafSystem):
    """Floating-base whole-body control as one QP per tick, over accelerations and contact
    forces only; the joint torques follow from the joint rows of the dynamics.

    Decision variables: generalized accelerations vdot (nv) and a contact force per foot
    (3 per leg, WCS). With M vdot + C v = tau_g + B tau + sum J_i^T f_i, the six
    floating-base rows are equality constraints and the joint rows give the torques,
    tau = M_j vdot + h_j - J_j^T f, so the torque limits and the torque costs are written
    on (vdot, f) (smartgait.control.wbc_qp: the formulation, and the larger one with the
    torques as variables that it replaced and is checked against). Stance feet do not
    accelerate (with a damping term on their velocity); friction pyramid (FRICTION_MARGIN
    x mu); normal force between min_normal_force and a bound that ramps up after
    touch-down; swinging feet carry no force. Costs: body pose and twist tracking (PD to
    the body reference), swing-foot tracking (PD to the foot reference plus its
    acceleration), a small regularization on accelerations, forces and torques, and the
    extra torque weight. Any subset of legs may be in stance.

    A swinging foot's force is no variable: the QP's size follows the number of stance
    legs k (24 + 3k variables, 6 + 3k equalities, 4k + 18 inequalities and k bounds for
    LittleStrong: 33 variables on a tripod). One QP's arrays and one solver workspace
    per k are allocated at construction and written in place every tick; DAQP (a dense
    dual active-set solver, qp_workspace.DaqpWorkspace) solves it, starting from the
    active set of the last solve of the same size.

    A stance foot that slips (SLIP_SPEED: a dragged foot) is no rigid contact: while
    MIN_HELD_STANCE others stand it leaves the stance set for the tick, and its leg's
    joints hold it, pulling it back across the ground to its foothold (HOLD_STIFFNESS,
    HOLD_DAMPING; the pull's reaction on the body enters the floating-base rows), with
    the hold's torques added to the QP's within the motors' limits. Whether a foot slips
    is discrete state (hysteresis between SLIP_SPEED and SLIP_END_SPEED); ``status``
    counts the held feet. The holds' torques are added after the solve, so the QP's
    torque limits do not see them: where the sum passes a motor's limit the clip weakens
    the hold below the reaction the QP planned for.

    A failed solve never raises: the torque output holds the last good torques, and the
    ``status`` (WbcStatus) says the solve failed and how many times in a row; what to do
    about it is the supervisor's decision (smartgait.control.supervisor).

    Inputs use the estimate, never the ground truth. Outputs are discrete state.

    ::

                                 +---------------------+
        body_state (13) -------->|                     |
        body_reference (12) ---->|                     |
        joint_position (18) ---->|                     |--> joint_torque_commanded (18)
        joint_velocity (18) ---->| WholeBodyController |--> status (WbcStatus)
        rhythm ----------------->|                     |
        foot_reference (9xlegs)->|                     |--> foot_force_estimate
        active (1, optional) --->|                     |    (3 x legs)
        joint_torque_measured -->|                     |
          (18, optional)         +---------------------+

    While ``active`` is connected and 0 (the safety supervisor has the joints: damping
    or a re-stand) no QP is solved and the torque output holds; the solve time status is
    0. That keeps a robot lying in damping from slowing the controller down.

    ``foot_force_estimate``: each foot's ground force [N] (WCS, 3 per leg), estimated
    from ``joint_torque_measured`` and the dynamics every tick the WBC is active (see
    _estimate_foot_forces; it holds otherwise, and stays zero with the torques
    unconnected). Nothing in the controller acts on it yet: it is there for the logs and
    for contact-aware control (within a few newtons of the ground truth over a walk,
    with a 10 ms lag: tests/test_walking.py).

    Scratch space lives in the system, not in the Context: the control plant's context,
    the QPs' arrays and the solver workspaces. Each tick overwrites what it reads of it,
    so no tick's result depends on another through it (the solver's starting active set
    changes how fast it finds the one optimum of a strictly convex QP, not which); but one
    instance must not update two contexts at once from different threads.

    ``problem_log``: set it to a list and every tick that builds a QP appends a copy of
    its WbcProblem (diagrams/wbc_solver_benchmark.py records a walk's QPs with it).
    """

    def __init__(self, robot: RobotDescription, config: ControllerConfig, friction: float):
        super().__init__()
        self.set_name("whole_body_controller")
        self.robot = robot
        self.config = config
        self._period = 1.0 / config.rate
        plant = make_control_plant(robot)
        self._plant = plant
        instance = plant.GetModelInstanceByName(robot.name)
        body = plant.GetBodyByName("body", instance)
        joints = [plant.GetJointByName(n, instance) for n in robot.joint_names]
        nv = plant.num_velocities()
        nq = plant.num_positions()
        self._nl = nl = len(robot.leg_names)
        nj = robot.num_joints
        # The QP (wbc_qp), the state copied below and the feet's closed-form kinematics
        # (FloatingBaseFeet) assume the plant's layout: the floating base first
        # (quaternion wxyz, position; angular, linear velocity, WCS), then one position
        # and velocity per joint in the robot's joint order, each joint driven by one
        # unit-gain actuator (tau enters the dynamics as B = [0; I]).
        B = plant.MakeActuationMatrix() @ plant.MakeActuatorSelectorMatrix(
            [j.index() for j in joints]
        )
        # Gravity pulls on every body as an upward acceleration g of the whole robot would
        # push on it, so with the base's linear velocity in the WCS (v[3:6]) its
        # generalized force is M[:, 3:6] g: one Drake call fewer each tick. Checked here at
        # a turned standing pose, with the layout.
        self._gravity = plant.gravity_field().gravity_vector().copy()
        context = plant.CreateDefaultContext()
        turned = np.array([0.9, 0.2, -0.3, 0.25]) / np.linalg.norm([0.9, 0.2, -0.3, 0.25])
        plant.SetPositions(context, np.r_[turned, 0.1, -0.2, 0.3, robot.standing_joint_positions()])
        tau_g = plant.CalcGravityGeneralizedForces(context)
        layout_ok = (
            body.floating_positions_start() == 0
            and body.floating_velocities_start_in_v() == 0
            and [j.position_start() for j in joints] == list(range(7, nq))
            and [j.velocity_start() for j in joints] == list(range(6, nv))
            and np.array_equal(B, np.vstack([np.zeros((6, nj)), np.eye(nj)]))
            and np.allclose(
                plant.CalcMassMatrix(context)[:, 3:6] @ self._gravity, tau_g, rtol=0, atol=1e-9
            )
        )
        if not layout_ok:
            raise ValueError(
                f"WholeBodyController: the control plant of {robot.name} does not have the "
                "floating base's coordinates first (its linear velocity in the world frame), "
                "then one per joint in the robot's joint order, each joint driven by its own "
                "unit-gain actuator"
            )
        g = float(np.linalg.norm(self._gravity))
        self._max_force = MAX_FORCE_PER_WEIGHT * robot.total_mass * g
        weights = WbcWeights(
            mu=FRICTION_MARGIN * friction,
            min_normal_force=config.min_normal_force,
            effort_limits=robot.effort_limits,
            body_weight=config.body_weight,
            swing_weight=config.swing_weight,
            regularization=config.regularization,
            torque_weight=config.torque_weight,
        )
        self._problem = WbcProblem(nv, nl)
        self._linear_velocity_columns = self._problem.mass_matrix[:, 3:6]  # a view
        self.qp = WbcQp(nv, nl, weights)
        # One solver workspace per number of stance legs (the QP's size), each starting
        # from its last solve's active set (diagrams/wbc_solver_benchmark.py: a third
        # faster than from the equalities alone, the same solutions).
        self._solvers = [
            DaqpWorkspace(qp.H, qp.g, qp.A, qp.all_lower, qp.all_upper, qp.n_eq, warm_start=True)
            for qp in self.qp.by_count
        ]
        self.problem_log: list[WbcProblem] | None = None
        self._slipping = np.zeros(nl, bool)  # this tick's, from the context's (_update)
        self._hold_torques = np.zeros(nj)
        # The foot force estimate's scratch (_estimate_foot_forces): this tick's values,
        # from and back to the context's state.
        self._forces = np.zeros((nl, 3))
        self._previous_velocity = np.zeros(nv + 1)  # the last tick's v, then 1.0 if set
        self._measured_torque = np.zeros(nj)
        self._has_torque = False
        self._force_alpha = FORCE_ESTIMATE_BANDWIDTH * self._period
        self._force_alpha /= 1.0 + self._force_alpha
        self._joint_lower = robot.position_lower + JOINT_LIMIT_MARGIN
        self._joint_upper = robot.position_upper - JOINT_LIMIT_MARGIN
        self._joint_damping = robot.params.joint_damping
        # Index of each leg's 3 x 3 block of its foot's Jacobian on its own joints,
        # transposed, in the (legs, 3, nv) view of the stacked Jacobian.
        legs = np.arange(nl)[:, None, None]
        self._leg_blocks = (
            legs,
            np.arange(3)[None, None, :],
            6 + 3 * legs + np.arange(3)[None, :, None],
        )

        # Scratch space, written in place each tick (see the class docstring).
        self._plant_context = plant.CreateDefaultContext()
        # The vector inputs in one vector, one after the other: the body state (position,
        # quaternion wxyz, linear velocity, angular velocity), the joint positions and
        # velocities, the body reference (position, roll-pitch-yaw, linear velocity,
        # angular velocity) and the foot reference (see _take_inputs). The plant state
        # x = [quaternion wxyz, position, joints; angular velocity, linear velocity,
        # joints] is taken from it at these entries.
        self._inputs = np.zeros(
            BODY_STATE_SIZE + 2 * nj + BODY_REFERENCE_SIZE + FOOT_REFERENCE_SIZE * nl
        )
        joint_positions, joint_velocities = BODY_STATE_SIZE, BODY_STATE_SIZE + nj
        body_reference = BODY_STATE_SIZE + 2 * nj  # where the body reference starts
        pose, twist = [3, 4, 5, 6, 0, 1, 2], [10, 11, 12, 7, 8, 9]  # of the body state
        self._state_entries = np.r_[
            pose, joint_positions + np.arange(nj), twist, joint_velocities + np.arange(nj)
        ]
        # Foot task: target_i = W_i . [p_ref, v_ref, a_ref, p, v, Jdot v]_i (rows of
        # 3-vectors, WCS): the swing PD and the reference's acceleration for a swinging
        # foot, the damping for a stance foot, both less Jdot v (see _set_foot_targets).
        if FOOT_REFERENCE_SIZE != 9:
            raise ValueError("WholeBodyController reads a foot reference as 3 x 3 per leg")
        self._foot_terms = np.zeros((nl, 6, 3))
        # A stance foot's point is the shank's material point at the ground contact (the
        # sphere rolls, its centre moves): the foot centre plus [0, 0, -radius]; a
        # swinging foot's is its centre (offset scale 0). Their Jacobian is the problem's,
        # their velocity and Jdot v go straight into the foot task's terms.
        self._feet = FloatingBaseFeet(
            robot,
            [0.0, 0.0, -robot.params.foot_radius],
            jacobian=self._problem.foot_jacobian,
            motion=self._foot_terms[:, 4:6].reshape(nl, 6),
        )
        self._state = self._feet.state  # the plant state, read by the feet's update
        self._quaternion, self._base_position = self._state[0:4], self._state[4:7]  # views
        self._foot_reference_values = self._inputs[body_reference + BODY_REFERENCE_SIZE :].reshape(
            nl, 3, 3
        )
        kp, kd = config.swing_kp, config.swing_kd
        swinging = np.array([kp, kd, 1.0, -kp, -kd, -1.0])
        in_stance = np.array([0.0, 0.0, 0.0, 0.0, -CONTACT_DAMPING, -1.0])
        # Every set of stance legs' W, (legs, 1, 6), by the stance mask's bytes.
        self._foot_weights = {}
        for bits in range(2**nl):
            stance = np.array([(bits >> i) & 1 for i in range(nl)], bool)
            weights = np.where(stance[:, None], in_stance, swinging)[:, None, :]
            self._foot_weights[stance.tobytes()] = weights
        # Body task: a PD on the pose and twist errors, in the floating base's velocity
        # order (angular, linear; WCS). Linear in the inputs but for the orientation
        # error: body_target = this @ inputs + orientation_kp * orientation error.
        self._body_gains = np.zeros((6, len(self._inputs)))
        for axis in range(3):
            errors = (  # (target row, the reference's entry, the estimate's entry, gain)
                (axis, body_reference + 9 + axis, 10 + axis, config.orientation_kd),  # w
                (3 + axis, body_reference + axis, axis, config.body_kp[axis]),  # p
                (3 + axis, body_reference + 6 + axis, 7 + axis, config.body_kd[axis]),  # v
            )
            for row, reference, estimate, gain in errors:
                self._body_gains[row, reference] += gain
                self._body_gains[row, estimate] -= gain
        self._orientation_kp = config.orientation_kp
        self._reference_rpy = self._inputs[body_reference + 3 : body_reference + 6]

        self._body_state = self.DeclareVectorInputPort("body_state", BODY_STATE_SIZE)
        self._body_reference = self.DeclareVectorInputPort("body_reference", BODY_REFERENCE_SIZE)
        self._q = self.DeclareVectorInputPort("joint_position", nj)
        self._v = self.DeclareVectorInputPort("joint_velocity", nj)
        self._rhythm = self.DeclareAbstractInputPort("rhythm", AbstractValue.Make(GaitRhythm()))
        self._foot_reference = self.DeclareVectorInputPort(
            "foot_reference", FOOT_REFERENCE_SIZE * nl
        )
        self._active = self.DeclareVectorInputPort("active", 1)
        self._torque_measured = self.DeclareVectorInputPort("joint_torque_measured", nj)
        self._torque = self.DeclareDiscreteState(nj)
        self._status = self.DeclareDiscreteState(len(WbcStatus.get_fields()))
        self._slip_state = self.DeclareDiscreteState(nl)  # 1.0: the foot is slipping
        self._force_estimate = self.DeclareDiscreteState(3 * nl)
        self._velocity_memory = self.DeclareDiscreteState(nv + 1)
        self.DeclareStateOutputPort("joint_torque_commanded", self._torque)
        self.DeclareStateOutputPort("status", self._status)
        self.DeclareStateOutputPort("foot_force_estimate", self._force_estimate)
        self.DeclarePeriodicDiscreteUpdateEvent(self._period, 0.0, self._update)

    # -- the control law -----------------------------------------------------------------
    def _update(self, context, discrete_state) -> None:
        start = time.perf_counter()
        # The update's values start as the current ones (Drake copies them in): the
        # status is changed in place, the torques hold unless a solve replaces them.
        status = discrete_state.get_mutable_vector(self._status).get_mutable_value()
        slip_state = discrete_state.get_mutable_vector(self._slip_state).get_mutable_value()
        memory = discrete_state.get_mutable_vector(self._velocity_memory).get_mutable_value()
        if self._active.HasValue(context) and self._active.Eval(context)[0] < 0.5:
            # Someone else has the joints: no foot is held, none carries over; the force
            # estimate holds, and starts again from the velocity of the WBC's next tick.
            slip_state[:] = 0.0
            memory[-1] = 0.0
            status[_SLIPPING_FEET] = 0.0
            status[_SOLVE_TIME] = 0.0
            return
        self._slipping[:] = slip_state > 0.5
        # The force estimate's state, only with the measured torques (else it stays zero).
        self._has_torque = self._torque_measured.HasValue(context)
        if self._has_torque:
            forces = discrete_state.get_mutable_vector(self._force_estimate).get_mutable_value()
            self._forces.reshape(-1)[:] = forces
            np.copyto(self._previous_velocity, memory)
            np.copyto(self._measured_torque, self._torque_measured.Eval(context))
        try:
            torques = self._solve(context)
        except (RuntimeError, ValueError, np.linalg.LinAlgError):
            # A solver or dynamics error is a failed solve like any other: never let it
            # escape into the simulator and leave the robot without a command.
            torques = None
            self._previous_velocity[-1] = 0.0  # no velocity of this tick to difference
        if torques is not None:
            discrete_state.set_value(self._torque, torques)
            status[_SOLVED], status[_CONSECUTIVE_FAILURES] = 1.0, 0.0
        else:  # the torque output holds the last good torques
            status[_SOLVED] = 0.0
            status[_FAILED_SOLVES] += 1.0
            status[_CONSECUTIVE_FAILURES] += 1.0
        slip_state[:] = self._slipping
        if self._has_torque:
            forces[:] = self._forces.reshape(-1)
            memory[:] = self._previous_velocity
        status[_SLIPPING_FEET] = float(np.count_nonzero(self._slipping))
        status[_SOLVE_TIME] = time.perf_counter() - start

    def _solve(self, context) -> np.ndarray | None:
        """This tick's torques, or None if an input is not finite or the QP failed."""
        if not self._take_inputs(
            self._body_state.Eval(context),
            self._q.Eval(context),
            self._v.Eval(context),
            self._body_reference.Eval(context),
            self._foot_reference.Eval(context),
        ):
            self._previous_velocity[-1] = 0.0  # the next tick has no velocity to difference
            return None
        problem = self._problem
        self._set_dynamics_and_feet(problem, self._rhythm.Eval(context), context.get_time())
        self._estimate_foot_forces(problem)
        self._set_foot_targets(problem)
        self._set_holds(problem)
        self._set_body_target(problem)
        if self.problem_log is not None:
            self.problem_log.append(problem.copy())
        x = self._solvers[self.qp.build(problem).k].solve()
        if x is None:
            return None
        torques = self.qp.torques(x)
        if self._slipping.any():  # the holds' torques, within the motors' limits
            torques += self._hold_torques
            np.clip(torques, -self.robot.effort_limits, self.robot.effort_limits, out=torques)
        return torques

    def _take_inputs(self, body, q_joint, v_joint, body_reference, foot_reference) -> bool:
        """Copies the inputs into the input vector and sets the control plant at the
        estimate (body pose and twist, joints); False, and the plant left as it was, if
        an entry is not finite."""
        inputs, x = self._inputs, self._state
        np.concatenate((body, q_joint, v_joint, body_reference, foot_reference), out=inputs)
        # A finite sum means all entries finite (a NaN or an infinity stays in the sum;
        # finite entries large enough to overflow it are no state to control from either).
        if not math.isfinite(inputs.sum()):
            return False
        np.take(inputs, self._state_entries, out=x)
        quaternion = self._quaternion
        w, qx, qy, qz = quaternion.tolist()
        norm = math.sqrt(w * w + qx * qx + qy * qy + qz * qz)
        if norm == 0.0:
            quaternion[:] = (1.0, 0.0, 0.0, 0.0)
        elif norm != 1.0:  # the estimator's is a unit quaternion as a rule
            quaternion /= norm
        self._plant.SetPositionsAndVelocities(self._plant_context, x)
        return True

    def _set_dynamics_and_feet(self, problem: WbcProblem, rhythm: GaitRhythm, t: float) -> None:
        """Mass matrix, bias, and each foot's stance, force bound, contact Jacobian and
        bias acceleration."""
        plant, pc = self._plant, self._plant_context
        problem.mass_matrix[:] = plant.CalcMassMatrix(pc)
        # C v - tau_g, tau_g = M[:, 3:6] g (see the constructor).
        tau_g = np.dot(self._linear_velocity_columns, self._gravity)
        np.subtract(plant.CalcBiasTerm(pc), tau_g, out=problem.bias)
        f_min = self.config.min_normal_force
        f_range = self._max_force - f_min
        stance, bounds, settled = [], [], []
        for leg_rhythm in map(rhythm.legs.get, self.robot.leg_names):
            if leg_rhythm is not None and leg_rhythm.swinging:
                stance.append(False)
                bounds.append(0.0)
                settled.append(False)
            else:
                since = t - leg_rhythm.touch_down_time if leg_rhythm is not None else math.inf
                settled.append(since > SLIP_SETTLE_TIME)
                stance.append(True)
                bounds.append(f_min + min(max(since / TOUCH_DOWN_RAMP, 0.1), 1.0) * f_range)
        problem.stance[:] = stance
        problem.normal_force_max[:] = bounds
        # At the plant state; into problem.foot_jacobian and the foot task's terms; a
        # stance foot's point is offset to the contact.
        self._feet.update(problem.stance)
        # A slipping stance foot (SLIP_SPEED, with hysteresis) is no rigid contact: its
        # no-slip equality cannot hold, and with it in the QP there was no solution
        # within the torque limits (a 60 N drag). It leaves the stance set and is held
        # instead (_set_holds), if MIN_HELD_STANCE others stay down to carry the body.
        velocity = self._foot_terms[:, 4]
        speed = np.hypot(velocity[:, 0], velocity[:, 1])
        stance = problem.stance
        slipping = stance & np.where(
            self._slipping, speed > SLIP_END_SPEED, np.array(settled) & (speed > SLIP_SPEED)
        )
        if slipping.any() and np.count_nonzero(stance & ~slipping) >= MIN_HELD_STANCE:
            problem.stance[slipping] = False
            problem.normal_force_max[slipping] = 0.0
            self._feet.update(problem.stance)
        else:
            slipping[:] = False
        self._slipping[:] = slipping

    def _estimate_foot_forces(self, problem: WbcProblem) -> None:
        """Each foot's ground force (WCS) from the measured joint torques: a leg's joints
        feel its own foot's force alone, so on the joint rows of the dynamics, with the
        accelerations differenced from the last tick's velocity and the joints' viscous
        friction, J_leg,i^T f_i = (M vdot + h)_leg + d qdot_leg - tau_leg, solved through
        the leg's 3 x 3 block of its foot's Jacobian (the contact point's for a foot in
        the QP's stance set; the foot centre's, 2 cm higher, for a swinging or slipping
        one), low-pass filtered (FORCE_ESTIMATE_BANDWIDTH). A leg near a joint limit
        (JOINT_LIMIT_MARGIN) or nearly singular (MIN_LEG_JACOBIAN_SINGULAR_VALUE) keeps
        its last estimate. Without measured torques, or with one not finite, nothing
        changes and the next tick does not difference against this one.

        Timing: the torque measured at this tick was applied since the last one (the WBC's
        output of the tick before, held), and the velocity difference spans the same
        interval; the body's velocity is the estimator's, of its last update. On the
        one-process simulation the drives apply a new command from the tick on, so at a
        step in the torques the estimate is off by part of the step for one tick."""
        nv = len(problem.mass_matrix)
        previous = self._previous_velocity
        if not (self._has_torque and math.isfinite(self._measured_torque.sum())):
            previous[-1] = 0.0  # nothing to difference against next tick either
            return
        v = self._state[len(self._state) - nv :]
        if previous[-1] > 0.5:
            vdot = (v - previous[:nv]) / self._period
            joint_velocity = v[6:]
            residual = problem.mass_matrix[6:] @ vdot + problem.bias[6:] - self._measured_torque
            residual += self._joint_damping * joint_velocity
            q = self._state[7 : 7 + len(joint_velocity)]
            clear = ((q > self._joint_lower) & (q < self._joint_upper)).reshape(self._nl, 3)
            # Every leg's block J_leg,i^T at once, (legs, 3, 3): one batched solve of the
            # legs whose blocks are well conditioned.
            blocks = problem.foot_jacobian.reshape(self._nl, 3, nv)[self._leg_blocks]
            # A lower bound on each block's smallest singular value, without an SVD:
            # s1 s2 <= (s1^2 + s2^2) / 2 <= |B|_F^2 / 2, so s3 >= 2 |det B| / |B|_F^2.
            smallest = 2.0 * np.abs(np.linalg.det(blocks)) / np.einsum("lij,lij->l", blocks, blocks)
            update = clear.all(axis=1) & (smallest > MIN_LEG_JACOBIAN_SINGULAR_VALUE)
            if update.any():
                force = np.linalg.solve(blocks[update], residual.reshape(self._nl, 3, 1)[update])[
                    ..., 0
                ]
                if math.isfinite(force.sum()):
                    estimate = self._forces[update]
                    self._forces[update] = estimate + self._force_alpha * (force - estimate)
        previous[:nv] = v
        previous[-1] = 1.0

    def _set_foot_targets(self, problem: WbcProblem) -> None:
        """Each foot's J_i vdot: the swing PD plus the reference's acceleration for a
        swinging foot, the velocity damping for a stance foot (both less Jdot_i v)."""
        terms, nl = self._foot_terms, self._nl
        # The reference's position, velocity and acceleration; the foot's position (its
        # velocity and Jdot v are there from FloatingBaseFeet.update).
        np.copyto(terms[:, 0:3], self._foot_reference_values)
        np.add(self._feet.centres, self._base_position, out=terms[:, 3])
        if self._slipping.any():
            # A held foot is pulled back across the ground to its foothold, not up or
            # down to the plan's height (flat ground's: on a slope or a box it is not
            # where the foot stands).
            terms[self._slipping, 0, 2] = terms[self._slipping, 3, 2]
        weights = self._foot_weights[problem.stance.tobytes()]
        np.matmul(weights, terms, out=problem.foot_target.reshape(nl, 1, 3))

    def _set_holds(self, problem: WbcProblem) -> None:
        """A slipping foot's hold: a spring-damper force pulling it back to its foothold
        across the ground (its target in the foot task, _set_foot_targets), applied by
        its leg's joints (``_hold_torques``, added to the QP's); the QP's floating-base
        rows get its reaction on the body."""
        self._hold_torques[:] = 0.0
        if not self._slipping.any():
            return
        terms = self._foot_terms
        for i in np.flatnonzero(self._slipping):
            rows = problem.foot_jacobian[3 * i : 3 * i + 3]
            force = HOLD_STIFFNESS * (terms[i, 0] - terms[i, 3]) - HOLD_DAMPING * terms[i, 4]
            self._hold_torques += rows[:, 6:].T @ force
            # The joints' torques J_j^T f act on the body as -J_b^T f (the foot held
            # still by the ground and the pull): known to the QP's dynamics.
            problem.bias[:6] += rows[:, :6].T @ force

    def _set_body_target(self, problem: WbcProblem) -> None:
        """PD on pose and twist in the floating base's coordinates (angular then linear
        velocity, WCS): the gains on the inputs, then the orientation error's term."""
        target = np.dot(self._body_gains, self._inputs, out=problem.body_target)
        error = orientation_error(self._reference_rpy.tolist(), self._quaternion.tolist())
        kp = self._orientation_kp
        target[0:3] += (kp * error[0], kp * error[1], kp * error[2])
