"""The Whole-Body Controller: one weighted QP per tick over accelerations, contact forces
and joint torques."""

from __future__ import annotations

import time

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RollPitchYaw, RotationMatrix
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.framework import ValueProducer

from smartgait.control.body_planner import BODY_REFERENCE_SIZE
from smartgait.control.qp_workspace import QpWorkspace
from smartgait.control.static_support import make_control_plant
from smartgait.gait.swing_planner import FOOT_REFERENCE_SIZE
from smartgait.messages import BODY_STATE_SIZE, BodyState, GaitRhythm, WbcStatus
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


def rotation_log(R: RotationMatrix) -> np.ndarray:
    """The rotation vector (axis x angle) of R."""
    angle_axis = R.ToAngleAxis()
    return angle_axis.axis() * angle_axis.angle()


class WholeBodyController(TimedLeafSystem):
    """Floating-base whole-body control as one QP, built once, updated in place.

    Decision variables: generalized accelerations (nv), a contact force per foot (3 per
    leg, WCS) and joint torques (18). Constraints: floating-base dynamics
    M vdot + C v = tau_g + B tau + sum J_i^T f_i; stance feet do not accelerate (with a
    damping term on their velocity); friction pyramid (FRICTION_MARGIN x mu); normal
    force between min_normal_force and a bound that ramps up after touch-down; swinging
    feet carry no force; joint torques within the actuator limits. Costs: body pose and
    twist tracking (PD to the body reference), swing-foot tracking (PD to the foot
    reference plus its acceleration), and a small regularization. Any subset of legs may
    be in stance.

    The QP's structure is fixed at construction (a QpWorkspace: OSQP set up once); every
    tick writes its values in place and solves, warm-started from the previous tick's
    solution.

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
        self._body = plant.GetBodyByName("body", instance)
        self._feet = [plant.GetFrameByName(f"{leg}_foot", instance) for leg in robot.leg_names]
        joints = [plant.GetJointByName(n, instance) for n in robot.joint_names]
        self._q_joint = np.array([j.position_start() for j in joints])
        self._v_joint = np.array([j.velocity_start() for j in joints])
        self._q_base = self._body.floating_positions_start()
        self._v_base = self._body.floating_velocities_start_in_v()
        self._nv = plant.num_velocities()
        self._nl = len(robot.leg_names)
        self._nj = robot.num_joints
        self._B = plant.MakeActuationMatrix() @ plant.MakeActuatorSelectorMatrix(
            [j.index() for j in joints]
        )
        self._mu = FRICTION_MARGIN * friction
        g = float(np.linalg.norm(plant.gravity_field().gravity_vector()))
        self._max_force = MAX_FORCE_PER_WEIGHT * robot.total_mass * g
        self._build_program()

        self._body_state = self.DeclareVectorInputPort("body_state", BODY_STATE_SIZE)
        self._body_reference = self.DeclareVectorInputPort("body_reference", BODY_REFERENCE_SIZE)
        self._q = self.DeclareVectorInputPort("joint_position", self._nj)
        self._v = self.DeclareVectorInputPort("joint_velocity", self._nj)
        self._rhythm = self.DeclareAbstractInputPort("rhythm", AbstractValue.Make(GaitRhythm()))
        self._foot_reference = self.DeclareVectorInputPort(
            "foot_reference", FOOT_REFERENCE_SIZE * self._nl
        )
        self._active = self.DeclareVectorInputPort("active", 1)
        self._torque = self.DeclareDiscreteState(self._nj)
        self._status = self.DeclareDiscreteState(len(WbcStatus.get_fields()))
        self._warm_start = self.DeclareDiscreteState(self._n)
        self.DeclareStateOutputPort("joint_torque_commanded", self._torque)
        self.DeclareStateOutputPort("status", self._status)
        model = self._plant.CreateDefaultContext()
        self._plant_context_cache = self.DeclareCacheEntry(
            description="control plant at the estimate",
            value_producer=ValueProducer(
                allocate=lambda: AbstractValue.Make(model.Clone()), calc=self._calc_plant_context
            ),
            prerequisites_of_calc={self.all_input_ports_ticket()},
        )
        self.DeclarePeriodicDiscreteUpdateEvent(self._period, 0.0, self._update)

    # -- set-up --------------------------------------------------------------------------

    def _build_program(self) -> None:
        """The QP's fixed structure: x = [vdot, contact forces, joint torques]; rows of
        A = [dynamics (nv), stance feet (3 per leg), friction pyramid (4 per leg),
        bounds (identity)]. Only the values change from tick to tick."""
        nv, nl, nj = self._nv, self._nl, self._nj
        self._n = n = nv + 3 * nl + nj
        self._n_eq = n_eq = nv + 3 * nl
        friction = np.zeros((4 * nl, n))
        for i in range(nl):
            for k, (axis, sign) in enumerate(((0, 1.0), (0, -1.0), (1, 1.0), (1, -1.0))):
                friction[4 * i + k, nv + 3 * i + axis] = sign
                friction[4 * i + k, nv + 3 * i + 2] = -self._mu
        # Nonzeros the values can take: the mass matrix, the foot Jacobians and the
        # tasks built on them are taken dense over the accelerations (a few hundred
        # entries, and no structural assumption about the plant); the rest is exact.
        p_pattern = np.zeros((n, n), bool)
        p_pattern[:nv, :nv] = True
        a_eq = np.zeros((n_eq, n), bool)
        a_eq[:nv, : nv + 3 * nl] = True  # M, -J^T
        a_eq[:nv, nv + 3 * nl :] = self._B != 0.0  # -B
        a_eq[nv:, :nv] = True  # stance feet: J
        a_pattern = np.vstack([a_eq, friction != 0.0, np.eye(n, dtype=bool)])
        self._qp = QpWorkspace(p_pattern, a_pattern)
        self._A = np.vstack([np.zeros((n_eq, n)), friction, np.eye(n)])
        self._lower = np.concatenate([np.zeros(n_eq), np.full(4 * nl, -np.inf), np.zeros(n)])
        self._upper = np.concatenate([np.zeros(n_eq), np.zeros(4 * nl), np.zeros(n)])

    # -- cached plant contexts -------------------------------------------------------------
    def _positions_velocities(self, context):
        body = BodyState.from_vector(np.nan_to_num(self._body_state.Eval(context)))
        q = np.zeros(self._plant.num_positions())
        q[self._q_base : self._q_base + 4] = body.rotation.ToQuaternion().wxyz()
        q[self._q_base + 4 : self._q_base + 7] = body.position
        q[self._q_joint] = np.nan_to_num(self._q.Eval(context))
        v = np.zeros(self._nv)
        v[self._v_base : self._v_base + 3] = body.angular_velocity
        v[self._v_base + 3 : self._v_base + 6] = body.linear_velocity
        v[self._v_joint] = np.nan_to_num(self._v.Eval(context))
        return q, v

    def _calc_plant_context(self, context, value) -> None:
        q, v = self._positions_velocities(context)
        plant_context = value.get_mutable_value()
        self._plant.SetPositions(plant_context, q)
        self._plant.SetVelocities(plant_context, v)

    # -- the control law -----------------------------------------------------------------
    def _update(self, context, discrete_state) -> None:
        start = time.perf_counter()
        status = WbcStatus(context.get_discrete_state(self._status).get_value().copy())
        if self._active.HasValue(context) and self._active.Eval(context)[0] < 0.5:
            status.solve_time_s = 0.0
            discrete_state.set_value(self._status, status[:])
            return
        inputs_ok = all(
            np.all(np.isfinite(port.Eval(context)))
            for port in (
                self._body_state,
                self._body_reference,
                self._q,
                self._v,
                self._foot_reference,
            )
        )
        try:
            solution = self._solve(context) if inputs_ok else None
        except (RuntimeError, ValueError, np.linalg.LinAlgError):
            # A solver or dynamics error is a failed solve like any other: never let it
            # escape into the simulator and leave the robot without a command.
            solution = None
        if solution is not None:
            discrete_state.set_value(self._torque, solution[-self._nj :])
            discrete_state.set_value(self._warm_start, solution)
            status.solved, status.consecutive_failures = 1.0, 0.0
        else:  # the torque output holds the last good torques
            status.solved = 0.0
            status.failed_solves += 1.0
            status.consecutive_failures += 1.0
        status.solve_time_s = time.perf_counter() - start
        discrete_state.set_value(self._status, status[:])

    def _solve(self, context) -> np.ndarray | None:
        plant, cfg = self._plant, self.config
        nv, nl, n = self._nv, self._nl, self._n
        plant_context = self._plant_context_cache.Eval(context)
        v = plant.GetVelocities(plant_context)  # the estimate, as the cache set it
        body = BodyState.from_vector(self._body_state.Eval(context))
        reference = self._body_reference.Eval(context)
        foot_reference = self._foot_reference.Eval(context).reshape(nl, FOOT_REFERENCE_SIZE)
        rhythm: GaitRhythm = self._rhythm.Eval(context)
        t = context.get_time()

        M = plant.CalcMassMatrix(plant_context)
        Cv = plant.CalcBiasTerm(plant_context)
        tau_g = plant.CalcGravityGeneralizedForces(plant_context)
        world = plant.world_frame()
        A_eq = np.zeros((nv + 3 * nl, n))
        b_eq = np.zeros(nv + 3 * nl)
        A_eq[:nv, :nv] = M
        A_eq[:nv, nv + 3 * nl :] = -self._B
        b_eq[:nv] = tau_g - Cv
        lower = np.full(n, -np.inf)
        upper = np.full(n, np.inf)
        lower[nv + 3 * nl :] = -self.robot.effort_limits
        upper[nv + 3 * nl :] = self.robot.effort_limits
        Q = np.zeros((n, n))
        b = np.zeros(n)

        def add_task(A, target, weight):  # weight * |A x - target|^2 (x 2 for 1/2 x'Qx)
            Q[: A.shape[1], : A.shape[1]] += 2.0 * weight * A.T @ A
            b[: A.shape[1]] -= 2.0 * weight * A.T @ target

        down = np.array([0.0, 0.0, -self.robot.params.foot_radius])
        for i, (leg, foot) in enumerate(zip(self.robot.leg_names, self._feet, strict=True)):
            leg_rhythm = rhythm.legs.get(leg)
            swinging = leg_rhythm is not None and leg_rhythm.swinging
            # Stance: the shank's material point at the ground contact (the sphere rolls,
            # its centre moves); swing: the foot centre.
            R_WF = foot.CalcPoseInWorld(plant_context).rotation()
            point = np.zeros(3) if swinging else R_WF.inverse() @ down
            J = plant.CalcJacobianTranslationalVelocity(
                plant_context, JacobianWrtVariable.kV, foot, point, world, world
            )
            Jdv = plant.CalcBiasTranslationalAcceleration(
                plant_context, JacobianWrtVariable.kV, foot, point, world, world
            ).ravel()
            force = slice(nv + 3 * i, nv + 3 * i + 3)
            A_eq[:nv, force] = -J.T
            if swinging:
                lower[force] = upper[force] = 0.0
                p = foot.CalcPoseInWorld(plant_context).translation()
                foot_v = J @ v
                ref = foot_reference[i]
                a_des = (
                    ref[6:9] + cfg.swing_kp * (ref[0:3] - p) + cfg.swing_kd * (ref[3:6] - foot_v)
                )
                add_task(J, a_des - Jdv, cfg.swing_weight)
            else:
                rows = slice(nv + 3 * i, nv + 3 * i + 3)
                A_eq[rows, :nv] = J
                b_eq[rows] = -Jdv - CONTACT_DAMPING * (J @ v)
                since = t - leg_rhythm.touch_down_time if leg_rhythm is not None else np.inf
                ramp = min(max(since / TOUCH_DOWN_RAMP, 0.1), 1.0)
                f_max = cfg.min_normal_force + ramp * (self._max_force - cfg.min_normal_force)
                lower[force] = [-self._mu * f_max, -self._mu * f_max, cfg.min_normal_force]
                upper[force] = [self._mu * f_max, self._mu * f_max, f_max]

        # Body task: PD on pose and twist, in the floating base's own coordinates
        # (angular velocity then linear velocity, WCS).
        p_des, rpy_des = reference[0:3], reference[3:6]
        v_des, w_des = reference[6:9], reference[9:12]
        R_des = RollPitchYaw(rpy_des).ToRotationMatrix()
        angular = cfg.orientation_kp * rotation_log(R_des @ body.rotation.inverse())
        angular += cfg.orientation_kd * (w_des - body.angular_velocity)
        linear = np.asarray(cfg.body_kp) * (p_des - body.position)
        linear += np.asarray(cfg.body_kd) * (v_des - body.linear_velocity)
        selector = np.zeros((6, nv))
        selector[:, self._v_base : self._v_base + 6] = np.eye(6)
        add_task(selector, np.concatenate([angular, linear]), cfg.body_weight)
        Q[np.diag_indices(n)] += 2.0 * cfg.regularization
        # Torques cost energy: weigh them apart, so that among the force distributions
        # that track equally well the controller picks the one needing least torque.
        torques = np.arange(nv + 3 * nl, n)
        Q[torques, torques] += 2.0 * cfg.torque_weight

        n_eq = self._n_eq
        self._A[:n_eq] = A_eq
        self._lower[:n_eq] = self._upper[:n_eq] = b_eq
        self._lower[-n:] = lower
        self._upper[-n:] = upper
        guess = context.get_discrete_state(self._warm_start).get_value()
        return self._qp.solve(Q, b, self._A, self._lower, self._upper, guess)
