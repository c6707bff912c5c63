"""The Gait Adaptor (module C) as a Drake system: eqs. (17)-(24) online, at its own rate."""

from __future__ import annotations

import dataclasses
import math
import numbers
import time

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RollPitchYaw

from smartgait.adaptor.leg_lift import (
    CommandMotion,
    Deliberation,
    LegLiftDecider,
    LiftState,
    LiftWeights,
)
from smartgait.adaptor.swing_cost import SwingCostTable
from smartgait.adaptor.swing_time import SwingTimeAdjuster, rotation_log, speed_limited
from smartgait.cycle.force_distribution import ForceDistribution
from smartgait.cycle.period_duty_schedule import stance_stroke_limits
from smartgait.gait.foothold_map import FootholdMap
from smartgait.gait.foothold_planner import (
    FOOTHOLD_VELOCITY_GAIN,
    SHORT_STEP_STROKES,
    FootholdPlanner,
)
from smartgait.gait.scheduler import MIN_STANCE_LEGS, MIN_STANCE_TIME
from smartgait.messages import BODY_STATE_SIZE, AdaptorStatus, BodyState, GaitRhythm, LegRhythm
from smartgait.robot.all_legs import AllLegsKinematics
from smartgait.robot.description import RobotDescription
from smartgait.swing.library import SwingLibrary
from smartgait.timing import TimedLeafSystem

DECISION_PERIOD = 0.01
"""[s] The adaptor decides at 100 Hz: five times a 0.05 s contact-sequence resolution the
scheduler can follow (it lifts within 4 ms of the state decided on: DEADLINE_TICKS),
twice the paper's minimum need."""
CONTROL_PERIOD = 0.002
"""[s] The controller's tick (the scheduler's), on which the adaptor works its decisions
out: the default of the scenario's ``controller.rate`` (500 Hz)."""
DEADLINE_TICKS = 1
"""Control ticks after its sample by which a decision is published: the tick after (a
lift reaches the scheduler 4 ms after the state it was decided on, 2 ms later than a
decision done in its sample's tick). Three, the most a 10 ms period allows, halves the
adaptor's time per tick again but lifts 8 ms after the state; see the README."""
TICK_WORK = 5.0
"""The least of a decision's work a control tick does, in ``Deliberation``'s units (one
reflex pass of the rollout: 0.07-0.17 ms on the development machine, by the hour); a
heavier decision is spread over the ticks to its deadline (``EXPECTED_WORK_DECAY``)."""
EXPECTED_WORK_DECAY = 0.995
"""The work a decision is expected to take is the largest of the last decisions', each
counted at this share of the one before per decision since: a run of heavy decisions
(legs at their reach, a trench's edge) spreads over the ticks to the deadline, and a
light decision after it still ends the tick it is done."""
SAMPLE_WORK = 4.0
"""The work of reading the ports into a LiftState (``lift_state``), in the same units."""
BODY_REFERENCE_SIZE = 12
"""The body planner's reference [p (3), rpy (3), v (3), w (3)], WCS (the planner,
smartgait.control.body_planner, is a layer above and cannot be imported here)."""
REACH_DIRECTIONS = 12
"""Directions of the feet's reach polygon (every 30 degrees)."""
REST_FOOT_SPEED = 0.05
"""[m/s] A stance foot moving slower than this between two samples, by the estimate, is
still (GaitAdaptor._stillness; at rest, one still for REST_STILL_TIME may be settled)."""
REST_STILL_TIME = 0.2
"""[s] A foot still for this long stands still (a foot the drag and the hold turn round
stops for one sample)."""
MAX_DECISION_PERIOD = 0.02
"""[s] At least 50 decisions a second (issue 13)."""
SPEED_LIMIT_PASSES = 3
"""Plans of a ready leg's foothold at a swing time its speed limit lengthened: at 0.4 m/s
and a 1.5 m/s limit each pass leaves 0.27 of the foothold's move, three about 2%."""


def support_rates(robot: RobotDescription, alpha: float) -> np.ndarray:
    """(2^legs,) module B's support-torque cost rate alpha |tau_c*|^2 [(N m)^2] for the
    stance set of every combination (bit i: leg i swings), from the force-distribution
    QP of eq. (13) at the nominal standing posture; infinite where fewer than
    MIN_STANCE_LEGS stand or the QP cannot balance the weight."""
    support = ForceDistribution(robot)
    q = robot.standing_joint_positions()
    legs = robot.leg_names
    rates = np.full(2 ** len(legs), np.inf)
    for code in range(len(rates)):
        stance = {leg: not (code >> i) & 1 for i, leg in enumerate(legs)}
        if sum(stance.values()) < MIN_STANCE_LEGS:
            continue
        solution = support.solve(q, stance)
        tau = np.concatenate([solution.torques[leg] for leg in legs])
        if solution.success and np.linalg.norm(solution.residual[:3]) < 1e-3 * support.weight:
            rates[code] = alpha * float(tau @ tau)
    return rates


def reach_table(
    robot: RobotDescription, directions: int = REACH_DIRECTIONS, body_height: float | None = None
) -> np.ndarray:
    """(legs, directions) each foot's reach [m] from its nominal foothold in the
    directions 2 pi k / directions (BCS): half the stance stroke the table's margin
    allows (stance_stroke_limits, the same as module B's), the least of the strokes
    within half a bin either side, so the reach polygon of the decider stays inside; the
    body at ``body_height`` [m] (default: the nominal standing height)."""
    strokes = stance_stroke_limits(robot, body_height)
    table = []
    for leg in robot.leg_names:
        stroke = 0.5 * np.asarray(strokes[leg])
        fine = len(stroke)
        angles = 2 * np.pi * np.arange(fine) / fine
        row = []
        for k in range(directions):
            centre = 2 * np.pi * k / directions
            gap = np.abs((angles - centre + np.pi) % (2 * np.pi) - np.pi)
            row.append(stroke[gap <= np.pi / directions + 1e-9].min())
        table.append(row)
    return np.array(table)


def decision_timing(control_period: float) -> tuple[float, int]:
    """The decision period and deadline for a controller ticking every ``control_period``
    [s]: the most whole ticks within DECISION_PERIOD, at least two, and DEADLINE_TICKS or
    the latest the period allows.

    Raises:
        ValueError: two ticks are longer than MAX_DECISION_PERIOD, naming the rate.
    """
    ticks = max(2, math.floor(DECISION_PERIOD / control_period + 1e-9))
    if ticks * control_period > MAX_DECISION_PERIOD * (1.0 + 1e-9):
        raise ValueError(
            f"controller.rate = {1.0 / control_period:g} Hz: the Gait Adaptor needs at least "
            f"{2.0 / MAX_DECISION_PERIOD:g} Hz (a decision is sampled and published on "
            f"different ticks, at least {1.0 / MAX_DECISION_PERIOD:g} decisions a second)"
        )
    return ticks * control_period, min(DEADLINE_TICKS, ticks - 2)


class GaitAdaptor(TimedLeafSystem):
    """Module C: each decision lifts the stance legs eqs. (21)-(24) choose and gives every
    leg its swing time of eqs. (17)-(20), for the Gait Scheduler's event mode.

    The math is in :mod:`smartgait.adaptor.swing_time` and
    :mod:`smartgait.adaptor.leg_lift`; this system reads the ports into the heading
    frame, and builds the constant tables once: the support-torque rate of every stance
    set (module B's QP), each leg's reach about its nominal foothold (its kinematics),
    the swing costs (module A's library). The same weights serve every scenario.

    A decision is worked out over the controller's ticks (``control_period``), a share of
    it a tick, so no tick carries a whole decision (the real-time issue's budget is per
    tick). At each ``decision_period`` boundary (at most MAX_DECISION_PERIOD; and at a
    run's first tick) the adaptor reads its ports into a LiftState and starts a
    ``Deliberation``; each tick does its share, the work the decision is expected to
    take spread over the ticks to its deadline (``deadline_ticks`` after the sample)
    and at least TICK_WORK, counted from what the pieces did, not from a clock, so a
    run is repeatable; the deadline tick does all that is left. The tick a decision is
    done it publishes ``lift_request`` and ``swing_time`` together (a zero-order hold,
    no algebraic loop): the scheduler lifts on its next tick, which is before the next
    sample, so a sample always sees the lifts before it. ``lift_request`` is 1.0 for the
    legs to lift now, 0.0 otherwise, and returns to 0.0 at the period's last tick (the
    scheduler reads it from the tick after its publication to that one: a request held
    across its ticks is harmless, the leg is in the air by then; none is left for the
    next sample not to see). ``swing_time`` is T*_sw,i for every leg (the scheduler
    reads a leg's at its lift); a ready leg's is no shorter than its step (to the
    foothold the scheduler will plan) over MAX_SWING_SPEED, nor longer than T_sw
    (``swing_time.speed_limited``). A decision with a non-finite input lifts nothing and
    keeps the last swing times (counted in the status).

    ::

                               +-------------+
        body_state (13) ------>|             |--> lift_request (6)  [1 = lift now]
        joint_position (18) -->|             |
        rhythm (GaitRhythm) -->| GaitAdaptor |--> swing_time (6)    T*_sw,i [s]
        body_reference (12) -->|             |
        command (3) ---------->|             |--> status (AdaptorStatus)
        command_target (3) --->|             |
        period_duty (2) ------>|             |
                               +-------------+

    ``body_state``: the estimate [p, quat wxyz, v, w] (WCS). ``body_reference``: the body
    planner's [p, rpy, v, w] (WCS): R_d and w_d. ``command``: (vx, vy [m/s], wz
    [rad/s]), heading frame: the target velocity of eq. (19). ``command_target``
    (optional): what the command is moving toward at ``command_acceleration`` (the
    command source's ``target``): the rollout predicts the body on the command as it
    will be, not as it is (see leg_lift); unconnected, or without
    ``command_acceleration``, or not finite, the command is taken to hold.
    ``period_duty``: T [s] and
    duty in force; T_sw = (1 - duty) T is eq. (17)'s benchmark.

    Args:
        robot: the robot.
        library: module A's swing library (default: the robot's).
        decision_period: [s], in (0, MAX_DECISION_PERIOD], at least two control ticks
            and a whole number of them.
        weights: eq. (21)'s weights (default: LiftWeights()).
        swing_time_adjuster: eqs. (17)-(20) (default gains: see swing_time).
        foothold_map: the terrain the controller knows (the scheduler's map): each
            ready leg's lift is scored on the foothold the scheduler will plan around it
            (FootholdPlanner), and a leg with no allowed foothold in reach is not lifted.
        command_acceleration: the command source's acceleration limits (vx, vy, wz)
            [m/s^2, m/s^2, rad/s^2], each > 0, with which the command moves toward
            ``command_target``; None: the command is taken to hold.
        control_period: [s] the controller's tick (the scheduler's period), > 0.
        deadline_ticks: control ticks after its sample by which a decision is published,
            an integer in [0, decision_period / control_period - 2] (DEADLINE_TICKS).

    Raises:
        ValueError: a decision or control period, a deadline or an acceleration limit out
            of range, naming it and the limit.
    """

    def __init__(
        self,
        robot: RobotDescription,
        library: SwingLibrary | None = None,
        decision_period: float = DECISION_PERIOD,
        weights: LiftWeights | None = None,
        swing_time_adjuster: SwingTimeAdjuster | None = None,
        foothold_map: FootholdMap | None = None,
        command_acceleration=None,
        control_period: float = CONTROL_PERIOD,
        deadline_ticks: int = DEADLINE_TICKS,
    ):
        super().__init__()
        self.set_name("gait_adaptor")
        if not (math.isfinite(decision_period) and 0 < decision_period <= MAX_DECISION_PERIOD):
            raise ValueError(
                f"decision_period = {decision_period!r} s: must be in (0, "
                f"{MAX_DECISION_PERIOD}] (at least {1 / MAX_DECISION_PERIOD:.0f} decisions "
                "a second)"
            )
        if not (math.isfinite(control_period) and control_period > 0):
            raise ValueError(f"control_period = {control_period!r} s: must be finite and > 0")
        ratio = decision_period / control_period
        ticks = round(ratio) if math.isfinite(ratio) else 0
        if ticks < 2 or abs(ratio - ticks) > 1e-6:
            raise ValueError(
                f"decision_period = {decision_period!r} s: must be a whole number of control "
                f"ticks ({control_period!r} s), at least 2 (a decision is published a tick "
                "before the next is sampled)"
            )
        # A decision is done by the period's last tick but one at the latest, so the
        # scheduler reads it (on the last) before the next sample, which then sees the
        # lifts.
        if not (
            isinstance(deadline_ticks, numbers.Integral)
            and not isinstance(deadline_ticks, bool)
            and 0 <= deadline_ticks <= ticks - 2
        ):
            raise ValueError(
                f"deadline_ticks = {deadline_ticks!r}: must be an integer in [0, {ticks - 2}] "
                "(decision_period / control_period - 2: published before the period's last "
                "tick)"
            )
        self._ticks_per_decision = ticks
        self._decision_period = float(decision_period)
        self._deadline = int(deadline_ticks)
        self._acceleration = None
        if command_acceleration is not None:
            limits = np.asarray(command_acceleration, float)
            if limits.shape != (3,) or not (np.isfinite(limits).all() and (limits > 0).all()):
                raise ValueError(
                    f"command_acceleration = {command_acceleration!r}: must be 3 finite "
                    "values > 0 [m/s^2, m/s^2, rad/s^2]"
                )
            self._acceleration = limits
        self.robot = robot
        self._legs = robot.leg_names
        library = library if library is not None else SwingLibrary.load(robot)
        self.swing_costs = SwingCostTable.from_library(library, self._legs)
        alpha = float(library.metadata["settings"]["weights"]["alpha"])
        self.adjuster = swing_time_adjuster or SwingTimeAdjuster()
        nominal = np.array([robot.params.standing.footprint[leg] for leg in self._legs])
        self.decider = LegLiftDecider(
            nominal_feet=nominal,
            reach=reach_table(robot),
            support_rate=support_rates(robot, alpha),
            body_height=robot.params.standing.body_height,
            weights=weights or LiftWeights(),
            min_stance_legs=MIN_STANCE_LEGS,
            foothold_velocity_gain=FOOTHOLD_VELOCITY_GAIN,
            short_step_strokes=SHORT_STEP_STROKES,
        )
        self._kinematics = AllLegsKinematics(robot)
        # The scheduler's own foothold rule and terrain map: a lift is judged by where
        # the scheduler will really put the foot.
        self.footholds = FootholdPlanner(robot, foothold_map, short_steps=True)
        # Beside known forbidden ground the body walks lower (CrossingHeight), where the
        # legs reach further: each decision's reach polygons and LIP height are at the
        # body planner's height target (the reach tables blended as the body lowers),
        # and so are its footholds. With the nominal ones there the decider saw the rear
        # legs out of reach long before they were, and backing at the crossing height
        # it kept every leg down while the body went on over the edge.
        self._crossing = self.footholds.crossing
        self._reach_tables = None
        if self._crossing:
            lowered = reach_table(robot, body_height=self._crossing.crossing)
            if not (np.isfinite(lowered).all() and (lowered > 0).all()):
                raise ValueError(
                    f"poses.standing.crossing_height = {self._crossing.crossing} m: a leg "
                    "cannot reach its nominal foothold with a stance stroke there"
                )
            self._reach_tables = (self.decider.reach, lowered)
        n = len(self._legs)
        self._body = self.DeclareVectorInputPort("body_state", BODY_STATE_SIZE)
        self._q = self.DeclareVectorInputPort("joint_position", robot.num_joints)
        initial = GaitRhythm(legs={leg: LegRhythm() for leg in self._legs})
        self._rhythm = self.DeclareAbstractInputPort("rhythm", AbstractValue.Make(initial))
        self._reference = self.DeclareVectorInputPort("body_reference", BODY_REFERENCE_SIZE)
        self._command = self.DeclareVectorInputPort("command", 3)
        self._target = self.DeclareVectorInputPort("command_target", 3)
        self._period_duty = self.DeclareVectorInputPort("period_duty", 2)
        self._lift = self.DeclareDiscreteState(n)
        self._swing_time = self.DeclareDiscreteState(n)
        self._status = self.DeclareDiscreteState(len(AdaptorStatus.get_fields()))
        self._progress = self.DeclareAbstractState(AbstractValue.Make(_Progress()))
        self.DeclareStateOutputPort("lift_request", self._lift)
        self.DeclareStateOutputPort("swing_time", self._swing_time)
        self.DeclareStateOutputPort("status", self._status)
        self._control_period = float(control_period)
        self.DeclarePeriodicUnrestrictedUpdateEvent(self._control_period, 0.0, self._update)

    def lift_state(self, context) -> tuple[LiftState | None, bool]:
        """The decision's inputs (heading frame, see LiftState) from the ports (None if
        any is not finite), and whether the swing-cost query was clamped to the
        library's grid."""
        state, clamped, _ = self._sample(context)
        return state, clamped

    def _sample(self, context) -> tuple[LiftState | None, bool, tuple | None]:
        """``lift_state``, and the feet and their stillness at this sample for the next
        one (``_stillness``; None with the state)."""
        x = self._body.Eval(context)
        q = self._q.Eval(context)
        reference = self._reference.Eval(context)
        command = self._command.Eval(context)
        target = None
        if self._acceleration is not None and self._target.HasValue(context):
            target = np.array(self._target.Eval(context), float)
            if not np.isfinite(target).all():
                target = None  # a prediction's input: without it, the command holds
        period, duty = (float(v) for v in self._period_duty.Eval(context))
        if not (
            np.isfinite(x).all()
            and np.isfinite(q).all()
            and np.isfinite(reference).all()
            and np.isfinite(command).all()
            and math.isfinite(period)
            and period > 0
            and 0 < duty < 1
        ):
            return None, False, None
        rhythm = self._rhythm.Eval(context)
        body = BodyState.from_vector(x)
        height_now = float(reference[2])
        reach = body_height = None
        if self._crossing:
            share = self._crossing.share_of(height_now)
            nominal, lowered = self._reach_tables
            reach = nominal + share * (lowered - nominal)
            body_height = self._crossing.nominal + share * (
                self._crossing.crossing - self._crossing.nominal
            )
        R = body.rotation.matrix()
        yaw = body.yaw
        c, s = math.cos(yaw), math.sin(yaw)
        H = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])  # heading frame -> WCS
        feet_bcs = self._kinematics.feet_bcs(q)
        swing_time = (1.0 - duty) * period
        R_d = RollPitchYaw(reference[3:6]).ToRotationMatrix().matrix()
        v_cmd = np.array([command[0], command[1], 0.0])
        swing_times = self.adjuster.swing_times(
            swing_time,
            feet_bcs,
            R,
            body.angular_velocity,
            R_d,
            reference[9:12],
            R.T @ (H @ v_cmd),
        )
        t = context.get_time()
        legs = [rhythm.legs[leg] for leg in self._legs]
        swinging = np.array([leg.swinging for leg in legs])
        remaining = np.array([(1.0 - leg.progress) * leg.swing_duration for leg in legs])
        ready = np.array([t - leg.touch_down_time >= MIN_STANCE_TIME for leg in legs])
        touch_down = np.array([leg.touch_down_position for leg in legs]) - body.position
        to_heading = H.T
        ready &= ~swinging
        feet_heading = (feet_bcs @ (to_heading @ R).T)[:, :2]  # heading frame, below the body
        feet_wcs, still_since = self._stillness(context, body, R, feet_bcs, swinging)
        still = t - still_since >= REST_STILL_TIME
        landing = blocked_later = None
        if self.footholds.map:
            # Known terrain: where the scheduler would put each ready leg's foot if it
            # lifted now; a leg with no allowed foothold in reach is not ready (the
            # scheduler would refuse the lift). And whether one lifted a forecast step
            # later (the body on by v dt) still has one: if not, waiting keeps it down.
            # (At the command now: while the command ramps, these lag the rollout's own
            # later landings, which follow the ramp; see the README.)
            landing = np.full((len(legs), 2), np.nan)
            blocked_later = np.zeros(len(legs), bool)
            step = self.decider.forecast_step(period)
            later = body.position + step * (H @ v_cmd)
            stance = duty * period
            for i in np.flatnonzero(ready):
                leg, t_sw = self._legs[i], float(swing_times[i])
                foothold, _, allowed = self.footholds.plan(
                    leg, body.position, yaw, body.linear_velocity, command, t_sw, stance, height_now
                )
                # The foot's mean speed within the limit: a longer swing lands further
                # on, so the plan and its limit again, until they agree (each pass
                # closes all but v / MAX_SWING_SPEED of the gap). A longer swing the
                # terrain allows no foothold for keeps the shorter one and its plan.
                for _ in range(SPEED_LIMIT_PASSES if allowed else 0):
                    stride = (to_heading @ (foothold - body.position))[:2] - feet_heading[i]
                    limited = float(speed_limited(t_sw, np.hypot(*stride), swing_time))
                    if limited <= t_sw + 1e-4:
                        break
                    longer = self.footholds.plan(
                        leg,
                        body.position,
                        yaw,
                        body.linear_velocity,
                        command,
                        limited,
                        stance,
                        height_now,
                    )
                    if not longer[2]:
                        break
                    foothold, t_sw = longer[0], limited
                swing_times[i] = t_sw
                if not allowed:
                    ready[i] = False
                    continue
                landing[i] = (to_heading @ (foothold - body.position))[:2]
                blocked_later[i] = not self.footholds.plan(
                    leg,
                    later,
                    yaw + step * float(command[2]),
                    body.linear_velocity,
                    command,
                    t_sw,
                    stance,
                    height_now,
                )[2]
        forbidden = None
        if self.footholds.map:
            # The known forbidden ground in the heading frame, for the rollout's later lifts.
            forbidden = np.array(
                [
                    (
                        *(to_heading @ (*np.subtract(strip.center, body.position[:2]), 0.0))[:2],
                        strip.heading - yaw,
                        strip.half_width,
                        strip.half_length,
                    )
                    for strip in self.footholds.map.strips
                ]
            )
        state = LiftState(
            swinging=swinging,
            remaining=remaining,
            ready=ready,
            feet=feet_heading,
            touch_down=(touch_down @ to_heading.T)[:, :2],
            velocity=v_cmd[:2],
            yaw_rate=float(command[2]),
            velocity_error=(to_heading @ body.linear_velocity)[:2] - v_cmd[:2],
            tilt=(to_heading @ rotation_log(R @ R_d.T))[:2],
            swing_time=swing_times,
            swing_cost=np.zeros(len(legs)),  # below, once the swing times are final
            period=period,
            duty=duty,
            landing=landing,
            blocked_later=blocked_later,
            forbidden=forbidden,
            target=target,
            acceleration=None if target is None else self._acceleration,
            still=still,
            yaw_rate_error=float(body.angular_velocity[2] - command[2]),
            reach=reach,
            body_height=body_height,
        )
        if landing is None:
            # No terrain known: the scheduler's rule is where the feet land (the
            # decider's copy of it), and that gives each ready leg's step.
            feet_now = self.decider.planar(feet_heading)
            motion = CommandMotion(state)
            for _ in range(SPEED_LIMIT_PASSES):  # as above: a longer swing lands further on
                rule = self.decider.planned_footholds(state, state.swing_time, motion)
                steps = np.where(ready, np.abs(rule - feet_now), np.nan)
                limited = speed_limited(state.swing_time, steps, swing_time)
                if np.array_equal(limited, state.swing_time):
                    break  # no swing lengthened: the next pass would find the same
                state.swing_time = limited
        state.swing_cost, clamped = self.swing_costs(command[0], command[1], state.swing_time, duty)
        return state, clamped, (feet_wcs, still_since)

    def _stillness(
        self, context, body: BodyState, R: np.ndarray, feet_bcs: np.ndarray, swinging: np.ndarray
    ):
        """(the feet's horizontal positions WCS (legs, 2) [m], since when each stance
        foot has stood still (legs,) [s]): still means it moved less than
        REST_FOOT_SPEED between samples, by the estimate, since the first sample (or the
        first after a gap: inputs that were not finite). A foot dragged over the ground
        stops for an instant where the drag and the WBC's hold turn it round (a 60 N
        drag): only a foot still for REST_STILL_TIME is settled."""
        progress = context.get_abstract_state(int(self._progress)).get_value()
        t = context.get_time()
        feet = (feet_bcs @ R.T)[:, :2] + body.position[:2]  # R: the body's rotation
        gap = t - progress.feet_time
        if progress.feet is None or not 0.0 < gap <= 1.5 * self._decision_period:
            # The first sample, or the first after samples with inputs not finite: the
            # feet are watched from now on.
            return feet, np.full(len(feet), t)
        moved = np.hypot(*(feet - progress.feet).T)
        moving = swinging | (moved >= REST_FOOT_SPEED * gap)
        return feet, np.where(moving, t, progress.still_since)

    def _update(self, context, state) -> None:
        start = time.perf_counter()
        tick = round(context.get_time() / self._control_period)
        progress = context.get_abstract_state(int(self._progress)).get_value()
        sample_work = 0.0
        if progress.deliberation is None:
            if tick < progress.next_sample - 1:
                return  # between decisions: nothing to do, nothing changes
            # The period's last tick: the scheduler reads the request a last time now, so
            # no lift of it is left for the next sample not to see. (And the first tick
            # of a run, or one after a skipped tick, samples at once.)
            state.get_mutable_discrete_state(int(self._lift)).set_value(np.zeros(len(self._legs)))
            if tick < progress.next_sample:
                return
            lift_state, clamped, stillness = self._sample(context)
            if lift_state is None:
                self._publish(state, None, clamped, 1, time.perf_counter() - start)
                progress = dataclasses.replace(progress, next_sample=self._next_sample(tick))
                state.get_mutable_abstract_state(int(self._progress)).set_value(progress)
                return
            feet, still_since = stillness  # for the next sample
            progress = dataclasses.replace(
                progress,
                deliberation=Deliberation(self.decider, lift_state, progress.guess),
                sampled=tick,
                compute_s=0.0,
                clamped=clamped,
                feet=feet,
                feet_time=context.get_time(),
                still_since=still_since,
            )
            sample_work = SAMPLE_WORK
        deliberation = progress.deliberation
        # This tick's share: what the decision is expected to take (the sample's work
        # too), less what it has done, over the ticks left to its deadline, and no less
        # than TICK_WORK; the deadline tick does all that is left.
        elapsed = tick - progress.sampled
        left = self._deadline - elapsed + 1
        done = deliberation.spent + (SAMPLE_WORK - sample_work)  # the sample's, once behind
        share = (progress.expected - done) / max(left, 1)
        budget = max(TICK_WORK, share) - sample_work if left > 1 else math.inf
        deliberation = deliberation.advanced(budget)
        compute = progress.compute_s + (time.perf_counter() - start)
        if deliberation.done:
            self._publish(state, deliberation, progress.clamped, elapsed + 1, compute)
            progress = _Progress(
                next_sample=self._next_sample(progress.sampled),
                expected=max(
                    SAMPLE_WORK + deliberation.spent, EXPECTED_WORK_DECAY * progress.expected
                ),
                guess=progress.guess
                if deliberation.guess_next is None
                else deliberation.guess_next,
                feet=progress.feet,
                feet_time=progress.feet_time,
                still_since=progress.still_since,
            )
        else:
            progress = dataclasses.replace(progress, deliberation=deliberation, compute_s=compute)
        state.get_mutable_abstract_state(int(self._progress)).set_value(progress)

    def _next_sample(self, sampled: int) -> int:
        """The tick of the next sample: the next decision boundary after ``sampled``."""
        return (sampled // self._ticks_per_decision + 1) * self._ticks_per_decision

    def _publish(self, state, deliberation, clamped: bool, ticks: int, compute: float) -> None:
        """The outputs of a decision (None: inputs not finite, nothing lifts)."""
        discrete = state.get_mutable_discrete_state()
        status = AdaptorStatus(discrete.get_value(int(self._status)).copy())
        status.decisions += 1
        status.decision_ticks = ticks
        if deliberation is None:
            status.invalid_inputs += 1
            status.lifts = 0
            discrete.set_value(int(self._lift), np.zeros(len(self._legs)))
        else:
            decision = deliberation.decision
            status.candidates = decision.candidates
            status.best_code = decision.best_code
            status.lifts = int(decision.lift.sum())
            status.cost = decision.cost
            status.cost_wait = decision.cost_wait
            status.swing_cost_clamped += int(clamped)
            discrete.set_value(int(self._lift), decision.lift.astype(float))
            discrete.set_value(int(self._swing_time), deliberation.state.swing_time)
        status.decision_time_s = compute
        discrete.set_value(int(self._status), status[:])


@dataclasses.dataclass(frozen=True)
class _Progress:
    """The adaptor's decision in progress (its abstract state): the Deliberation (None
    between decisions), the tick it was sampled on, its compute time so far [s],
    whether its swing-cost query was clamped, the tick of the next sample, the work the
    next decision is expected to take (EXPECTED_WORK_DECAY), and its guess at the best's
    lifts (Deliberation: the last scored best's; in the Context, so how a run splits its
    decisions over ticks depends on nothing outside it), and the feet at the last sample
    and since when each has stood still (GaitAdaptor._stillness, for settling steps).
    Never changed once made (each tick stores a new one): a copy may share it."""

    deliberation: Deliberation | None = None
    sampled: int = 0
    compute_s: float = 0.0
    clamped: bool = False
    next_sample: int = 0
    expected: float = 0.0
    guess: np.ndarray | None = None  # (legs,) bool; None: none yet (Deliberation's)
    feet: np.ndarray | None = None  # (legs, 2) the feet at the last sample, WCS [m]
    feet_time: float = math.nan  # [s] when
    still_since: np.ndarray | None = None  # (legs,) [s] since when each foot stands still

    def __deepcopy__(self, memo) -> _Progress:
        return self
