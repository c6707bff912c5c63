"""The stand-up controller: the robot's start-up mode and its safe fallback."""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import ValueProducer

from smartgait.control.standup_plan import StandUpPlan
from smartgait.control.static_support import StaticSupport, make_control_plant
from smartgait.joint_command import MAX_KD, MAX_KP, PD_BLOCKS, drive_torque
from smartgait.messages import StandUpStatus
from smartgait.robot.description import RobotDescription
from smartgait.timing import TimedLeafSystem


class StandUpController(TimedLeafSystem):
    """Joint-space PD with static feed-forward that brings the robot from a lying,
    hanging or standing start to the nominal stance and holds it there.

    At initialization it reads the joint angles and builds a StandUpPlan from them;
    then, every ``control_period`` (from the parameter file), it hands the drives the
    plan's joint reference with ``kp``/``kd`` as a PD command (``joint_pd_commanded``:
    the drives close it at their own rate, so no link delay enters a stiff joint loop)
    and, as the torque, the feed-forward of StaticSupport (leg gravity plus the share of
    the body weight each supporting foot carries, level body assumed), clipped at the
    actuators' limits; the joints whose PD torque would pass the limit are counted.
    Outputs are held in state (zero-order hold): no algebraic loop with the station. The
    plan lives in abstract state, built at initialization and again whenever the
    optional ``restart`` input (a counter) goes up: the safety supervisor's way to stand
    the robot up again from wherever damping left it. While the optional ``active`` input
    is 0 (the walking controller has the joints) it computes nothing and its outputs
    hold; a restart is answered whatever ``active`` says.

    ::

                                   +-------------------+
        joint_position_measured -->|                   |--> joint_torque_commanded (n)
        joint_velocity_measured -->| StandUpController |--> joint_pd_commanded (4n)
                                   |                   |--> status (StandUpStatus)
        restart (1, optional) ---->|                   |
        active (1, optional) ----->|                   |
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
        self._restart = self.DeclareVectorInputPort("restart", 1)
        self._active_input = self.DeclareVectorInputPort("active", 1)
        self._torque_state = self.DeclareDiscreteState(n)
        self._pd_state = self.DeclareDiscreteState(PD_BLOCKS * n)
        self._status_state = self.DeclareDiscreteState(len(StandUpStatus.get_fields()))
        self.DeclareStateOutputPort("joint_torque_commanded", self._torque_state)
        self.DeclareStateOutputPort("joint_pd_commanded", self._pd_state)
        self.DeclareStateOutputPort("status", self._status_state)
        # Start-up anchor (time, plan, restart count it answers). Abstract state: the plan
        # is built at initialization and at a restart only (plans are shared, not copied).
        self._startup_state = self.DeclareAbstractState(AbstractValue.Make((0.0, None, 0.0)))

        plant_context = self._plant.CreateDefaultContext()
        self._plant_context_cache = self.DeclareCacheEntry(
            description="control plant context at the measured joint angles",
            value_producer=ValueProducer(
                allocate=lambda: AbstractValue.Make(plant_context.Clone()),
                calc=self._calc_plant_context,
            ),
            prerequisites_of_calc={self._q.ticket()},
        )
        self.DeclareInitializationUnrestrictedUpdateEvent(self._initialize)
        self.DeclarePeriodicUnrestrictedUpdateEvent(params.control_period, 0.0, self._update)

    def _calc_plant_context(self, context, value) -> None:
        plant_context = value.get_mutable_value()
        q = self._q.Eval(context)
        # Drake refuses NaN positions; _control handles bad readings itself.
        q = np.where(np.isfinite(q), q, self._q_stand)
        self._support.set_joint_positions(plant_context, q)

    def _active(self, context) -> bool:
        return not self._active_input.HasValue(context) or self._active_input.Eval(context)[0] > 0.5

    def _restart_count(self, context) -> float:
        return float(self._restart.Eval(context)[0]) if self._restart.HasValue(context) else 0.0

    def _plan_now(self, context, state) -> StandUpPlan:
        q = self._q.Eval(context)
        # Plan from what is known: a joint that reads NaN is planned from the stance.
        q = np.where(np.isfinite(q), q, self._q_stand)
        plan = StandUpPlan(self.robot, q)
        anchor = (context.get_time(), plan, self._restart_count(context))
        state.get_mutable_abstract_state(self._startup_state).set_value(anchor)
        return plan

    def _initialize(self, context, state) -> None:
        self._update(context, state, initializing=True)

    def _update(self, context, state, initializing: bool = False) -> None:
        start_time, plan, answered = context.get_abstract_state(self._startup_state).get_value()
        restart = self._restart_count(context) > answered
        if not (initializing or restart or self._active(context)):
            return  # another controller has the joints: no work, the outputs hold
        if initializing or restart:
            plan = self._plan_now(context, state)
            start_time = context.get_time()
            answered = self._restart_count(context)
        tau, pd, status = self._control(context, plan, context.get_time() - start_time)
        status[StandUpStatus.get_fields().index("restarts_answered")] = answered
        state.get_mutable_discrete_state(self._torque_state).SetFromVector(tau)
        state.get_mutable_discrete_state(self._pd_state).SetFromVector(pd)
        state.get_mutable_discrete_state(self._status_state).SetFromVector(status)

    def _control(self, context, plan: StandUpPlan, t: float):
        q = self._q.Eval(context).copy()
        v = self._v.Eval(context).copy()
        ref = plan.reference(t)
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
            self._support.set_joint_positions(plant_context, q)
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
        status = StandUpStatus.Zero()
        status.segment = -1.0 if np.any(bad_q | bad_v) else float(ref.segment)
        status.progress = ref.progress
        status.holding = 1.0 if ref.segment >= len(plan.segments) else 0.0
        status.clipped_joints = clipped
        return tau, pd, status[:]
