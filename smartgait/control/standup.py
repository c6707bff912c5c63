"""The stand-up controller: the robot's start-up mode and its safe fallback."""

from __future__ import annotations

import dataclasses

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import ValueProducer

from smartgait.control.standup_plan import (
    LevellingError,
    StandUpPlan,
    is_level,
    level_frame_tilt,
    next_stage,
    roll_pitch,
)
from smartgait.control.static_support import LEVEL, StaticSupport, make_control_plant
from smartgait.joint_command import MAX_KD, MAX_KP, PD_BLOCKS, drive_torque, split_pd
from smartgait.messages import StandUpStatus
from smartgait.robot.description import RobotDescription
from smartgait.timing import TimedLeafSystem

PLAN_KINDS = ("full", "direct")
"""``StandUpStatus.plan`` is an index into this."""
_STATUS = {name: i for i, name in enumerate(StandUpStatus.get_fields())}
"""StandUpStatus's field -> index in the status vector."""

HOLD_STILL_RATE = 0.05
"""[rad/s] The stance holds with the body still only while the gyroscope reads less than
this..."""
JOINT_STILL_RATE = 0.25
"""[rad/s] ...and every joint turns slower than this: a body rocking on its legs, or
legs still settling, is not a stance to hand over from."""
SETTLE_WAIT = 1.0
"""[s] When a stage is over, the next is planned once the body is still (the attitude
it is planned from is then the stance's, not a sway's), or after this long anyway."""
QUATERNION_NORM_TOLERANCE = 0.1
"""An IMU attitude whose quaternion's norm is this far from 1 (or not finite) is bad."""


def rotation_from_quaternion(q: np.ndarray) -> np.ndarray:
    """The rotation matrix of a unit quaternion [w, x, y, z] (numpy arithmetic: pydrake's
    RotationMatrix(Quaternion) costs more per tick than the control law around it)."""
    w, x, y, z = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


@dataclasses.dataclass(frozen=True)
class StandUpRun:
    """The stand-up under way (the controller's abstract state)."""

    stage_start: float
    """When the current stage began [s]."""
    plan: StandUpPlan | None
    """The current stage (None before initialization)."""
    answered: float
    """The ``restart`` count this stand-up answers."""
    stage: int = 0
    """Stages begun before this one."""
    touched: tuple[tuple[str, float], ...] = ()
    """Touch-down: (leg, stage time it touched the ground at)."""
    ended_at: float | None = None
    """When the current stage was over [s] (None while under way)."""
    done: bool = False
    """The last stage is over: the stance is level (the controller holds it)."""
    failure: str | None = None
    """Why the stand-up cannot level the body (it holds where it is); None if it can."""

    def __deepcopy__(self, memo) -> StandUpRun:
        # Immutable (updates replace it), its plan too: Drake copies abstract state at
        # every update, and a copy would cost more than the tick's control law.
        return self


class StandUpController(TimedLeafSystem):
    """Joint-space PD with static feed-forward that brings the robot from a lying,
    hanging or standing start, level or tilted (a slope, an obstacle under it), to a
    level stance and holds it there.

    At initialization it reads the joint angles and the IMU's attitude and plans the
    first stage from them (StandUpPlan: the module smartgait.control.standup_plan has
    the stages); when a stage is over it plans the next from what it then measures,
    until the body stands level (roll and pitch within LEVEL_TOLERANCE) at the stance
    height. Every ``control_period`` (from the parameter file) it hands the drives the
    plan's joint reference with ``kp``/``kd`` as a PD command (``joint_pd_commanded``:
    the drives close it at their own rate, so no link delay enters a stiff joint loop)
    and, as the torque, the feed-forward of StaticSupport (leg gravity plus the share of
    the body weight each supporting foot carries, at the IMU's attitude), clipped at the
    actuators' limits; the joints whose PD torque would pass the limit are counted. In a
    touch-down it also reads, from the torques its drives apply, how hard each foot
    presses on the ground, and stops a foot that presses ``touch_force``.

    It reports ``holding`` only while its last stage is done, the body level and still
    (gyroscope under HOLD_STILL_RATE, joints under JOINT_STILL_RATE): the supervisor's
    hand-over to walking waits on that. A body it cannot level (LevellingError: the
    ground too steep for the legs, no ground under a foot, still tilted after the last
    levelling stage) is reported ``failed`` (``failure(context)`` says why); it holds
    the stance it has and never reports holding, so the supervisor's stand-up timeout
    decides.

    Outputs are held in state (zero-order hold): no algebraic loop with the station. The
    stand-up under way (StandUpRun) lives in abstract state, started at initialization
    and again whenever the optional ``restart`` input (a counter) goes up: the safety
    supervisor's way to stand the robot up again from wherever damping left it. While
    the optional ``active`` input is 0 (the walking controller has the joints) it
    computes nothing and its outputs hold; a restart is answered whatever ``active``
    says. A joint or IMU reading that is not finite is reported (``segment`` -1).

    ::

                                    +-------------------+
        joint_position_measured --->|                   |--> joint_torque_commanded (n)
        joint_velocity_measured --->|                   |--> joint_pd_commanded (4n)
        imu_orientation (4) ------->| StandUpController |--> status (StandUpStatus)
          [w, x, y, z], body->world |                   |
        imu_angular_velocity (3) -->|                   |
          [rad/s], IMU frame        |                   |
        restart (1, optional) ----->|                   |
        active (1, optional) ------>|                   |
                                    +-------------------+
    """

    def __init__(self, robot: RobotDescription):
        super().__init__()
        self.set_name("standup_controller")
        self.robot = robot
        params = robot.params.standup
        self._kp, self._kd = params.kp, params.kd
        # The drives take these as a PD command: the link refuses gains beyond its limits,
        # so a robot whose parameters ask for more fails here, not on the robot.
        for name, gain, limit in (("kp", params.kp, MAX_KP), ("kd", params.kd, MAX_KD)):
            if not 0.0 <= gain <= limit:
                raise ValueError(
                    f"standup.{name} = {gain} in the robot's parameter file: a drive's PD "
                    f"command takes [0, {limit}]"
                )
        n = robot.num_joints
        self._plant = make_control_plant(robot)
        self._support = StaticSupport(robot, self._plant)
        self._q_stand = robot.standing_joint_positions()
        # Build one plan now so a robot whose numbers make the stand-up unreachable fails
        # at construction, not in the middle of a simulation.
        StandUpPlan(robot, robot.standing_joint_positions())
        StandUpPlan(robot, np.zeros(n))

        self._q = self.DeclareVectorInputPort("joint_position_measured", n)
        self._v = self.DeclareVectorInputPort("joint_velocity_measured", n)
        self._orientation = self.DeclareVectorInputPort("imu_orientation", 4)
        self._gyro = self.DeclareVectorInputPort("imu_angular_velocity", 3)
        self._restart = self.DeclareVectorInputPort("restart", 1)
        self._active_input = self.DeclareVectorInputPort("active", 1)
        self._torque_state = self.DeclareDiscreteState(n)
        self._pd_state = self.DeclareDiscreteState(PD_BLOCKS * n)
        self._status_state = self.DeclareDiscreteState(len(StandUpStatus.get_fields()))
        self.DeclareStateOutputPort("joint_torque_commanded", self._torque_state)
        self.DeclareStateOutputPort("joint_pd_commanded", self._pd_state)
        self.DeclareStateOutputPort("status", self._status_state)
        # The stand-up under way. Abstract state: its stages are built at initialization,
        # at a restart and when a stage is over (plans are shared, not copied).
        self._run_state = self.DeclareAbstractState(AbstractValue.Make(StandUpRun(0.0, None, 0.0)))

        plant_context = self._plant.CreateDefaultContext()
        self._plant_context_cache = self.DeclareCacheEntry(
            description="control plant context at the measured joint angles and attitude",
            value_producer=ValueProducer(
                allocate=lambda: AbstractValue.Make(plant_context.Clone()),
                calc=self._calc_plant_context,
            ),
            prerequisites_of_calc={self._q.ticket(), self._orientation.ticket()},
        )
        self.DeclareInitializationUnrestrictedUpdateEvent(self._initialize)
        self.DeclarePeriodicUnrestrictedUpdateEvent(params.control_period, 0.0, self._update)

    # -- readings ---------------------------------------------------------------------------
    def _attitude(self, context) -> np.ndarray | None:
        """The IMU's orientation as a unit quaternion [w, x, y, z], or None if bad."""
        quaternion = np.asarray(self._orientation.Eval(context), float)
        norm = np.linalg.norm(quaternion)
        if not np.isfinite(norm) or abs(norm - 1.0) > QUATERNION_NORM_TOLERANCE:
            return None
        return quaternion / norm

    def _tilt(self, attitude: np.ndarray | None) -> np.ndarray | None:
        """The body's rotation in its level frame (3x3) for an IMU ``attitude``
        (_attitude), or None if the IMU reads bad."""
        if attitude is None:
            return None
        return level_frame_tilt(rotation_from_quaternion(attitude))

    def _still(self, context) -> bool:
        gyro = self._gyro.Eval(context)
        v = self._v.Eval(context)
        return bool(
            np.all(np.isfinite(gyro))
            and np.linalg.norm(gyro) < HOLD_STILL_RATE
            and np.all(np.isfinite(v))
            and np.max(np.abs(v)) < JOINT_STILL_RATE
        )

    def _calc_plant_context(self, context, value) -> None:
        plant_context = value.get_mutable_value()
        q = self._q.Eval(context)
        # Drake refuses NaN positions; _control handles bad readings itself.
        q = np.where(np.isfinite(q), q, self._q_stand)
        attitude = self._attitude(context)
        self._support.set_joint_positions(plant_context, q, LEVEL if attitude is None else attitude)

    def _active(self, context) -> bool:
        return not self._active_input.HasValue(context) or self._active_input.Eval(context)[0] > 0.5

    def _restart_count(self, context) -> float:
        return float(self._restart.Eval(context)[0]) if self._restart.HasValue(context) else 0.0

    def _known_q(self, context) -> np.ndarray:
        # Plan from what is known: a joint that reads NaN is planned from the stance.
        q = self._q.Eval(context)
        return np.where(np.isfinite(q), q, self._q_stand)

    # -- what a test or a run's report reads ------------------------------------------------
    def run(self, context) -> StandUpRun:
        """The stand-up under way in ``context`` (this system's own)."""
        return context.get_abstract_state(self._run_state).get_value()

    def failure(self, context) -> str | None:
        """Why the stand-up cannot level the body, or None."""
        return self.run(context).failure

    # -- updates ----------------------------------------------------------------------------
    def _initialize(self, context, state) -> None:
        self._update(context, state, initializing=True)

    def _update(self, context, state, initializing: bool = False) -> None:
        run = context.get_abstract_state(self._run_state).get_value()
        restart = self._restart_count(context) > run.answered
        if not (initializing or restart or self._active(context)):
            return  # another controller has the joints: no work, the outputs hold
        t = context.get_time()
        attitude = self._attitude(context)
        tilt = self._tilt(attitude)
        if initializing or restart:
            plan = StandUpPlan(self.robot, self._known_q(context), tilt)
            run = StandUpRun(t, plan, self._restart_count(context))
        run = self._detect_touches(context, run, t)
        run = self._advance(context, run, t, tilt)
        tau, pd, status = self._control(context, run, t, attitude, tilt)
        state.get_mutable_abstract_state(self._run_state).set_value(run)
        state.get_mutable_discrete_state(self._torque_state).SetFromVector(tau)
        state.get_mutable_discrete_state(self._pd_state).SetFromVector(pd)
        state.get_mutable_discrete_state(self._status_state).SetFromVector(status)

    def _detect_touches(self, context, run: StandUpRun, t: float) -> StandUpRun:
        """In a touch-down, the legs whose foot now presses ``touch_force`` on the ground
        stop there. The force is the one the drives' torques (the command of the last
        tick, on the joints as they are now) hold against the ground, quasi-statically."""
        if run.plan is None or not run.plan.touchdown or run.ended_at is not None:
            return run
        t_stage = t - run.stage_start
        touched = dict(run.touched)
        touching = run.plan.reference(t_stage, touched).touching
        q, v = self._q.Eval(context), self._v.Eval(context)
        if not touching or not (np.all(np.isfinite(q)) and np.all(np.isfinite(v))):
            return run
        n = self.robot.num_joints
        tau_ff = context.get_discrete_state(self._torque_state).get_value()
        q_d, qd_d, kp, kd = split_pd(context.get_discrete_state(self._pd_state).get_value(), n)
        limits = self.robot.effort_limits
        applied = np.clip(drive_torque(tau_ff, q_d, qd_d, kp, kd, q, v), -limits, limits)
        forces = self._support.foot_forces(self._plant_context_cache.Eval(context), q, applied)
        threshold = self.robot.params.standup.touch_force
        for leg in touching:
            if forces[leg][2] > threshold:
                touched[leg] = t_stage
        if len(touched) == len(run.touched):
            return run
        return dataclasses.replace(run, touched=tuple(touched.items()))

    def _advance(self, context, run: StandUpRun, t: float, tilt) -> StandUpRun:
        """Plans the next stage once the current one is over (or reports the failure)."""
        if run.done or run.failure is not None:
            return run
        plan, t_stage, touched = run.plan, t - run.stage_start, dict(run.touched)
        all_touched = plan.touchdown and len(touched) == len(self.robot.leg_names)
        if t_stage < plan.duration - 1e-9 and not all_touched:
            return run
        if plan.touchdown and not all_touched:
            seg = plan.segments[-1]
            missing = [leg for leg in self.robot.leg_names if leg not in touched]
            deepest = ", ".join(f"{leg} {seg.depth[leg]:.3f} m" for leg in missing)
            return dataclasses.replace(
                run,
                ended_at=t,
                failure=f"no ground within reach under a foot: lowered along gravity as far "
                f"as it reaches ({deepest} below where the crouch left it), it never pressed "
                f"{self.robot.params.standup.touch_force} N (standup.touch_force)",
            )
        ended_at = t if run.ended_at is None else run.ended_at
        waited = t - ended_at
        if tilt is None or (
            plan.then is None and not self._still(context) and waited < SETTLE_WAIT
        ):
            # Plan from a good attitude reading of a body at rest, not from a sway.
            return dataclasses.replace(run, ended_at=ended_at)
        q_end = plan.reference(t_stage, touched).q
        try:
            following = next_stage(plan, q_end, tilt)
        except LevellingError as e:
            return dataclasses.replace(run, ended_at=ended_at, failure=str(e))
        if following is None:
            return dataclasses.replace(run, ended_at=ended_at, done=True)
        return StandUpRun(t, following, run.answered, run.stage + 1)

    def _control(self, context, run: StandUpRun, t: float, attitude, tilt):
        plan = run.plan
        q = self._q.Eval(context).copy()
        v = self._v.Eval(context).copy()
        ref = plan.reference(t - run.stage_start, dict(run.touched))
        # A joint whose encoder reads NaN cannot be position-controlled: it gets damping
        # only (no stiffness, no feed-forward), and the status reports it (-1). The other
        # joints keep tracking, with the bad reading replaced by its reference.
        bad_q = ~np.isfinite(q)
        bad_v = ~np.isfinite(v)
        q[bad_q] = ref.q[bad_q]
        v[bad_v] = 0.0
        plant_context = self._plant_context_cache.Eval(context)
        if np.any(bad_q):
            plant_context = plant_context.Clone()
            self._support.set_joint_positions(
                plant_context, q, LEVEL if attitude is None else attitude
            )
        tau = self._support.torques(plant_context, q, ref.load, ref.support_weights)
        tau[bad_q] = 0.0
        n = len(q)
        kp = np.full(n, self._kp)
        kp[bad_q] = 0.0
        kd = np.full(n, self._kd)
        qdot_desired = np.where(bad_q, 0.0, ref.qdot)
        limits = self.robot.effort_limits
        total = drive_torque(tau, ref.q, qdot_desired, kp, kd, q, v)
        clipped = int(np.count_nonzero(np.abs(total) > limits))
        tau = np.clip(tau, -limits, limits)
        pd = np.concatenate([ref.q, qdot_desired, kp, kd])
        # By index into a plain array: a namedview's attribute writes cost microseconds
        # each, a dozen of them every tick.
        status, at = np.zeros(len(_STATUS)), _STATUS
        bad = bool(np.any(bad_q | bad_v)) or tilt is None
        status[at["segment"]] = -1.0 if bad else float(ref.segment)
        status[at["progress"]] = ref.progress
        level = tilt is not None and is_level(tilt)
        status[at["holding"]] = float(run.done and not bad and level and self._still(context))
        status[at["clipped_joints"]] = clipped
        status[at["restarts_answered"]] = run.answered
        status[at["plan"]] = PLAN_KINDS.index(plan.kind)
        status[at["stage"]] = run.stage
        status[at["levelling_stages"]] = plan.levelling_stages
        status[at["roll"]], status[at["pitch"]] = (
            roll_pitch(tilt) if tilt is not None else (np.nan, np.nan)
        )
        status[at["stance_height"]] = plan.stance_height
        status[at["failed"]] = float(run.failure is not None)
        return tau, pd, status
