"""The controller's one mode machine: who drives the joints, and why.

Every hand-over happens on a reported state (the stand-up holds its stance with the body
still and the walking controller has solved, the link is healthy, a solve failed), never
at a time fixed in advance, in simulation and on the robot alike.
"""

from __future__ import annotations

import enum
import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, ValueProducer

from smartgait.joint_command import PD_BLOCKS, damping_pd, no_pd
from smartgait.messages import StandUpStatus, SupervisorStatus, WbcStatus
from smartgait.scenario import SafetyConfig
from smartgait.timing import TimedLeafSystem

HOLD_BEFORE_WALKING = 0.2
"""The stand-up holds the stance, with the body still, this long before the walking
controller takes the joints [s]..."""
STILL_RATE = 0.3
"""...still: the gyroscope reads less than this [rad/s] (the IMU, not leg odometry, which
means nothing until the estimator starts again)."""
FAILED_SOLVES_TO_FALL_BACK = 2
"""The walking controller's output holds its last good torques through one failed solve;
this many in a row hand the joints to the stand-up's hold."""


class ControllerMode(enum.IntEnum):
    STANDING_UP = 0
    """The stand-up controller brings the robot to its stance (at start-up)."""
    WALKING = 1
    """The whole-body controller walks the velocity command."""
    STAND_STILL = 2
    """The whole-body controller holds the robot standing: the command goes to zero and
    the legs come down (after a hand-over, a station fault or a stale command)."""
    WBC_FALLBACK = 3
    """The whole-body controller's solves failed: the stand-up's hold has the joints
    until it solves again."""
    DAMPING = 4
    """Every joint gets damping only: the station's link cannot be trusted for control,
    or a stand-up did not reach its stance in time."""
    RECOVERING = 5
    """Healthy again after damping: the stand-up brings the robot back to its stance from
    wherever it lies."""


class ModeCause(enum.IntEnum):
    """Why the mode last changed (``SupervisorStatus.cause``)."""

    START = 0
    STANCE_HELD = 1
    """The stand-up holds its stance, the body still, and the walking controller solved."""
    HEALTHY = 2
    """Station and command healthy for ``resume_delay``."""
    STATION_FAULT = 3
    """The station reported a fault (``fault_code`` says which)."""
    STALE_COMMAND = 4
    """The velocity command went stale."""
    SOLVE_FAILED = 5
    """The whole-body controller failed FAILED_SOLVES_TO_FALL_BACK solves in a row."""
    SOLVED = 6
    """The whole-body controller solved again."""
    STANDUP_TIMEOUT = 7
    """The stand-up did not hold a still stance within ``standup_timeout``."""
    NONFINITE_COMMAND = 8
    """The owner of the joints commanded a value that is not finite."""


OWNERS = {
    ControllerMode.STANDING_UP: "standup",
    ControllerMode.RECOVERING: "standup",
    ControllerMode.WBC_FALLBACK: "standup",
    ControllerMode.WALKING: "wbc",
    ControllerMode.STAND_STILL: "wbc",
    ControllerMode.DAMPING: "damping",
}
"""Whose torques each mode sends."""

_STATE_FIELDS = (
    "mode",
    "since",
    "events",
    "cause",
    "fault_code",
    "fault_time",  # leaky station-fault time, in [0, damping_delay]
    "healthy_since",  # station and command healthy since (nan while not; from the mode's start)
    "station_ok_since",  # station healthy since (nan while not; from the mode's start)
    "holding_since",  # stance held with the body still and the WBC solving since (nan)
    "standup_since",  # the stand-up under way began (start-up or a re-stand)
    "restands",
    "walking_resets",
    "nonfinite",
    "wbc_failing",  # the WBC's last solve failed
    "wbc_ok_since",  # the WBC solving, every tick, since (nan while not)
)
_I = {name: i for i, name in enumerate(_STATE_FIELDS)}
_MODES = tuple(ControllerMode)
assert all(mode == i for i, mode in enumerate(_MODES)), "modes must be numbered 0, 1, ..."
"""The modes by value: indexing this costs a fraction of ``ControllerMode(value)``, and
the mode is read several times a tick."""


FLAG_NAMES = (
    "walk_enable",
    "stand",
    "wbc_active",
    "standup_active",
    "standup_restart",
    "walking_reset",
)
"""The supervisor's flag outputs, in the order of ``Supervisor._flags_of``."""


_WBC_SOLVED = WbcStatus.get_fields().index("solved")
_WBC_FAILURES = WbcStatus.get_fields().index("consecutive_failures")
_STANDUP_HOLDING = StandUpStatus.get_fields().index("holding")
_STANDUP_ANSWERED = StandUpStatus.get_fields().index("restarts_answered")


class Supervisor(TimedLeafSystem):
    """The one place that decides who drives the joints: the stand-up controller, the
    whole-body controller (WBC) or damping.

    ::

        STANDING_UP --stance held--> STAND_STILL <--healthy resume_delay--> WALKING
                                      |  ^   |                                |
                    2 failed solves   v  |   | fault or stale command <-------+
                              WBC_FALLBACK   |  (events)
                                      |      | station fault for damping_delay
                                      v      v
        RECOVERING <--station healthy resume_delay-- DAMPING <-- standup_timeout
            +----------------stance held--------------> STAND_STILL

    From STANDING_UP, STAND_STILL, WBC_FALLBACK and RECOVERING, a station fault that has
    lasted ``damping_delay`` (counted leakily, so a flickering fault adds up, with a
    ceiling of ``damping_delay``, so a long fault is not remembered after it ends) leads
    to DAMPING. A stand-up (at start-up or a re-stand) that does not hold a still stance
    within ``standup_timeout`` leads to DAMPING too; after ``max_restands`` re-stands the
    robot stays in DAMPING.

    The hand-over to the WBC: the stand-up reports that it holds its stance (it does so
    only while the body is level and still by its own IMU and joint readings), the
    gyroscope reads under STILL_RATE, and the WBC (``wbc_active`` from the moment the
    stance holds) has solved every tick, all for HOLD_BEFORE_WALKING; then ``walking_reset`` counts
    up (the estimator, and through it the body planner and scheduler, start again from
    the stance) and the robot stands still under the WBC until the station and the
    command have been healthy for ``resume_delay``.

    Commands: the owner's (OWNERS) torque, clipped at the actuator limits, and PD command
    (the stand-up's; none for the WBC). Damping is a PD command of ``damping_gain`` and no
    stiffness, no torque: the drives damp on their own encoders, whatever the
    controller's readings say. A command that is not finite never leaves: damping goes
    instead, counted (``nonfinite_torques``), and the joints pass on (from the WBC to the
    stand-up's hold, from the stand-up to damping: cause NONFINITE_COMMAND). In
    RECOVERING, damping goes out until the stand-up has begun its new plan (the tick it
    sees the restart; before, its output is the old plan's).

    ::

                                    +------------+
        station_fault (1) --------->|            |--> joint_torque_commanded (n)
        command_fresh (1) --------->|            |--> joint_pd_commanded (4n)
        imu_angular_velocity (3) -->|            |--> walk_enable (1)
        wbc_torque (n) ------------>| Supervisor |--> stand (1)
        wbc_status (WbcStatus) ---->|            |--> wbc_active (1)
        standup_torque (n) -------->|            |--> standup_active (1)
        standup_pd (4n) ----------->|            |--> standup_restart (1)
        standup_status (StandUp.)-->|            |--> walking_reset (1)
                                    |            |--> status (SupervisorStatus)
                                    +------------+

    ``stand`` is ``1 - walk_enable`` (the scheduler's stop); ``standup_restart`` and
    ``walking_reset`` are counters; ``wbc_active`` and ``standup_active`` tell the two
    controllers when their work is wanted (neither computes while the other has the
    joints and is doing well). Every output but the commands is the supervisor's state
    (written by each tick's update), so the command source, the WBC and the stand-up see
    no loop through the supervisor, and the loggers read them without calling Python.
    """

    def __init__(
        self,
        effort_limits: np.ndarray,
        period: float,
        config: SafetyConfig,
        damping_gain: float,
    ):
        super().__init__()
        self.set_name("supervisor")
        self._limits = np.asarray(effort_limits, float)
        n = len(self._limits)
        if not period > 0 or not config.damping_delay >= period - 1e-12:
            raise ValueError(
                f"safety.damping_delay = {config.damping_delay}: must be at least the control "
                f"period {period} s"
            )
        self._config = config
        self._dt = period
        self._fault = self.DeclareVectorInputPort("station_fault", 1)
        self._fresh = self.DeclareVectorInputPort("command_fresh", 1)
        self._gyro = self.DeclareVectorInputPort("imu_angular_velocity", 3)
        self._wbc_torque = self.DeclareVectorInputPort("wbc_torque", n)
        self._wbc_status = self.DeclareVectorInputPort("wbc_status", len(WbcStatus.get_fields()))
        self._standup_torque = self.DeclareVectorInputPort("standup_torque", n)
        self._standup_pd = self.DeclareVectorInputPort("standup_pd", PD_BLOCKS * n)
        self._standup_status = self.DeclareVectorInputPort(
            "standup_status", len(StandUpStatus.get_fields())
        )
        initial = np.zeros(len(_STATE_FIELDS))
        for name in ("healthy_since", "station_ok_since", "holding_since", "wbc_ok_since"):
            initial[_I[name]] = np.nan
        self._state = self.DeclareDiscreteState(initial)
        self._no_pd = no_pd(n)
        self._damping_pd = damping_pd(n, damping_gain)
        # The command is chosen once per tick for both outputs (torque and PD).
        self._command = self.DeclareCacheEntry(
            description="the owner's (torque, PD command), or None for damping",
            value_producer=ValueProducer(
                allocate=lambda: AbstractValue.Make((None,)), calc=self._calc_command
            ),
            # Only what it reads: the owners' outputs (all state: they change at control
            # ticks) and the mode. Not the live station inputs, which change at every
            # plant step in between and would make it choose again for nothing.
            prerequisites_of_calc={
                self.xd_ticket(),
                *(
                    port.ticket()
                    for port in (
                        self._wbc_torque,
                        self._standup_torque,
                        self._standup_pd,
                        self._standup_status,
                    )
                ),
            },
        )
        command_ticket = {self._command.ticket()}
        self.DeclareVectorOutputPort(
            "joint_torque_commanded",
            BasicVector(n),
            self._calc_torque,
            prerequisites_of_calc=command_ticket,
        )
        self.DeclareVectorOutputPort(
            "joint_pd_commanded",
            BasicVector(PD_BLOCKS * n),
            self._calc_pd,
            prerequisites_of_calc=command_ticket,
        )
        # The flags for the other systems live in state of their own, written by each
        # update from the mode: outputs Drake copies without calling back into Python.
        self._flags = []
        for name, value in zip(FLAG_NAMES, self._flags_of(initial), strict=True):
            self._flags.append(self.DeclareDiscreteState([value]))
            self.DeclareStateOutputPort(name, self._flags[-1])
        # The status too is state, written by the update: the loggers read it every tick.
        self._status = self.DeclareDiscreteState(self._status_of(initial, 0.0))
        self.DeclareStateOutputPort("status", self._status)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)

    # -- outputs ----------------------------------------------------------------------------
    @classmethod
    def _flags_of(cls, x) -> tuple[float, ...]:
        """The flag outputs (FLAG_NAMES) for the mode machine's state ``x``."""
        walking = x[_I["mode"]] == ControllerMode.WALKING
        return (
            float(walking),
            float(not walking),
            cls._wbc_active(x),
            cls._standup_active(x),
            x[_I["restands"]],
            x[_I["walking_resets"]],
        )

    @staticmethod
    def _wbc_active(x) -> float:
        """The WBC solves while it has the joints or may get them: in fallback (to know
        when it can take them back) and from the moment a stand-up holds (so it has
        solved before the hand-over)."""
        mode = _MODES[int(x[_I["mode"]])]
        if OWNERS[mode] == "wbc" or mode == ControllerMode.WBC_FALLBACK:
            return 1.0
        standing_up = mode in (ControllerMode.STANDING_UP, ControllerMode.RECOVERING)
        return float(standing_up and math.isfinite(x[_I["holding_since"]]))

    @staticmethod
    def _standup_active(x) -> float:
        """The stand-up computes unless the WBC has the joints and is solving: in
        damping too, so its output is fresh the tick a re-stand begins, and from the
        WBC's first failed solve, so it is fresh the tick the fallback begins."""
        mode = _MODES[int(x[_I["mode"]])]
        return float(OWNERS[mode] != "wbc" or x[_I["wbc_failing"]] > 0.5)

    def _mode(self, context) -> ControllerMode:
        return _MODES[int(context.get_discrete_state(self._state).get_value()[0])]

    def _owner_values(self, context, mode: ControllerMode):
        """(torque, PD command) the mode's owner outputs, finite or not; None in DAMPING."""
        owner = OWNERS[mode]
        if owner == "standup":
            return self._standup_torque.Eval(context), self._standup_pd.Eval(context)
        if owner == "wbc":
            return self._wbc_torque.Eval(context), self._no_pd
        return None

    def _owner_command(self, context, mode: ControllerMode):
        """(torque, PD command) to send, or None for damping: in DAMPING, in RECOVERING
        until the stand-up has begun its new plan (until then its output is the old
        plan's), or when the owner's command is not finite."""
        if mode == ControllerMode.RECOVERING and not self._restand_begun(context):
            return None
        values = self._owner_values(context, mode)
        return None if values is None or self._nonfinite(values) else values

    def _restand_begun(self, context) -> bool:
        answered = self._standup_status.Eval(context)[_STANDUP_ANSWERED]
        restands = context.get_discrete_state(self._state).get_value()[_I["restands"]]
        return answered >= restands

    @staticmethod
    def _nonfinite(values) -> bool:
        if values is None:
            return False
        # A finite sum means every entry finite (the usual case, one reduction per
        # vector); a sum that is not finite may still come from huge finite entries.
        torque, pd = values
        if math.isfinite(torque.sum()) and math.isfinite(pd.sum()):
            return False
        return not (np.isfinite(torque).all() and np.isfinite(pd).all())

    def _calc_command(self, context, value) -> None:
        value.set_value((self._owner_command(context, self._mode(context)),))

    def _calc_torque(self, context, output) -> None:
        (command,) = self._command.Eval(context)
        if command is None:
            output.SetFromVector(np.zeros(output.size()))  # damping: the drives' PD alone
        else:
            output.SetFromVector(np.clip(command[0], -self._limits, self._limits))

    def _calc_pd(self, context, output) -> None:
        (command,) = self._command.Eval(context)
        output.SetFromVector(self._damping_pd if command is None else command[1])

    @staticmethod
    def _status_of(x, t: float) -> np.ndarray:
        """The status of the mode machine's state ``x`` at time ``t``."""
        status = SupervisorStatus.Zero()
        status.mode = x[_I["mode"]]
        status.time_in_mode_s = t - x[_I["since"]]
        status.safety_events = x[_I["events"]]
        status.cause = x[_I["cause"]]
        status.fault_code = x[_I["fault_code"]]
        status.nonfinite_torques = x[_I["nonfinite"]]
        status.restands = x[_I["restands"]]
        return status[:]

    # -- the mode machine -------------------------------------------------------------------
    def _update(self, context, discrete_state) -> None:
        t = context.get_time()
        # A list of floats: the mode machine's arithmetic is on scalars, where numpy's
        # scalar types cost more than the logic.
        x = context.get_discrete_state(self._state).get_value().tolist()
        x_before = list(x)
        mode = _MODES[int(x[_I["mode"]])]
        cfg = self._config
        fault = float(self._fault.Eval(context)[0])
        station_ok = fault == 0.0
        fresh = float(self._fresh.Eval(context)[0]) > 0.5
        # The two statuses by index (a namedview costs more than the fields read here).
        wbc = self._wbc_status.Eval(context)
        wbc_solved = wbc[_WBC_SOLVED] > 0.5
        wbc_failures = wbc[_WBC_FAILURES]
        standup_holding = self._standup_status.Eval(context)[_STANDUP_HOLDING] > 0.5

        def since(name, condition):
            if not condition:
                x[_I[name]] = math.nan
            elif not math.isfinite(x[_I[name]]):
                x[_I[name]] = t
            return t - x[_I[name]] if condition else -1.0

        healthy_for = since("healthy_since", station_ok and fresh)
        station_ok_for = since("station_ok_since", station_ok)
        # Leaky station-fault time: grows while the station is at fault, drains as fast
        # while it is healthy (an intermittent fault adds up, one short fault does not),
        # and never exceeds damping_delay (a long fault is not remembered after it ends).
        x[_I["fault_time"]] = min(
            max(x[_I["fault_time"]] + (self._dt if not station_ok else -self._dt), 0.0),
            cfg.damping_delay,
        )
        fault_lasted = not station_ok and x[_I["fault_time"]] >= cfg.damping_delay - 1e-9
        standing_up = mode in (ControllerMode.STANDING_UP, ControllerMode.RECOVERING)
        stance_held_for = since(
            "holding_since",
            standing_up and standup_holding and self._still(context),
        )
        # The WBC (wbc_active from the moment the stance holds) has solved every tick for
        # as long: its torques are ready when it takes the joints.
        wbc_ok_for = since("wbc_ok_since", self._wbc_active(x) > 0.5 and wbc_solved)
        stance_held = (
            stance_held_for >= HOLD_BEFORE_WALKING - 1e-9
            and wbc_ok_for >= HOLD_BEFORE_WALKING - 1e-9
        )
        solves_failing = wbc_failures >= FAILED_SOLVES_TO_FALL_BACK
        x[_I["wbc_failing"]] = float(wbc_failures >= 1)
        # A command that is not finite goes out as damping (the outputs see to that) and
        # is counted; it also hands the joints on: from the WBC to the stand-up's hold,
        # from the stand-up to damping.
        nonfinite = self._nonfinite(self._owner_values(context, mode))
        if nonfinite:
            x[_I["nonfinite"]] += 1

        new, cause = mode, None
        if nonfinite and OWNERS[mode] == "wbc":
            new, cause = ControllerMode.WBC_FALLBACK, ModeCause.NONFINITE_COMMAND
        elif nonfinite and OWNERS[mode] == "standup":
            new, cause = ControllerMode.DAMPING, ModeCause.NONFINITE_COMMAND
        elif mode in (ControllerMode.STANDING_UP, ControllerMode.RECOVERING):
            if fault_lasted:
                new, cause = ControllerMode.DAMPING, ModeCause.STATION_FAULT
            elif t - x[_I["standup_since"]] > cfg.standup_timeout:
                new, cause = ControllerMode.DAMPING, ModeCause.STANDUP_TIMEOUT
            elif stance_held:
                new, cause = ControllerMode.STAND_STILL, ModeCause.STANCE_HELD
                x[_I["walking_resets"]] += 1  # odometry during a stand-up means nothing
        elif mode == ControllerMode.WALKING:
            if solves_failing:
                new, cause = ControllerMode.WBC_FALLBACK, ModeCause.SOLVE_FAILED
            elif not station_ok:
                new, cause = ControllerMode.STAND_STILL, ModeCause.STATION_FAULT
            elif not fresh:
                new, cause = ControllerMode.STAND_STILL, ModeCause.STALE_COMMAND
        elif mode == ControllerMode.STAND_STILL:
            if fault_lasted:
                new, cause = ControllerMode.DAMPING, ModeCause.STATION_FAULT
            elif solves_failing:
                new, cause = ControllerMode.WBC_FALLBACK, ModeCause.SOLVE_FAILED
            elif healthy_for >= cfg.resume_delay - 1e-9:
                new, cause = ControllerMode.WALKING, ModeCause.HEALTHY
        elif mode == ControllerMode.WBC_FALLBACK:
            if fault_lasted:
                new, cause = ControllerMode.DAMPING, ModeCause.STATION_FAULT
            elif wbc_solved:
                new, cause = ControllerMode.STAND_STILL, ModeCause.SOLVED
        elif mode == ControllerMode.DAMPING:
            if station_ok_for >= cfg.resume_delay - 1e-9 and x[_I["restands"]] < cfg.max_restands:
                new, cause = ControllerMode.RECOVERING, ModeCause.HEALTHY
                x[_I["restands"]] += 1
                x[_I["standup_since"]] = t

        if new != mode:
            safe = new in (ControllerMode.WBC_FALLBACK, ControllerMode.DAMPING) or (
                new == ControllerMode.STAND_STILL and mode == ControllerMode.WALKING
            )
            if safe:
                x[_I["events"]] += 1
                x[_I["fault_code"]] = fault
            x[_I["mode"]] = float(new)
            x[_I["since"]] = t
            x[_I["cause"]] = float(cause)
            x[_I["holding_since"]] = math.nan
            # Health counts from the mode's start: resume_delay of it in the new mode
            # before the next step (walking after a hand-over, a re-stand after damping).
            x[_I["healthy_since"]] = t if station_ok and fresh else math.nan
            x[_I["station_ok_since"]] = t if station_ok else math.nan
        discrete_state.set_value(self._state, np.array(x))
        discrete_state.set_value(self._status, self._status_of(x, t))
        # The update starts from the current state: write only the flags that change
        # (most ticks, none: their inputs stay the same).
        flags, before = self._flags_of(x), self._flags_of(x_before)
        if flags != before:
            for index, flag, old in zip(self._flags, flags, before, strict=True):
                if flag != old:
                    discrete_state.set_value(index, [flag])

    def _still(self, context) -> bool:
        wx, wy, wz = (float(v) for v in self._gyro.Eval(context))
        rate = math.sqrt(wx * wx + wy * wy + wz * wz)
        return math.isfinite(rate) and rate < STILL_RATE
