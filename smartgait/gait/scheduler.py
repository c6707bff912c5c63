"""The Gait Scheduler: turns a gait (periodic phase offsets, or lift requests from the
Gait Adaptor) plus the period and duty into the gait rhythm every leg follows."""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue

from smartgait.gait.foothold_map import FootholdMap
from smartgait.gait.foothold_planner import FootholdPlanner
from smartgait.messages import (
    BODY_STATE_SIZE,
    RHYTHM_COUNTERS,
    BodyState,
    GaitRhythm,
    LegRhythm,
)
from smartgait.robot.description import RobotDescription
from smartgait.timing import TimedLeafSystem

MIN_STANCE_TIME = 0.06
"""A leg stays on the ground at least this long after touch-down [s]."""
STAND_STILL_SPEED = 1e-3
"""A command below this on every axis [m/s, rad/s] counts as zero for ``stand``."""
MIN_STANCE_LEGS = 3
"""A lift that would leave fewer legs than this on the ground is refused (and counted)."""
PRECISE_LANDING_DISTANCE = 0.1
"""[m] A swing whose touch-down is planned at lift-off within this of known forbidden
ground is a precise landing (``LegRhythm.precise_landing``: the swing planner finishes
its horizontal motion earlier). It covers the exits past a trench's strip (2 cm out)
and the last footholds before it with room for a foot that lands several centimetres
off."""


class GaitScheduler(TimedLeafSystem):
    """Leg stages, swing progress, lift-off and planned touch-down positions.

    Periodic mode (``offsets`` given, e.g. the tripod of the robot's parameter file): a
    gait phase advances at 1/T; a leg lifts when the phase passes its offset and swings
    for (1 - duty) T. A swing's progress advances at 1/((1 - duty) T) with the current
    values, so new period and duty values change rates, never a leg's phase or progress:
    no jumps. A lift that would leave fewer than MIN_STANCE_LEGS on the ground is refused.
    Event mode (``offsets=None``): a leg in stance lifts when ``lift_request`` asks, for
    the ``swing_time`` given with it (the Gait Adaptor's s* and T_sw*).

    Touch-down positions follow a Raibert-style rule: the nominal foothold under the
    hip's predicted position at touch-down, plus half the stance stroke, plus a
    correction proportional to the velocity error; then pulled back, if needed, so that
    the foot stays in the leg's workspace over the whole coming stance (counted). With a
    ``foothold_map`` (the terrain the controller knows), a touch-down the map forbids
    moves straight across the forbidden region, as far past an edge as the leg reaches,
    up to 2 cm in 5 mm steps, else onto it (FootholdPlanner); a leg with none does not lift
    (``blocked_lifts``), and a swing whose new plan has none keeps its last one. A swing
    planned at lift-off to land within PRECISE_LANDING_DISTANCE of forbidden ground is
    marked ``precise_landing`` for the swing planner.

    The rhythm is abstract state, updated every ``period``: a zero-order hold with no
    algebraic loop.

    ::

                            +---------------+
        period_duty (2) --->|               |
        command (3) ------->|               |
        body_state (13) --->| GaitScheduler |--> rhythm (GaitRhythm)
        joint_position (18)>|               |--> rhythm_vector (2 x legs + 6)
        lift_request (6) -->|               |
        swing_time (6) ---->|               |
        stand (1) --------->|               |
        reset (1) --------->|               |
        body_height (1) --->|               |
                            +---------------+

    ``lift_request`` and ``swing_time`` may stay unconnected in periodic mode. ``stand``
    (optional; the supervisor's: set whenever the robot is not walking, from the start):
    while it is set and the command is zero, no leg lifts (swings under way finish) and
    the gait phase waits, so the robot comes to stand on all its legs; it walks on from
    the same phase when ``stand`` clears. Unconnected, the gait runs from the start.
    ``reset`` (optional; the estimator's ``resets``): when it goes up, every standing
    leg's foothold is taken again from where its foot is now (after a re-stand).
    ``body_height`` (optional; the body planner's height target): footholds are planned
    with the legs' reach at the height it will command at touch-down (CrossingHeight:
    lower beside known forbidden ground); unconnected, at the height where the body will
    be then.
    """

    def __init__(
        self,
        robot: RobotDescription,
        offsets: dict[str, float] | None,
        period: float,
        foothold_map: FootholdMap | None = None,
    ):
        super().__init__()
        self.set_name("gait_scheduler")
        self.robot = robot
        # Lift events (the adaptor's) may step short of forbidden terrain: the adaptor
        # lifts the leg again when it must.
        self.footholds = FootholdPlanner(robot, foothold_map, short_steps=offsets is None)
        self._legs = robot.leg_names
        if offsets is not None:
            missing = set(self._legs) - set(offsets)
            if missing:
                raise ValueError(f"gait offsets lack legs {sorted(missing)}")
        self._offsets = offsets
        self._dt = period
        n_legs = len(self._legs)
        self._period_duty = self.DeclareVectorInputPort("period_duty", 2)
        self._command = self.DeclareVectorInputPort("command", 3)
        self._body = self.DeclareVectorInputPort("body_state", BODY_STATE_SIZE)
        self._q = self.DeclareVectorInputPort("joint_position", robot.num_joints)
        self._lift_request = self.DeclareVectorInputPort("lift_request", n_legs)
        self._swing_time = self.DeclareVectorInputPort("swing_time", n_legs)
        self._stand = self.DeclareVectorInputPort("stand", 1)
        self._reset = self.DeclareVectorInputPort("reset", 1)
        self._body_height = self.DeclareVectorInputPort("body_height", 1)
        initial = GaitRhythm(legs={leg: LegRhythm() for leg in self._legs})
        self._rhythm = self.DeclareAbstractState(AbstractValue.Make(initial))
        self.DeclareStateOutputPort("rhythm", self._rhythm)
        # The rhythm as a plain vector (rhythm_vector_view), for loggers and plots: state
        # written with the rhythm, so logging it every tick calls no Python.
        self._vector = self.DeclareDiscreteState(self._vector_of(initial))
        self.DeclareStateOutputPort("rhythm_vector", self._vector)
        self.DeclareInitializationUnrestrictedUpdateEvent(self._initialize)
        self.DeclarePeriodicUnrestrictedUpdateEvent(period, 0.0, self._update)

    # -- helpers -------------------------------------------------------------------------
    def _vector_of(self, rhythm: GaitRhythm) -> np.ndarray:
        """``rhythm`` as the vector ``rhythm_vector_view(legs)`` names: each leg's
        swinging flag, each leg's swing progress, the period, the duty and the counters."""
        legs = [rhythm.legs[leg] for leg in self._legs]
        return np.array(
            [
                *(float(leg.swinging) for leg in legs),
                *(leg.progress for leg in legs),
                rhythm.period,
                rhythm.duty,
                *(float(getattr(rhythm, name)) for name in RHYTHM_COUNTERS),
            ]
        )

    def _set(self, state, rhythm: GaitRhythm) -> None:
        state.get_mutable_abstract_state(self._rhythm).set_value(rhythm)
        state.get_mutable_discrete_state(self._vector).SetFromVector(self._vector_of(rhythm))

    def _feet_world(self, context) -> dict[str, np.ndarray]:
        body = BodyState.from_vector(self._body.Eval(context))
        feet = self.robot.feet_bcs(self._q.Eval(context))
        return {leg: body.position + body.rotation @ p for leg, p in feet.items()}

    def plan_foothold(
        self,
        leg: str,
        body: BodyState,
        command: np.ndarray,
        remaining: float,
        stance: float,
        height_now: float | None = None,
    ) -> tuple[np.ndarray, bool, bool]:
        """(foothold WCS, clamped, allowed): FootholdPlanner.plan, for ``body`` (and the
        body planner's height target ``height_now``, if known)."""
        return self.footholds.plan(
            leg,
            body.position,
            body.yaw,
            body.linear_velocity,
            command,
            remaining,
            stance,
            height_now,
        )

    # -- events --------------------------------------------------------------------------
    def _initialize(self, context, state) -> None:
        rhythm = GaitRhythm(legs={leg: LegRhythm() for leg in self._legs})
        feet = self._feet_world(context)
        period, duty = self._period_duty.Eval(context)
        rhythm.period, rhythm.duty = float(period), float(duty)
        rhythm.phase = 1.0 - 1e-9  # the first group lifts as soon as walking starts
        for leg in self._legs:
            rhythm.legs[leg].lift_off_position = feet[leg].copy()
            rhythm.legs[leg].touch_down_position = feet[leg].copy()
        rhythm.time = context.get_time()
        self._set(state, rhythm)

    def _update(self, context, state) -> None:
        t = context.get_time()
        previous = context.get_abstract_state(self._rhythm).get_value()
        rhythm = previous.copy()
        rhythm.time = t
        period, duty = (float(v) for v in self._period_duty.Eval(context))
        if not (np.isfinite(period) and period > 0 and np.isfinite(duty) and 0 < duty < 1):
            period, duty = previous.period, previous.duty  # keep the last good pair
        rhythm.period, rhythm.duty = period, duty
        command = self._command.Eval(context)
        standing_still = (
            self._stand.HasValue(context)
            and self._stand.Eval(context)[0] > 0.5
            and np.all(np.abs(command) < STAND_STILL_SPEED)
        )
        walking = not standing_still
        body = BodyState.from_vector(self._body.Eval(context))
        height_now = None
        if self._body_height.HasValue(context):
            height_now = float(self._body_height.Eval(context)[0])
        feet = None
        reset = self._reset.Eval(context)[0] if self._reset.HasValue(context) else 0.0
        if reset > rhythm.resets:
            rhythm.resets = float(reset)
            feet = self._feet_world(context)
            for leg in self._legs:
                if not rhythm.legs[leg].swinging:
                    leg_rhythm = rhythm.edit_leg(leg)
                    leg_rhythm.lift_off_position = feet[leg].copy()
                    leg_rhythm.touch_down_position = feet[leg].copy()

        lifts = set()
        if walking and self._offsets is not None:
            phase = (previous.phase + self._dt / period) % 1.0
            for leg in self._legs:
                before = (previous.phase - self._offsets[leg]) % 1.0
                after = (phase - self._offsets[leg]) % 1.0
                if after < before:  # the phase passed this leg's lift-off offset
                    lifts.add((leg, (1.0 - duty) * period))
            rhythm.phase = phase
        elif walking:
            requests = self._lift_request.Eval(context)
            swing_times = self._swing_time.Eval(context)
            for i, leg in enumerate(self._legs):
                if requests[i] > 0.5 and np.isfinite(swing_times[i]) and swing_times[i] > 0:
                    lifts.add((leg, float(swing_times[i])))

        for leg in self._legs:
            if rhythm.legs[leg].swinging:
                leg_rhythm = rhythm.edit_leg(leg)
                if self._offsets is not None:
                    # Periodic swings run on the gait phase: a new period or duty changes
                    # the rate of progress, never the progress itself.
                    leg_rhythm.swing_duration = (1.0 - duty) * period
                leg_rhythm.progress = min(
                    leg_rhythm.progress + self._dt / leg_rhythm.swing_duration, 1.0
                )
                if leg_rhythm.progress >= 1.0 - 1e-9:
                    leg_rhythm.swinging = False
                    leg_rhythm.progress = 0.0
                    leg_rhythm.precise_landing = False
                    leg_rhythm.touch_down_time = t
                    rhythm.touch_downs += 1
                    continue
                remaining = (1.0 - leg_rhythm.progress) * leg_rhythm.swing_duration
                foothold, clamped, allowed = self.plan_foothold(
                    leg, body, command, remaining, duty * period, height_now
                )
                if allowed:  # else the last plan stands (allowed when the leg lifted)
                    leg_rhythm.touch_down_position = foothold
                rhythm.clamped_footholds += int(clamped)
        for leg, swing_time in sorted(lifts):
            leg_rhythm = rhythm.legs[leg]
            if leg_rhythm.swinging or t - leg_rhythm.touch_down_time < MIN_STANCE_TIME:
                continue
            standing = sum(not r.swinging for r in rhythm.legs.values())
            if standing - 1 < MIN_STANCE_LEGS:
                rhythm.refused_lifts += 1  # never leave the body on fewer feet
                continue
            foothold, clamped, allowed = self.plan_foothold(
                leg, body, command, swing_time, duty * period, height_now
            )
            if not allowed:
                rhythm.blocked_lifts += 1  # no allowed foothold in reach: stay down
                continue
            if feet is None:
                feet = self._feet_world(context)
            leg_rhythm = rhythm.edit_leg(leg)
            leg_rhythm.swinging = True
            leg_rhythm.progress = 0.0
            leg_rhythm.swing_duration = swing_time
            leg_rhythm.lift_off_time = t
            leg_rhythm.lift_off_position = feet[leg].copy()
            leg_rhythm.lift_off_velocity = np.array(command[:2], float)
            leg_rhythm.lift_off_yaw = body.yaw
            leg_rhythm.touch_down_position = foothold
            # Decided once, at lift-off: the swing's horizontal timing may not change
            # under way (the reference would jump), so a foothold replanned beside
            # forbidden ground later in the swing lands at the usual timing.
            leg_rhythm.precise_landing = bool(
                self.footholds.map.distance(foothold[0], foothold[1]) < PRECISE_LANDING_DISTANCE
            )
            rhythm.clamped_footholds += int(clamped)
            rhythm.lift_offs += 1
        self._set(state, rhythm)
