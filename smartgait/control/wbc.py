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
CONTACT_DAMPING = 20.0
"""Stance feet: commanded foot acceleration = -this x foot velocity [1/s]."""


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
        foot_reference (9xlegs)->|                     |
        active (1, optional) --->|                     |
                                 +---------------------+

    While ``active`` is connected and 0 (the safety supervisor has the joints: damping
    or a re-stand) no QP is solved and the torque output holds; the solve time status is
    0. That keeps a robot lying in damping from slowing the controller down.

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
        self._nv = nv = plant.num_velocities()
        self._nq = nq = plant.num_positions()
        self._nl = nl = len(robot.leg_names)
        self._nj = nj = robot.num_joints
        # The QP (wbc_qp), the state copied below and the feet's closed-form kinematics
        # (FloatingBaseFeet) assume the plant's layout: the floating base first
        # (quaternion wxyz, position; angular, linear velocity, WCS), then one position
        # and velocity per joint in the robot's joint order, each joint driven by one
        # unit-gain actuator (tau enters the dynamics as B = [0; I]).
        B = plant.MakeActuationMatrix() @ plant.MakeActuatorSelectorMatrix(
            [j.index() for j in joints]
        )
        layout_ok = (
            body.floating_positions_start() == 0
            and body.floating_velocities_start_in_v() == 0
            and [j.position_start() for j in joints] == list(range(7, nq))
            and [j.velocity_start() for j in joints] == list(range(6, nv))
            and np.array_equal(B, np.vstack([np.zeros((6, nj)), np.eye(nj)]))
        )
        if not layout_ok:
            raise ValueError(
                f"WholeBodyController: the control plant of {robot.name} does not have the "
                "floating base's coordinates first, then one per joint in the robot's joint "
                "order, each joint driven by its own unit-gain actuator"
            )
        g = float(np.linalg.norm(plant.gravity_field().gravity_vector()))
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
        self.qp = WbcQp(nv, nl, weights)
        # One solver workspace per number of stance legs (the QP's size), each starting
        # from its last solve's active set (diagrams/wbc_solver_benchmark.py: a third
        # faster than from the equalities alone, the same solutions).
        self._solvers = [
            DaqpWorkspace(qp.H, qp.g, qp.A, qp.all_lower, qp.all_upper, qp.n_eq, warm_start=True)
            for qp in self.qp.by_count
        ]
        self.problem_log: list[WbcProblem] | None = None

        # Scratch space, written in place each tick (see the class docstring).
        self._plant_context = plant.CreateDefaultContext()
        self._state = np.zeros(nq + nv)
        # A stance foot's point is the shank's material point at the ground contact (the
        # sphere rolls, its centre moves): the foot centre plus [0, 0, -radius]; a
        # swinging foot's is its centre (offset scale 0). Their Jacobian is the problem's.
        self._feet = FloatingBaseFeet(
            robot, [0.0, 0.0, -robot.params.foot_radius], jacobian=self._problem.foot_jacobian
        )
        self._contact_scale = np.zeros(nl)
        self._foot_position = np.zeros(3 * nl)
        self._swing = np.zeros((nl, 3))
        self._swing_damping = np.zeros((nl, 3))
        # Body task, as 6-vectors in the floating base's velocity order (angular, linear):
        # gains, and where the reference and the body state keep each entry.
        self._body_kp = np.r_[np.full(3, config.orientation_kp), config.body_kp]
        self._body_kd = np.r_[np.full(3, config.orientation_kd), config.body_kd]
        self._twist_reference = np.r_[9:12, 6:9]
        self._twist_state = np.r_[10:13, 7:10]
        self._pose_error = np.zeros(6)
        self._twist_error = np.zeros(6)
        if FOOT_REFERENCE_SIZE != 9:
            raise ValueError("WholeBodyController reads a foot reference as 3 x 3 per leg")

        self._body_state = self.DeclareVectorInputPort("body_state", BODY_STATE_SIZE)
        self._body_reference = self.DeclareVectorInputPort("body_reference", BODY_REFERENCE_SIZE)
        self._q = self.DeclareVectorInputPort("joint_position", nj)
        self._v = self.DeclareVectorInputPort("joint_velocity", nj)
        self._rhythm = self.DeclareAbstractInputPort("rhythm", AbstractValue.Make(GaitRhythm()))
        self._foot_reference = self.DeclareVectorInputPort(
            "foot_reference", FOOT_REFERENCE_SIZE * nl
        )
        self._active = self.DeclareVectorInputPort("active", 1)
        self._torque = self.DeclareDiscreteState(nj)
        self._status = self.DeclareDiscreteState(len(WbcStatus.get_fields()))
        self.DeclareStateOutputPort("joint_torque_commanded", self._torque)
        self.DeclareStateOutputPort("status", self._status)
        self.DeclarePeriodicDiscreteUpdateEvent(self._period, 0.0, self._update)

    # -- the control law -----------------------------------------------------------------
    def _update(self, context, discrete_state) -> None:
        start = time.perf_counter()
        status = WbcStatus(context.get_discrete_state(self._status).get_value().copy())
        if self._active.HasValue(context) and self._active.Eval(context)[0] < 0.5:
            status.solve_time_s = 0.0
            discrete_state.set_value(self._status, status[:])
            return
        try:
            torques = self._solve(context)
        except (RuntimeError, ValueError, np.linalg.LinAlgError):
            # A solver or dynamics error is a failed solve like any other: never let it
            # escape into the simulator and leave the robot without a command.
            torques = None
        if torques is not None:
            discrete_state.set_value(self._torque, torques)
            status.solved, status.consecutive_failures = 1.0, 0.0
        else:  # the torque output holds the last good torques
            status.solved = 0.0
            status.failed_solves += 1.0
            status.consecutive_failures += 1.0
        status.solve_time_s = time.perf_counter() - start
        discrete_state.set_value(self._status, status[:])

    def _solve(self, context) -> np.ndarray | None:
        """This tick's torques, or None if an input is not finite or the QP failed."""
        body = self._body_state.Eval(context)
        reference = self._body_reference.Eval(context)
        foot_reference = self._foot_reference.Eval(context)
        # A finite sum means all entries finite (a NaN or an infinity stays in the sum;
        # finite entries large enough to overflow it are no state to control from either).
        if not math.isfinite(reference.sum() + foot_reference.sum()):
            return None
        if not self._set_plant_state(body, self._q.Eval(context), self._v.Eval(context)):
            return None
        problem = self._problem
        self._set_dynamics_and_feet(problem, self._rhythm.Eval(context), context.get_time())
        self._set_foot_targets(problem, foot_reference)
        self._set_body_target(problem, body, reference)
        if self.problem_log is not None:
            self.problem_log.append(problem.copy())
        x = self._solvers[self.qp.build(problem).k].solve()
        return None if x is None else self.qp.torques(x)

    def _set_plant_state(self, body, q_joint, v_joint) -> bool:
        """Sets the control plant at the estimate (body pose and twist, joints); False,
        and the plant left as it was, if an entry is not finite."""
        x = self._state
        # [quaternion wxyz, position, joints; angular velocity, linear velocity, joints]
        np.concatenate((body[3:7], body[0:3], q_joint, body[10:13], body[7:10], v_joint), out=x)
        if not math.isfinite(x.sum()):  # as in _solve
            return False
        w, qx, qy, qz = x[0:4].tolist()
        norm = math.sqrt(w * w + qx * qx + qy * qy + qz * qz)
        if norm > 0.0:
            x[0:4] /= norm
        else:
            x[0:4] = (1.0, 0.0, 0.0, 0.0)
        self._plant.SetPositionsAndVelocities(self._plant_context, x)
        return True

    def _set_dynamics_and_feet(self, problem: WbcProblem, rhythm: GaitRhythm, t: float) -> None:
        """Mass matrix, bias, and each foot's stance, force bound, contact Jacobian and
        bias acceleration."""
        plant, pc = self._plant, self._plant_context
        problem.mass_matrix[:] = plant.CalcMassMatrix(pc)
        np.subtract(
            plant.CalcBiasTerm(pc), plant.CalcGravityGeneralizedForces(pc), out=problem.bias
        )
        f_min, f_max = self.config.min_normal_force, self._max_force
        stance, bounds = [], []
        legs = rhythm.legs
        for leg in self.robot.leg_names:
            leg_rhythm = legs.get(leg)
            swinging = leg_rhythm is not None and leg_rhythm.swinging
            if swinging:
                bounds.append(0.0)
            else:
                since = t - leg_rhythm.touch_down_time if leg_rhythm is not None else math.inf
                ramp = min(max(since / TOUCH_DOWN_RAMP, 0.1), 1.0)
                bounds.append(f_min + ramp * (f_max - f_min))
            stance.append(not swinging)
        problem.stance[:] = stance
        problem.normal_force_max[:] = bounds
        self._contact_scale[:] = stance
        x, nq, feet = self._state, self._nq, self._feet
        feet.update(x[0:4], x[7:nq], x[nq:], self._contact_scale)  # problem.foot_jacobian
        np.add(feet.centres, x[4:7], out=self._foot_position.reshape(self._nl, 3))

    def _set_foot_targets(self, problem: WbcProblem, foot_reference: np.ndarray) -> None:
        """Each foot's J_i vdot: the swing PD plus the reference's acceleration for a
        swinging foot, the velocity damping for a stance foot (both less Jdot_i v)."""
        cfg = self.config
        velocity = self._feet.velocity
        # Per leg (rows): reference position, velocity, acceleration; all 3-vectors, WCS.
        reference = foot_reference.reshape(self._nl, 3, 3)
        swing, damping = self._swing, self._swing_damping
        np.subtract(reference[:, 1], velocity.reshape(self._nl, 3), out=damping)
        damping *= cfg.swing_kd
        np.subtract(reference[:, 0], self._foot_position.reshape(self._nl, 3), out=swing)
        swing *= cfg.swing_kp
        swing += damping
        swing += reference[:, 2]
        target = problem.foot_target
        np.multiply(velocity, -CONTACT_DAMPING, out=target)
        np.copyto(target.reshape(self._nl, 3), swing, where=~problem.stance[:, None])
        target -= self._feet.bias

    def _set_body_target(self, problem: WbcProblem, body, reference) -> None:
        """PD on pose and twist in the floating base's coordinates (angular then linear
        velocity, WCS)."""
        pose, twist = self._pose_error, self._twist_error
        pose[0:3] = orientation_error(reference[3:6].tolist(), self._state[0:4].tolist())
        np.subtract(reference[0:3], body[0:3], out=pose[3:6])
        np.subtract(reference[self._twist_reference], body[self._twist_state], out=twist)
        np.multiply(self._body_kp, pose, out=problem.body_target)
        twist *= self._body_kd
        problem.body_target += twist
