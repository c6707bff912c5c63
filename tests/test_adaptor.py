"""Module C, the Gait Adaptor: swing times (eqs. 17-20), the allowable set (eq. 22), the
batch cost (eq. 21), the lift-now-or-wait rule (eq. 24) and the Drake system."""

import dataclasses
import itertools
import math

import numpy as np
import pytest
from pydrake.common.value import AbstractValue
from pydrake.math import RollPitchYaw, RotationMatrix
from test_foothold_map import widest

from smartgait.adaptor import leg_lift
from smartgait.adaptor.leg_lift import (
    REST_TOLERANCE,
    CommandMotion,
    LegLiftDecider,
    LiftState,
    LiftWeights,
    all_combinations,
)
from smartgait.adaptor.swing_time import SwingTimeAdjuster, rotation_log

# A LittleStrong-like footprint (BR, BL, ML, FL, FR, MR) and a reach of 0.1 m in every
# direction: the numpy modules need no model.
NOMINAL = np.array(
    [[-0.3, -0.18], [-0.3, 0.18], [0.0, 0.22], [0.3, 0.18], [0.3, -0.18], [0.0, -0.22]]
)
RIGHT = NOMINAL[:, 1] < 0
FRONT = NOMINAL[:, 0] > 0
REACH = 0.1


def rates() -> np.ndarray:
    """A support rate growing with the legs in the air (as module B's does)."""
    up = all_combinations(6).sum(axis=1)
    return 70.0 * 6.0 / np.maximum(6 - up, 1)


def decider(support_rate=None, **kwargs) -> LegLiftDecider:
    table = rates() if support_rate is None else support_rate
    return LegLiftDecider(NOMINAL, np.full((6, 12), REACH), table, 0.33, **kwargs)


def state(**overrides) -> LiftState:
    values = dict(
        swinging=np.zeros(6, bool),
        remaining=np.zeros(6),
        ready=np.ones(6, bool),
        feet=NOMINAL.copy(),
        touch_down=NOMINAL.copy(),
        velocity=np.zeros(2),
        yaw_rate=0.0,
        velocity_error=np.zeros(2),
        tilt=np.zeros(2),
        swing_time=np.full(6, 0.24),
        swing_cost=np.full(6, 2.5),
        period=0.6,
        duty=0.6,
    )
    values.update(overrides)
    return LiftState(**values)


def inside_margin(points: np.ndarray, p: np.ndarray) -> float:
    """Signed distance of p inside the convex hull of ``points`` (> 0 inside), by the
    hull's edges (Andrew's monotone chain): an independent check of the decider's
    support-function test."""
    pts = sorted(map(tuple, points))

    def cross(o, a, b):
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower, upper = [], []
    for q in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], q) <= 0:
            lower.pop()
        lower.append(q)
    for q in reversed(pts):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], q) <= 0:
            upper.pop()
        upper.append(q)
    hull = lower[:-1] + upper[:-1]  # counter-clockwise
    margins = []
    for a, b in zip(hull, hull[1:] + hull[:1], strict=True):
        edge = np.subtract(b, a)
        margins.append(cross(a, b, p) / np.hypot(*edge))
    return min(margins)


# -- eq. (22): the allowable set --------------------------------------------------------


def random_states(count: int, seed: int = 3):
    rng = np.random.default_rng(seed)
    for _ in range(count):
        swinging = np.zeros(6, bool)
        swinging[rng.choice(6, size=rng.integers(0, 4), replace=False)] = True
        yield state(
            swinging=swinging,
            remaining=np.where(swinging, rng.uniform(0.01, 0.24, 6), 0.0),
            ready=rng.random(6) < 0.7,
            feet=NOMINAL + rng.uniform(-0.08, 0.08, (6, 2)),
            velocity=rng.uniform(-0.3, 0.3, 2),
        )


def test_allowed_candidates_keep_three_down_swings_up_and_only_ready_legs_lift():
    d = decider()
    combinations = all_combinations(6)
    for s in random_states(200):
        allowed = d.allowed(s)
        hold = d.code(s.swinging)
        assert allowed[hold], "holding the current stages is always allowed"
        for code in np.flatnonzero(allowed):
            stages = combinations[code]
            assert np.all(stages[s.swinging]), "a swinging leg was dropped"
            new = stages & ~s.swinging
            assert not np.any(new & ~s.ready), "a leg that is not ready lifts"
            if code != hold:
                assert (~stages).sum() >= 3, f"{stages} leaves fewer than three legs down"
                # The legs left down hold the body's centre (checked independently).
                assert inside_margin(s.feet[~stages], np.zeros(2)) >= d.min_support_margin - 1e-9


def test_the_support_condition_refuses_lifting_a_tripod_that_leaves_the_centre_outside():
    d = decider()
    # Three legs on the right side down only: the centre is outside their polygon.
    left = ~RIGHT
    assert not d.allowed(state())[d.code(left)]
    # Either tripod may lift from a level stand.
    tripod = np.array([True, False, True, False, True, False])  # BR, ML, FR
    assert d.allowed(state())[d.code(tripod)]
    assert d.allowed(state())[d.code(~tripod)]


# -- eqs. (21), (23), (24): the decision -------------------------------------------------


def travelled(s: LiftState, t: float) -> np.ndarray:
    """(x, y) the body's centre after ``t`` [s] on a command ramping toward its target
    at its acceleration limits, integrated numerically: an independent check of
    CommandMotion."""
    times = np.linspace(0.0, t, 20001)
    start = np.asarray(s.velocity, float)
    if s.target is None:
        return start * t
    change = np.asarray(s.target[:2], float) - start
    step = np.clip(
        change, -s.acceleration[:2] * times[:, None], s.acceleration[:2] * times[:, None]
    )
    return np.trapezoid(start + step, times, axis=0)


def test_the_command_motion_ramps_each_axis_to_its_target_and_holds():
    s = state(
        velocity=np.array([0.0, 0.3]),
        yaw_rate=0.5,
        target=np.array([0.4, -0.1, 0.5]),
        acceleration=np.array([1.0, 2.0, 2.0]),
    )
    motion = CommandMotion(s)
    times = np.array([0.0, 0.1, 0.2, 0.35, 0.6, 1.2])
    v, wz = motion.velocity(times)
    np.testing.assert_allclose(v.real, np.minimum(times, 0.4) * 1.0, atol=1e-12)
    np.testing.assert_allclose(v.imag, 0.3 - 2.0 * np.minimum(times, 0.2), atol=1e-12)
    np.testing.assert_allclose(wz, 0.5)  # the yaw rate is there already
    centre, heading = motion.travel(times)
    for t, c in zip(times, centre, strict=True):
        np.testing.assert_allclose([c.real, c.imag], travelled(s, t), atol=1e-8)
    np.testing.assert_allclose(heading, 0.5 * times)
    # The yaw rate ramps too: from 0.5 to -0.5 rad/s at 2 rad/s^2 (0.5 s).
    s.target = np.array([0.4, -0.1, -0.5])
    v, wz = CommandMotion(s).velocity(times)
    np.testing.assert_allclose(wz, 0.5 - 2.0 * np.minimum(times, 0.5), atol=1e-12)
    _, heading = CommandMotion(s).travel(times)
    ramp = np.minimum(times, 0.5)
    np.testing.assert_allclose(heading, 0.5 * times - ramp**2 - (times - ramp), atol=1e-12)
    # A target needs acceleration limits > 0, and both must be finite.
    for target, limits in (
        ([0.4, 0.0, 0.0], None),
        ([0.4, 0.0, 0.0], [1.0, 0.0, 1.0]),
        ([np.nan, 0, 0], [1.0, 1.0, 1.0]),
    ):
        with pytest.raises(ValueError, match="must be 3 finite values"):
            CommandMotion(state(target=np.array(target), acceleration=limits))
    # A command that holds (no target, or at it) is the constant-velocity case, exactly.
    for steady in (
        state(velocity=np.array([0.3, 0.1])),
        state(
            velocity=np.array([0.3, 0.1]), target=np.array([0.3, 0.1, 0.0]), acceleration=np.ones(3)
        ),
    ):
        motion = CommandMotion(steady)
        assert motion.steady
        centre, _ = motion.travel(times)
        assert np.array_equal(centre, times * complex(0.3, 0.1))


@pytest.mark.parametrize("seed", range(3))
def test_the_rollouts_support_rule_is_the_allowable_sets(seed):
    """The rollout's later lifts obey eq. (22)'s support rule as the decisions apply it:
    for one leg lifted now, ``liftable`` agrees with ``allowed`` on every state, and it
    is an independent hull check of the legs left down, now and when the first swing
    ends."""
    d = decider()
    for s in random_states(6, seed=seed):
        s.velocity = np.array([0.3, -0.1]) * seed
        if seed == 2:  # the command ramping toward another velocity
            s.target, s.acceleration = np.array([0.1, 0.15, 0.0]), np.array([1.0, 1.0, 2.0])
        s.ready = ~s.swinging
        feet = d.planar(s.feet)
        directions = d.directions(feet)
        projections = (feet[:, None] * directions).real
        air = np.asarray(s.swinging, bool)
        land = np.where(air, s.remaining, np.inf)
        centre = d.horizon(s, directions).centre
        got = d.liftable(projections[None], air[None], land[None], 0.0, s.swing_time, centre)[0]
        allowed = d.allowed(s, directions)
        for i in np.flatnonzero(~air):
            code = d.code(air) | (1 << i)
            assert got[i] == allowed[code], (i, code)
            down = ~air & (np.arange(6) != i)
            first_end = min([s.swing_time[i], *s.remaining[air]])
            holds = down.sum() >= 3 and all(
                inside_margin(s.feet[down], travelled(s, t)) >= 0.02 - 1e-9
                for t in (0.0, first_end)
            )
            # The support function's directions are the edge normals of the feet now:
            # exact for the polygon of any subset of them.
            assert got[i] == holds, (i, code)


def test_at_rest_and_level_nothing_lifts():
    decision = decider().decide(state())
    assert decision.candidates > 1
    assert not decision.lift.any()
    assert decision.best_code == 0  # no combination beats six legs down


def test_at_rest_a_foot_left_off_its_nominal_foothold_takes_a_settling_step():
    """At rest (the command zero) a still stance foot more than REST_TOLERANCE from its
    nominal foothold counts as beyond its reach by the difference, so the decider steps
    it back; not while it moves (dragged), not while the body moves, tilts or turns, not
    while walking, not within the tolerance, and not where its step would land off
    the nominal foothold anyway (beside forbidden ground)."""
    d = decider()
    tolerance = REST_TOLERANCE
    off = NOMINAL.copy()
    off[4] += [0.0, -(tolerance + 0.01)]  # FR 1 cm past the tolerance, outward
    still = np.ones(6, bool)
    excess = d.excess(d.planar(off)[None], np.zeros(1), state(feet=off, still=still))
    np.testing.assert_allclose(excess[0], np.r_[np.zeros(4), 0.01, 0.0], atol=1e-12)
    decision = d.decide(state(feet=off, still=still))
    assert decision.lift[4] and decision.cost < decision.cost_wait
    assert (~decision.lift).sum() >= 3
    # Where it lands: its nominal foothold (the scheduler's rule at rest).
    assert (
        abs(d.planned_footholds(state(feet=off), np.full(6, 0.24))[4] - d.planar(NOMINAL)[4])
        < 1e-12
    )
    within = NOMINAL.copy()
    within[4] += [0.0, -(tolerance - 0.002)]
    unmoved = (
        state(feet=within, still=still),  # within the tolerance
        state(feet=off, still=~np.eye(6, dtype=bool)[4]),  # the foot is moving
        state(feet=off),  # stillness not known
        state(feet=off, still=still, velocity_error=np.array([0.0, -0.05])),  # body moving
        state(feet=off, still=still, tilt=np.array([0.06, 0.0])),  # tilted
        state(feet=off, still=still, yaw_rate_error=0.15),  # turning
        state(feet=off, still=still, velocity=np.array([0.05, 0.0])),  # walking
    )
    for case in unmoved[:3]:
        assert not d.excess(d.planar(case.feet)[None], np.zeros(1), case).any()
        assert not d.decide(case).lift.any()
    for case in unmoved[3:]:  # not settled: the excess is the reach's (none here)
        assert not d.excess(d.planar(case.feet)[None], np.zeros(1), case).any()
    # Beside known forbidden ground over its nominal foothold the scheduler lands the
    # foot past the edge, more than the tolerance off: a foot standing there already is
    # not stepped again and again onto the same exit.
    exit_point = NOMINAL.copy()
    exit_point[4] = [0.35, -0.18]
    landing = np.full((6, 2), np.nan)
    landing[4] = exit_point[4]
    beside = state(feet=exit_point, still=still, landing=landing)
    assert not d.decide(beside).lift.any()
    # Settling off: the same displaced still foot stays down.
    assert not decider(rest_tolerance=math.inf).decide(state(feet=off, still=still)).lift.any()


def test_walking_forward_lifts_the_legs_that_reach_their_limit():
    d = decider()
    v = np.array([0.3, 0.0])
    # Fresh footholds, 10 cm inside the reach: no leg needs to move for a while: it waits.
    assert not d.decide(state(velocity=v)).lift.any()
    # 6 cm inside: the legs run out of reach 0.2 s from now, before a swing lifted then
    # could end (0.24 s): the legs left down would wait beyond their reach. One tripod
    # lifts now, the legs on the ground hold the body.
    inside = NOMINAL - [REACH - 0.06, 0.0]
    decision = d.decide(state(velocity=v, feet=inside))
    assert decision.lift.sum() == 3 and decision.cost < decision.cost_wait
    assert inside_margin(inside[~decision.lift], np.zeros(2)) > 0
    # A centimetre beyond: legs lift, three at most, and three stay down around the body.
    back = NOMINAL - [REACH + 0.01, 0.0]
    decision = d.decide(state(velocity=v, feet=back))
    assert decision.lift.any()
    assert decision.cost < decision.cost_wait
    assert (~decision.lift).sum() >= 3
    assert inside_margin(back[~decision.lift], np.zeros(2)) > 0


def test_a_push_keeps_the_legs_on_the_side_it_pushes_to_down():
    """A body moving off to the right (a velocity error) needs its centre of pressure to
    the right, under its capture point: lifting the right middle leg (the one farthest
    out on that side) costs more than lifting the left one."""
    d = decider()
    ml, mr = np.eye(6, dtype=bool)[2], np.eye(6, dtype=bool)[5]
    level, _ = d.costs(state(), np.array([ml, mr]))
    assert level[0] == pytest.approx(level[1])  # the footprint is symmetric
    pushed, _ = d.costs(state(velocity_error=np.array([0.0, -1.2])), np.array([ml, mr]))
    assert pushed[1] > pushed[0] + 1.0
    assert pushed[0] == pytest.approx(level[0])  # with the right legs down it stays inside


def reference_costs(d: LegLiftDecider, s: LiftState, lift: np.ndarray) -> tuple:
    """Eq. (21) for each candidate, lifting now and a step later, by a plain-Python
    rollout, step by step and leg by leg: the batch must agree with it."""
    w = d.weights
    t, dt = d.time_grid(s)
    delta = dt[0]
    bins = d.reach.shape[1]
    units = [
        np.array([math.cos(2 * math.pi * k / bins), math.sin(2 * math.pi * k / bins)])
        for k in range(bins)
    ]
    feet_c = s.feet[:, 0] + 1j * s.feet[:, 1]
    directions = [np.array([u.real, -u.imag]) for u in d.directions(feet_c)]  # unconjugated
    blocked = np.zeros(6, bool) if s.blocked_later is None else s.blocked_later

    def as_xy(z):
        return np.array([z.real, z.imag])

    def rule(i, t_land):
        return as_xy(d.planned_footholds(s, np.full(6, t_land))[i])

    def beyond(i, foot, tk):
        """Foot i's excess over its reach with the body at v t, heading w t."""
        yaw = s.yaw_rate * tk
        rel = foot - s.velocity * tk
        x = math.cos(yaw) * rel[0] + math.sin(yaw) * rel[1] - NOMINAL[i, 0]
        y = -math.sin(yaw) * rel[0] + math.cos(yaw) * rel[1] - NOMINAL[i, 1]
        return max(float(u @ [x, y]) - REACH for u in units)

    def in_strip(p, strip):
        cx, cy, angle, half_width, half_length = strip
        axis = np.array([math.cos(angle), math.sin(angle)])
        d_ = p - [cx, cy]
        across, along = float(axis @ d_), float(-axis[1] * d_[0] + axis[0] * d_[1])
        return abs(across) < half_width and abs(along) < half_length, across, axis

    def later_foothold(i, t_land):
        p = rule(i, t_land)
        for strip in [] if s.forbidden is None else s.forbidden:
            inside, across, axis = in_strip(p, strip)
            if not inside:
                continue
            nearer = 1.0 if across >= 0 else -1.0
            clearances = leg_lift.EXIT_CLEARANCES
            sides = [sign * nearer * (strip[3] + c) for c in clearances for sign in (1, -1)]
            for side in sides:  # both edges at each clearance in turn, the edge itself last
                e = p + (side - across) * axis
                free = not any(in_strip(e, other)[0] for other in s.forbidden)
                stance_end = t_land + s.duty * s.period
                if free and beyond(i, e, t_land) <= 1e-9 and beyond(i, e, stance_end) <= 1e-9:
                    p = e
                    break
            else:
                return None
        return p

    def holds_after(air, land, foot, i, t0, t1, also=None):
        """Eq. (22)'s support rule for lifting leg i (and the row's lifts ``also``) at
        t0 with the legs of ``air`` in the air: three down, and the centre at t0 and when
        the first swing ends inside the polygon of the feet down by the margin, on the
        decision's directions."""
        up = [air[j] or j == i or (also is not None and also[j]) for j in range(6)]
        if sum(not u for u in up) < d.min_stance_legs:
            return False
        ends = [land[j] for j in range(6) if air[j]]
        ends += [t0 + s.swing_time[j] for j in range(6) if up[j] and not air[j]]
        first_end = min(ends)
        points = [foot[j] for j in range(6) if not up[j]]
        for tc in (t0, first_end):
            centre = s.velocity * tc
            distance = max(
                float(u @ centre) - max(float(u @ p) for p in points) for u in directions
            )
            if distance > -d.min_support_margin:
                return False
        return True

    def row_cost(row, delay):
        air = list(s.swinging)
        land = [s.remaining[i] if s.swinging[i] else math.inf for i in range(6)]
        target = [s.touch_down[i].copy() for i in range(6)]
        foot = [s.feet[i].copy() for i in range(6)]
        energy = balance = workspace = velocity = position = 0.0
        for k, tk in enumerate(t):
            for i in range(6):
                if air[i] and land[i] <= tk:
                    air[i], foot[i] = False, target[i]
            if k == delay:
                for i in np.flatnonzero(row):
                    if delay == 0 and s.landing is not None and np.isfinite(s.landing[i]).all():
                        where = s.landing[i]
                    elif delay == 1 and s.landing is not None and np.isfinite(s.landing[i]).all():
                        where = (
                            s.landing[i]
                            + rule(i, delta + s.swing_time[i])
                            - rule(i, s.swing_time[i])
                        )
                    else:
                        where = later_foothold(i, k * delta + s.swing_time[i])
                    if where is None or (delay == 1 and blocked[i]):
                        continue
                    if delay == 1 and not holds_after(
                        air, land, foot, i, delta, delta + s.swing_time[i], also=row
                    ):
                        continue
                    air[i], land[i], target[i] = True, k * delta + s.swing_time[i], where
                    energy += s.swing_cost[i]
            excess = [beyond(i, foot[i], tk) for i in range(6)]
            if k >= 1:  # later decisions lift legs beyond their reach, the furthest first
                for i in sorted(range(6), key=lambda j: -excess[j]):
                    if air[i] or excess[i] <= 0 or blocked[i]:
                        continue
                    if not holds_after(air, land, foot, i, k * delta, k * delta + s.swing_time[i]):
                        continue
                    where = later_foothold(i, k * delta + s.swing_time[i])
                    if where is None:
                        continue
                    air[i], land[i], target[i] = True, k * delta + s.swing_time[i], where
                    energy += s.swing_cost[i]
            code = sum(1 << j for j in range(6) if air[j])
            energy += d.support_rate[code] * delta
            points = [foot[i] for i in range(6) if not air[i]]
            workspace += sum(
                w.workspace * max(excess[i], 0.0) ** 2 * delta for i in range(6) if not air[i]
            )
            h, g = d.height, d.gravity
            offset = math.sqrt(h / g) * s.velocity_error + h * np.array([s.tilt[1], -s.tilt[0]])
            needed = s.velocity * tk + math.exp(-tk / max(s.swing_time)) * offset
            signed = max(float(u @ needed) - max(float(u @ p) for p in points) for u in directions)
            acceleration = g / h * min(max(signed, 0.0), h)
            velocity += acceleration * delta
            position += velocity * delta
            balance += (
                w.acceleration * acceleration**2
                + w.velocity * velocity**2
                + w.position * position**2
            ) * delta
        return w.energy * energy + balance + workspace

    return (
        np.array([row_cost(row, 0) for row in lift]),
        np.array([row_cost(row, 1) for row in lift]),
    )


def batch_case(d: LegLiftDecider, case: int) -> LiftState:
    """A random state of the batch tests; cases 2 and 3 with known terrain."""
    s = list(random_states(4, seed=11))[case]
    s.velocity_error = np.array([0.1, -0.2]) * case
    s.tilt = np.array([0.05, -0.02]) * case
    s.yaw_rate = 0.3 * (case - 1.5)
    if case >= 2:
        # Known terrain where it matters: a stance leg nearly out of reach (the reflex
        # lifts it within the horizon) would land on forbidden ground by the rule; the
        # scheduler's landings now for the ready legs; another leg blocked later.
        s.velocity = np.array([0.3, 0.0])
        leg = int(np.flatnonzero(~s.swinging)[0])
        s.feet[leg] = NOMINAL[leg] - [REACH - 0.02, 0.0]
        t_land = d.time_grid(s)[0][:, None] + s.swing_time
        ahead = d.planned_footholds(s, t_land)[2, leg]
        s.forbidden = np.array([[ahead.real + 0.01 * case, ahead.imag, 0.1 * case, 0.05, 1.0]])
        s.landing = np.where(s.ready[:, None], NOMINAL + [0.03, 0.0], np.nan)
        s.blocked_later = np.arange(6) == (leg + 1)
        moved = d.later_footholds(s, t_land)[:, leg]
        rule = d.planned_footholds(s, t_land)[:, leg]
        assert np.any(np.isfinite(moved) & (moved != rule)), "no foothold moved off the strip"
    return s


@pytest.mark.parametrize("case", range(4))
def test_batch_cost_equals_the_per_candidate_loop(case):
    d = decider()
    s = batch_case(d, case)
    lifts = all_combinations(6)[d.allowed(s)] & ~s.swinging
    now, wait = d.costs(s, lifts)
    if case >= 2:  # and the terrain changes what the candidates cost
        free_ground = LiftState(**{**vars(s), "forbidden": None})
        assert not np.allclose(now, d.costs(free_ground, lifts)[0])
    ref_now, ref_wait = reference_costs(d, s, lifts)
    np.testing.assert_allclose(now, ref_now, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(wait, ref_wait, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("case", range(4))
def test_a_rows_cost_and_the_decision_do_not_depend_on_the_rest_of_the_batch(case):
    """decide() carries J+ of a guess at the best (the last decision's) in its batch: a
    row's cost is the same to the last bit alone, in any batch and in any order, and the
    decision is the same whatever the guess."""
    d = decider()
    s = batch_case(d, case)
    lifts = all_combinations(6)[d.allowed(s)] & ~s.swinging
    rows = np.concatenate([lifts, lifts])
    delay = np.repeat([0, 1], len(lifts))
    batch = d.rollout(s, rows, delay)
    alone = np.array([d.rollout(s, rows[j : j + 1], delay[j : j + 1])[0] for j in range(len(rows))])
    reverse = d.rollout(s, rows[::-1], delay[::-1])[::-1]
    assert np.array_equal(batch, alone) and np.array_equal(batch, reverse)
    fresh = decider().decide(s)
    assert fresh.candidates == len(lifts) > 1 and fresh.lift.any()
    for guess in [*lifts, np.ones(6, bool)]:
        d._guess = guess.copy()
        got = d.decide(s)
        assert np.array_equal(got.lift, fresh.lift) and got.best_code == fresh.best_code
        assert (got.cost, got.cost_wait) == (fresh.cost, fresh.cost_wait)


def same_decision(a, b) -> bool:
    return (
        np.array_equal(a.lift, b.lift)
        and np.array_equal(a.best, b.best)
        and a.best_code == b.best_code
        and a.candidates == b.candidates
        and all(
            x == y or (math.isnan(x) and math.isnan(y))
            for x, y in ((a.cost, b.cost), (a.cost_wait, b.cost_wait))
        )
    )


@pytest.mark.parametrize("case", range(4))
def test_a_decision_worked_out_in_pieces_is_the_one_worked_out_at_once(case):
    """The adaptor spreads a decision over control ticks (Deliberation): in any split,
    one piece a call to all at once, with the guess right or wrong (a second rollout),
    the decision is decide()'s to the last bit, and a deliberation left behind is as it
    was (a Context's copy may share it)."""
    from smartgait.adaptor.leg_lift import Deliberation

    s = batch_case(decider(), case)
    lifts = all_combinations(6)[decider().allowed(s)] & ~s.swinging
    for guess in (np.zeros(6, bool), lifts[-1], np.ones(6, bool)):
        d = decider()
        d._guess = guess.copy()
        expected = d.decide(s)
        for budget in (0.0, 1.0, 2.7, Deliberation.HORIZON_WORK, math.inf):
            d._guess = guess.copy()
            deliberation, calls = Deliberation(d, s, guess), 0
            while not deliberation.done:
                before = deliberation
                pieces, spent = before.pieces, before.spent
                deliberation = before.advanced(budget)
                calls += 1
                assert (before.pieces, before.spent, before.done) == (pieces, spent, False)
                assert deliberation.pieces > pieces
            assert same_decision(deliberation.decision, expected), (budget, guess)
            assert (calls == 1) == (budget == math.inf) or expected.candidates == 1
        # Advanced twice from the same point part-way (before every piece, the J+
        # rollout's too), a deliberation does the same work and decides the same both
        # times.
        point = Deliberation(d, s, guess)
        while not point.done:
            first, again = point.advanced(math.inf), point.advanced(math.inf)
            assert (first.spent, first.pieces) == (again.spent, again.pieces)
            assert same_decision(first.decision, again.decision)
            point = point.advanced(0.0)
        # No piece does more than the horizon or the rollout of the batch (its rows and
        # the guess's).
        point, works = Deliberation(d, s, guess), []
        while not point.done:
            works.append(point.work(0.0))
        batch = Deliberation.ROLLOUT_WORK + Deliberation.ROW_WORK * (len(lifts) + 1)
        assert max(works) <= max(Deliberation.HORIZON_WORK, batch) + 1e-9


@pytest.mark.parametrize("count", [*range(18), 60, 127, 128, 129, 136, 255, 256, 257, 1031, 4097])
def test_the_compiled_rollout_sums_as_numpy_does(count):
    """The compiled rollout's sums are numpy's pairwise summation, to the last bit (so
    its costs are those of the whole-array form it replaced, whatever the horizon's
    length): on values spread over ten decades, where the order shows."""
    from smartgait.adaptor.pairwise_sum import pairwise_sum

    rng = np.random.default_rng(count)
    values = rng.standard_normal(count) * 10.0 ** rng.uniform(-5, 5, count)
    assert pairwise_sum(values) == values.sum()


def test_a_rollout_of_rows_the_wrong_shape_is_named():
    from smartgait.adaptor.leg_lift import play_rollout

    d = decider()
    s = batch_case(d, 0)
    with pytest.raises(ValueError, match=r"lift has shape \(2, 5\) and delay \(2,\): must be"):
        play_rollout(d, s, np.zeros((2, 5), bool), np.zeros(2, int), d.horizon(s))


def test_no_decision_waits_on_the_compiler():
    """A decider compiles the rollout for the argument types a decision passes when it is
    made (``rollout_kernel.warm_up``): decisions after it, with and without known
    terrain and a ramping command, on read-only and strided inputs too, and the support
    checks compile nothing more."""
    import numba

    from smartgait.adaptor import rollout_kernel

    if numba.config.DISABLE_JIT:
        pytest.skip("NUMBA_DISABLE_JIT is set: nothing is compiled")
    kernels = (rollout_kernel.play, rollout_kernel.liftable, rollout_kernel.supported)
    d = decider()
    compiled = [len(f.signatures) for f in kernels]
    assert min(compiled) >= 1
    for case in range(4):
        d.decide(batch_case(d, case))
    s = batch_case(d, 3)
    s.target, s.acceleration = np.array([0.1, 0.15, 0.0]), np.array([1.0, 1.0, 2.0])
    d.decide(s)
    for name in ("swinging", "remaining", "swing_time", "swing_cost"):
        value = np.repeat(np.asarray(getattr(s, name)), 2)[::2]  # strided
        value.flags.writeable = False
        setattr(s, name, value)
    d.decide(s)
    feet = d.planar(s.feet)
    directions = d.directions(feet)
    projections = (feet[:, None] * directions).real
    centre = d.horizon(s, directions).centre
    air = np.asarray(s.swinging)
    land = np.where(air, s.remaining, np.inf)
    d.supported(projections, air, land, 0.0, centre)
    d.liftable(projections[None], air[None], land[None], 0.0, s.swing_time, centre)
    assert [len(f.signatures) for f in kernels] == compiled


def test_inputs_the_compiled_loops_would_read_past_are_named():
    """The compiled loops check no bounds: a per-leg input of another length, or support
    arrays for another number of legs, is a ValueError naming it (not numbers read from
    past the array's end)."""
    d = decider()
    s = batch_case(d, 0)
    lift, delay = np.eye(6, dtype=bool), np.zeros(6, int)
    for name, value in (
        ("swing_cost", np.array([2.5])),
        ("swing_time", np.array([0.24])),
        ("remaining", np.zeros(3)),
        ("swinging", np.zeros(3, bool)),
    ):
        bad = LiftState(**{**vars(s), name: value})
        with pytest.raises(
            ValueError, match=rf"{name} has shape \({len(value)},\): must be \(6,\)"
        ):
            d.rollout(bad, lift, delay, d.horizon(s))
    feet = d.planar(s.feet)
    directions = d.directions(feet)
    projections = (feet[:, None] * directions).real
    centre = d.horizon(s, directions).centre
    air = np.zeros(6, bool)
    with pytest.raises(ValueError, match=r"projections has shape \(2, 8, \d+\) and air \(2, 6\)"):
        d.liftable(
            np.zeros((2, 8, len(directions))),
            air[None].repeat(2, 0),
            0.0,
            0.0,
            s.swing_time,
            centre,
        )
    with pytest.raises(ValueError, match=r"air \(7,\): must be"):
        d.supported(projections, np.zeros(7, bool), 0.0, 0.0, centre)
    with pytest.raises(ValueError, match=r"swing_time has shape \(1,\)"):
        d.liftable(projections[None], air[None], 0.0, 0.0, np.array([0.2]), centre)
    # And the support check keeps the leading shape of its arrays.
    assert d.supported(projections, air, np.inf, 0.0, centre).shape == ()
    many = np.broadcast_to(air, (2, 3, 6))
    stacked = np.broadcast_to(projections, (2, 3, *projections.shape))
    assert d.supported(stacked, many, np.inf, 0.0, centre).shape == (2, 3)


# -- eqs. (17)-(20): swing times ---------------------------------------------------------

FEET_3D = np.column_stack([NOMINAL, np.full(6, -0.31)])


@pytest.mark.parametrize("velocity", [(0.0, 0.0), (0.3, 0.0), (-0.2, 0.0), (0.2, 0.05)])
def test_a_body_toppling_to_one_side_shortens_that_sides_swings(velocity):
    adjuster = SwingTimeAdjuster()
    level = np.eye(3)
    rolled_right = RollPitchYaw(0.1, 0.0, 0.0).ToRotationMatrix().matrix()  # right side down
    times = adjuster.swing_times(
        0.24, FEET_3D, rolled_right, np.zeros(3), level, np.zeros(3), velocity
    )
    assert np.all(times[RIGHT] < 0.24 - 0.01)
    np.testing.assert_allclose(times[~RIGHT], 0.24)  # never longer than the benchmark
    # Rolling toward the right (no tilt yet): the rate alone does it too.
    times = adjuster.swing_times(
        0.24, FEET_3D, level, np.array([0.5, 0, 0]), level, np.zeros(3), velocity
    )
    assert np.all(times[RIGHT] < 0.24) and np.all(times[~RIGHT] == 0.24)


def test_walking_sideways_the_tip_height_weighs_in_as_eq_20_says():
    """With the tips' height in B l_i, walking sideways (n = [0, 1, 1]) adds the lever
    -l_z n_y = 0.31 m to every leg's roll term: toppling toward the direction of travel
    shortens every swing (the far side's most), toppling against it none."""
    adjuster = SwingTimeAdjuster()
    level = np.eye(3)
    rolled_left = RollPitchYaw(-0.1, 0.0, 0.0).ToRotationMatrix().matrix()
    left = (0.0, 0.2)
    times = adjuster.swing_times(0.24, FEET_3D, rolled_left, np.zeros(3), level, np.zeros(3), left)
    assert np.all(times < 0.24) and np.all(times[~RIGHT] < times[RIGHT])
    rolled_right = RollPitchYaw(0.1, 0.0, 0.0).ToRotationMatrix().matrix()
    times = adjuster.swing_times(0.24, FEET_3D, rolled_right, np.zeros(3), level, np.zeros(3), left)
    np.testing.assert_allclose(times, 0.24)


def test_nose_down_shortens_the_front_swings_and_the_cap_holds():
    adjuster = SwingTimeAdjuster(max_shortening=0.4)
    nose_down = RollPitchYaw(0.0, 0.1, 0.0).ToRotationMatrix().matrix()
    times = adjuster.swing_times(
        0.24, FEET_3D, nose_down, np.zeros(3), np.eye(3), np.zeros(3), (0, 0)
    )
    assert np.all(times[FRONT] < 0.24) and np.all(times[~FRONT] == 0.24)
    # A big tilt: clipped at dt_max = 0.4 T_sw.
    tipped = RollPitchYaw(0.0, 1.0, 0.0).ToRotationMatrix().matrix()
    times = adjuster.swing_times(0.24, FEET_3D, tipped, np.zeros(3), np.eye(3), np.zeros(3), (0, 0))
    np.testing.assert_allclose(times[FRONT], 0.6 * 0.24)


def test_level_and_on_target_changes_no_swing_time():
    adjuster = SwingTimeAdjuster()
    times = adjuster.swing_times(
        0.3, FEET_3D, np.eye(3), np.zeros(3), np.eye(3), np.zeros(3), (0.2, 0)
    )
    np.testing.assert_allclose(times, 0.3)


def test_the_direction_of_eq_19_is_continuous_through_rest():
    adjuster = SwingTimeAdjuster(direction_speed=0.05)
    np.testing.assert_allclose(adjuster.direction((0.0, 0.0)), [0, 0, 1])
    np.testing.assert_allclose(adjuster.direction((0.3, -0.4)), [0.6, -0.8, 1])  # eq. 19
    np.testing.assert_allclose(adjuster.direction((0.01, 0.0)), [0.2, 0, 1])  # fading in


@pytest.mark.parametrize("angle", [0.0, 1e-8, 0.3, 2.0, math.pi - 1e-6, math.pi])
def test_rotation_log_matches_drake(angle):
    rng = np.random.default_rng(int(angle * 1000))
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    from pydrake.common.eigen_geometry import AngleAxis

    R = RotationMatrix(AngleAxis(angle, axis)).matrix()
    log = rotation_log(R)
    assert np.linalg.norm(log) == pytest.approx(angle, abs=1e-6)
    if 1e-6 < angle < math.pi - 1e-3:
        np.testing.assert_allclose(log, angle * axis, atol=1e-6)
    # Whatever the sign near pi, it is the same rotation.
    if angle > 1e-6:
        back = RotationMatrix(AngleAxis(np.linalg.norm(log), log / np.linalg.norm(log)))
        np.testing.assert_allclose(back.matrix(), R, atol=1e-5)


# -- bad arguments -----------------------------------------------------------------------


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(horizon_periods=0.5), "horizon_periods = 0.5: must be >= 1"),
        (dict(min_stance_legs=2), "min_stance_legs = 2: must be an integer in [3, 6]"),
        (dict(horizon_steps=2), "horizon_steps = 2: must be an integer >= 4"),
        (dict(min_support_margin=-0.01), "min_support_margin = -0.01 m: must be >= 0"),
        (dict(weights=LiftWeights(workspace=-1.0)), "weights.workspace = -1.0"),
        (dict(short_step_strokes=(1.0, 1.5)), "must be shares in [0, 1], at least one"),
        (dict(short_step_strokes=()), "must be shares in [0, 1], at least one"),
        (dict(rest_tolerance=0.0), "rest_tolerance = 0.0 m: must be > 0"),
        (dict(rest_tolerance=math.nan), "rest_tolerance = nan m: must be > 0"),
    ],
)
def test_bad_decider_arguments_are_named(kwargs, message):
    with pytest.raises(ValueError, match=message.replace("[", r"\[").replace("]", r"\]")):
        decider(**kwargs)


def test_bad_tables_are_named():
    with pytest.raises(ValueError, match=r"reach has shape \(6, 2\)"):
        LegLiftDecider(NOMINAL, np.full((6, 2), 0.1), rates(), 0.33)
    with pytest.raises(ValueError, match=r"support_rate has shape \(32,\): must be \(64,\)"):
        LegLiftDecider(NOMINAL, np.full((6, 12), 0.1), np.ones(32), 0.33)
    with pytest.raises(ValueError, match="body_height = 0.0 m"):
        LegLiftDecider(NOMINAL, np.full((6, 12), 0.1), rates(), 0.0)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(kp=(1.0, -1.0, 1.0)), "kp = "),
        (dict(kd=(1.0, 1.0)), "kd = "),
        (dict(max_shortening=1.0), r"max_shortening = 1.0: must be in \[0, 1\)"),
        (dict(direction_speed=0.0), "direction_speed = 0.0 m/s: must be > 0"),
    ],
)
def test_bad_swing_time_arguments_are_named(kwargs, message):
    with pytest.raises(ValueError, match=message):
        SwingTimeAdjuster(**kwargs)


# -- with the robot: the swing-cost table and the Drake system -----------------------------


@pytest.fixture(scope="module")
def library(robot):
    from smartgait.swing.library import SwingLibrary

    return SwingLibrary.load(robot)


def test_the_swing_cost_table_matches_the_library(robot, library):
    from smartgait.adaptor.swing_cost import SwingCostTable

    table = SwingCostTable.from_library(library, robot.leg_names)
    for vx, vy, duty in itertools.product((0.0, 0.33, -0.6), (0.0, 0.21, -0.4), (0.55, 0.8)):
        times = np.linspace(0.12, 0.5, 6)
        costs, clamped = table(vx, vy, times, duty)
        assert not clamped
        for i, leg in enumerate(robot.leg_names):
            expected, why = library.swing_cost(leg, vx, vy, times[i], duty)
            if expected is not None:
                assert costs[i] == pytest.approx(float(expected), rel=1e-9)
    _, clamped = table(2.0, 0.0, np.full(6, 0.2), 0.6)
    assert clamped


@pytest.fixture(scope="module")
def adaptor(robot, library):
    from smartgait.adaptor.gait_adaptor import GaitAdaptor

    return GaitAdaptor(robot, library)


def fixed_context(robot, adaptor, command, feet_shift=(0.0, 0.0), roll=0.0):
    from smartgait.messages import BodyState, GaitRhythm, LegRhythm

    context = adaptor.CreateDefaultContext()
    feet = robot.standing_feet_lcs()
    shifted = {leg: p + [feet_shift[0], feet_shift[1], 0.0] for leg, p in feet.items()}
    rotation = RotationMatrix(RollPitchYaw(roll, 0.0, 0.0))
    body = BodyState(np.array([0.0, 0.0, 0.33]), rotation, np.zeros(3), np.zeros(3))
    rhythm = GaitRhythm(legs={leg: LegRhythm() for leg in robot.leg_names})
    adaptor.GetInputPort("body_state").FixValue(context, body.to_vector())
    adaptor.GetInputPort("joint_position").FixValue(context, robot.feet_to_joints(shifted))
    adaptor.GetInputPort("rhythm").FixValue(context, AbstractValue.Make(rhythm))
    adaptor.GetInputPort("body_reference").FixValue(context, np.r_[0, 0, 0.33, np.zeros(9)])
    adaptor.GetInputPort("command").FixValue(context, np.asarray(command, float))
    adaptor.GetInputPort("period_duty").FixValue(context, [0.6, 0.6])
    return context


def outputs(adaptor, context):
    from smartgait.messages import AdaptorStatus

    lift, swing_time, status = (
        adaptor.GetOutputPort(name).Eval(context).copy()
        for name in ("lift_request", "swing_time", "status")
    )
    return lift, swing_time, AdaptorStatus(status)


def decide(adaptor, context, ticks=None):
    """Ticks the adaptor (fixed inputs) until its next decision is published: (lift
    request, swing times, status); with ``ticks``, the number of ticks it took too."""
    from pydrake.systems.analysis import Simulator

    simulator = Simulator(adaptor, context)
    before = outputs(adaptor, context)[2].decisions
    start = context.get_time()
    for tick in range(1, 12):
        # Halfway to the next tick: this one's update is done, the next one's is not.
        simulator.AdvanceTo(start + (tick - 0.5) * adaptor._control_period)
        lift, swing_time, status = outputs(adaptor, context)
        if status.decisions > before:
            return (lift, swing_time, status, tick) if ticks else (lift, swing_time, status)
    raise AssertionError("no decision published within 11 control ticks")


def test_the_adaptor_system_holds_at_rest_and_lifts_when_the_feet_run_out(robot, adaptor):
    n = len(robot.leg_names)
    assert adaptor.GetOutputPort("lift_request").size() == n
    assert adaptor.GetOutputPort("swing_time").size() == n
    lift, swing_time, status = decide(adaptor, fixed_context(robot, adaptor, [0, 0, 0]))
    assert not lift.any()
    np.testing.assert_allclose(swing_time, 0.4 * 0.6)
    assert status.candidates > 1 and status.decisions == 1 and status.decision_time_s > 0
    # Walking forward, every foot 9 cm back (the corner legs reach 8): it lifts, and
    # three or more stay down.
    context = fixed_context(robot, adaptor, [0.3, 0, 0], feet_shift=(-0.09, 0.0))
    lift, _, status = decide(adaptor, context)
    assert 1 <= lift.sum() <= 3 and status.lifts == lift.sum()
    assert status.cost < status.cost_wait


def test_the_adaptor_system_settles_feet_that_have_stood_still_for_its_time(robot, adaptor):
    """At rest with every foot 3 cm off its nominal foothold: nothing lifts until the feet
    have been watched standing still for REST_STILL_TIME, then a settling step does; a
    foot that moves between samples is watched afresh."""
    from pydrake.systems.analysis import Simulator

    from smartgait.adaptor.gait_adaptor import REST_STILL_TIME

    context = fixed_context(robot, adaptor, [0, 0, 0], feet_shift=(0.0, -0.03))
    simulator = Simulator(adaptor, context)
    period = adaptor._decision_period
    first_lift = None
    t = 0.0
    while t < REST_STILL_TIME + 5 * period and first_lift is None:
        t += adaptor._control_period
        simulator.AdvanceTo(t)
        lift, _, _ = outputs(adaptor, context)
        if lift.any():
            first_lift = t
    assert first_lift is not None and first_lift >= REST_STILL_TIME
    # The same, but the feet move 1 cm between samples: never still, nothing lifts.
    context = fixed_context(robot, adaptor, [0, 0, 0], feet_shift=(0.0, -0.03))
    simulator = Simulator(adaptor, context)
    for k in range(1, round((REST_STILL_TIME + 5 * period) / period)):
        shift = (0.0, -0.03 - 0.01 * (k % 2))
        feet = {leg: p + [shift[0], shift[1], 0.0] for leg, p in robot.standing_feet_lcs().items()}
        adaptor.GetInputPort("joint_position").FixValue(context, robot.feet_to_joints(feet))
        for _ in range(adaptor._ticks_per_decision):
            simulator.AdvanceTo(simulator.get_context().get_time() + adaptor._control_period)
            assert not outputs(adaptor, context)[0].any()


def test_the_adaptor_system_shortens_the_swings_on_the_side_it_tips_to(robot, adaptor):
    _, swing_time, _ = decide(adaptor, fixed_context(robot, adaptor, [0, 0, 0], roll=0.08))
    right = np.array([robot.params.standing.footprint[leg][1] < 0 for leg in robot.leg_names])
    assert np.all(swing_time[right] < 0.24) and np.all(swing_time[~right] == pytest.approx(0.24))


def test_the_adaptor_system_holds_on_nonfinite_inputs_and_refuses_a_slow_rate(robot, adaptor):
    from smartgait.adaptor.gait_adaptor import GaitAdaptor

    context = fixed_context(robot, adaptor, [np.nan, 0, 0])
    lift, _, status = decide(adaptor, context)
    assert not lift.any() and status.invalid_inputs == 1
    with pytest.raises(ValueError, match=r"decision_period = 0.05 s: must be in \(0, 0.02\]"):
        GaitAdaptor(robot, decision_period=0.05)


def tick_by_tick(adaptor, context, ticks):
    """The adaptor's outputs after each of ``ticks`` control ticks (fixed inputs)."""
    from pydrake.systems.analysis import Simulator

    simulator = Simulator(adaptor, context)
    seen = []
    for tick in range(ticks):
        # Halfway to the next tick: this one's update is done, the next one's is not.
        simulator.AdvanceTo((tick + 0.5) * adaptor._control_period)
        seen.append(outputs(adaptor, context))
    return seen


def test_the_adaptor_works_a_decision_out_over_ticks_and_publishes_it_in_its_period(robot, adaptor):
    """Walking forward with every foot 9 cm back: the decision to lift is sampled at the
    period's first tick, worked out over the ticks to its deadline and published then,
    the same as decide() on what the ports said; the next sample, a period later, clears
    the request first."""
    context = fixed_context(robot, adaptor, [0.3, 0, 0], feet_shift=(-0.09, 0.0))
    expected = adaptor.decider.decide(adaptor.lift_state(context)[0])
    assert expected.lift.any()
    period = adaptor._ticks_per_decision
    seen = tick_by_tick(adaptor, context, 2 * period)
    decisions = [status.decisions for _, _, status in seen]
    first = decisions.index(1)  # the tick (0-based) that published the first decision
    assert first == adaptor._deadline == 1, "worked out over ticks, done by its deadline"
    assert seen[first][2].decision_ticks == first + 1 and seen[first][2].decision_time_s > 0
    assert not any(lift.any() for lift, _, _ in seen[:first])
    assert np.array_equal(seen[first][0], expected.lift.astype(float))
    # The period's last tick clears the request; the next decision is published again.
    assert seen[period - 2][0].any() and not seen[period - 1][0].any()
    assert decisions[period] == 1 and decisions[-1] == 2
    assert seen[period + adaptor._deadline][0].any()


def test_a_decision_is_published_by_its_deadline_however_little_a_tick_may_do(
    robot, library, monkeypatch
):
    """With almost no work a tick and nothing expected, a decision takes a piece a tick
    until its deadline (here the latest, the period's last tick but one), which does the
    rest, and lifts as decide() would; every later decision is published by its own."""
    from smartgait.adaptor import gait_adaptor

    monkeypatch.setattr(gait_adaptor, "TICK_WORK", 1e-3)
    monkeypatch.setattr(gait_adaptor, "SAMPLE_WORK", 0.0)
    slow = gait_adaptor.GaitAdaptor(robot, library, deadline_ticks=3)
    context = fixed_context(robot, slow, [0.3, 0, 0], feet_shift=(-0.09, 0.0))
    expected = slow.decider.decide(slow.lift_state(context)[0])
    period = slow._ticks_per_decision
    assert period == 5
    seen = tick_by_tick(slow, context, 3 * period)
    decisions = np.array([status.decisions for _, _, status in seen])
    published = np.flatnonzero(np.diff(decisions, prepend=0) > 0)
    assert len(published) == 3 and published[0] == period - 2
    assert np.all(published % period <= period - 2)
    assert seen[published[0]][2].decision_ticks == period - 1
    assert all(np.array_equal(seen[k][0], expected.lift.astype(float)) for k in published)


def test_a_heavy_decision_spreads_over_the_ticks_to_its_deadline(robot, library, monkeypatch):
    """A decision expected to take E units does about E / (deadline + 1) a tick (the
    sample's share less its own work), a piece's overrun at most over; one expected to
    be light does TICK_WORK a tick and the deadline tick the rest."""
    from smartgait.adaptor import gait_adaptor
    from smartgait.adaptor.leg_lift import Deliberation

    work = []
    advanced = Deliberation.advanced

    def recorded(self, budget):
        other = advanced(self, budget)
        work.append(other.spent - self.spent)
        return other

    monkeypatch.setattr(Deliberation, "advanced", recorded)
    # Small ticks, so that this decision (five pieces) is heavy for four of them.
    monkeypatch.setattr(gait_adaptor, "TICK_WORK", 0.3)
    monkeypatch.setattr(gait_adaptor, "SAMPLE_WORK", 0.5)
    adaptor = gait_adaptor.GaitAdaptor(robot, library, deadline_ticks=3)
    context = fixed_context(robot, adaptor, [0.3, 0, 0], feet_shift=(-0.09, 0.0))
    need = Deliberation(adaptor.decider, adaptor.lift_state(context)[0], np.zeros(6, bool))
    need.work(math.inf)
    assert need.spent > 4 * gait_adaptor.TICK_WORK, "too light a decision to spread"
    for expected, ticks in ((gait_adaptor.SAMPLE_WORK + need.spent, 4), (1.0, None)):
        state = context.get_mutable_abstract_state(int(adaptor._progress))
        state.set_value(dataclasses.replace(state.get_value(), expected=expected))
        # The same decision worked out at once, with the guess the Context holds now.
        whole = Deliberation(
            adaptor.decider, adaptor.lift_state(context)[0], state.get_value().guess
        )
        whole.work(math.inf)
        work.clear()
        _, _, status, took = decide(adaptor, context, ticks=True)
        if ticks is None:  # expected light: TICK_WORK a tick, the rest at the deadline
            assert status.decision_ticks == adaptor._deadline + 1 == len(work)
            assert work[0] <= gait_adaptor.TICK_WORK - gait_adaptor.SAMPLE_WORK + 2.5
            assert all(w <= gait_adaptor.TICK_WORK + 2.5 for w in work[1:-1])
            # The deadline tick did all that was left: the whole decision's work.
            assert work[-1] > 0 and sum(work) == pytest.approx(whole.spent)
            continue
        share = expected / ticks
        assert took == ticks and status.decision_ticks == ticks
        assert work[0] <= share - gait_adaptor.SAMPLE_WORK + Deliberation.HORIZON_WORK
        assert all(w <= share + Deliberation.HORIZON_WORK for w in work)
        assert sum(work) == pytest.approx(need.spent)


def test_the_request_is_cleared_before_the_next_sample_and_the_guess_lives_in_the_context(
    robot, library
):
    """The scheduler reads a lift request from the tick after its publication to the
    period's last tick, not at the next sample (which could not see that lift); how a
    run splits its decisions does not depend on decisions made elsewhere (the guess
    that sizes their work is in the Context)."""
    from smartgait.adaptor.gait_adaptor import GaitAdaptor

    adaptor = GaitAdaptor(robot, library)
    context = fixed_context(robot, adaptor, [0.3, 0, 0], feet_shift=(-0.09, 0.0))
    period = adaptor._ticks_per_decision
    seen = tick_by_tick(adaptor, context, period)
    lifted = [lift.any() for lift, _, _ in seen]
    assert lifted.index(True) <= adaptor._deadline and not lifted[-1]
    assert all(lifted[lifted.index(True) : period - 1])

    def split(decide_elsewhere):
        fresh = GaitAdaptor(robot, library)
        context = fixed_context(robot, fresh, [0.3, 0, 0], feet_shift=(-0.09, 0.0))
        if decide_elsewhere:
            fresh.decider._guess = ~fresh.decider.decide(fresh.lift_state(context)[0]).best
        statuses = [status for _, _, status in tick_by_tick(fresh, context, 2 * period)]
        return [(s.decisions, s.decision_ticks, s.lifts) for s in statuses]

    assert split(False) == split(True)


@pytest.mark.parametrize(
    "rate, decision_period, deadline",
    [(500.0, 0.01, 1), (250.0, 0.008, 0), (750.0, 0.009333, 1), (200.0, 0.01, 0), (100.0, 0.02, 0)],
)
def test_the_controller_gives_the_adaptor_a_whole_number_of_its_ticks(
    robot, rate, decision_period, deadline
):
    """Any rate the scenario allows from 100 Hz: the most whole ticks within 10 ms (two
    at least), and the deadline the period allows."""
    from smartgait.control.controller import MakeController
    from smartgait.scenario import load_scenario

    scenario = load_scenario(
        None, text=f"gait: {{mode: !Adaptive {{}}}}\ncontroller: {{rate: {rate}}}"
    )
    adaptor = MakeController(robot, scenario).GetSubsystemByName("gait_adaptor")
    assert adaptor._control_period == pytest.approx(1.0 / rate)
    assert adaptor._ticks_per_decision * adaptor._control_period == pytest.approx(
        decision_period, abs=1e-6
    )
    assert adaptor._deadline == deadline


def test_a_controller_too_slow_for_the_adaptor_is_named(robot):
    from smartgait.control.controller import MakeController
    from smartgait.scenario import load_scenario

    scenario = load_scenario(None, text="gait: {mode: !Adaptive {}}\ncontroller: {rate: 80.0}")
    with pytest.raises(
        ValueError, match=r"controller\.rate = 80 Hz: the Gait Adaptor needs at least 100"
    ):
        MakeController(robot, scenario)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"control_period": 0.0}, r"control_period = 0.0 s: must be finite and > 0"),
        ({"control_period": math.nan}, r"control_period = nan s: must be finite and > 0"),
        ({"control_period": 5e-324}, r"decision_period = 0.01 s: must be a whole number"),
        ({"decision_period": 0.003}, r"decision_period = 0.003 s: must be a whole number"),
        ({"decision_period": 0.002}, r"decision_period = 0.002 s: must be .* at least 2"),
        ({"deadline_ticks": 4}, r"deadline_ticks = 4: must be an integer in \[0, 3\]"),
        ({"deadline_ticks": 1.5}, r"deadline_ticks = 1.5: must be an integer"),
        ({"deadline_ticks": None}, r"deadline_ticks = None: must be an integer"),
        ({"deadline_ticks": math.inf}, r"deadline_ticks = inf: must be an integer"),
        ({"deadline_ticks": True}, r"deadline_ticks = True: must be an integer"),
    ],
)
def test_bad_adaptor_periods_are_named(robot, library, kwargs, message):
    from smartgait.adaptor.gait_adaptor import GaitAdaptor

    with pytest.raises(ValueError, match=message):
        GaitAdaptor(robot, library, **kwargs)


def test_the_controller_runs_the_scheduler_on_the_adaptor_when_asked(robot):
    from smartgait.control.controller import MakeController
    from smartgait.messages import AdaptorStatus
    from smartgait.scenario import Scenario, load_scenario

    controller = MakeController(robot, load_scenario(None, text="gait: {mode: !Adaptive {}}"))
    assert controller.HasSubsystemNamed("gait_adaptor")
    assert not controller.HasSubsystemNamed("no_lift_requests")
    status = controller.GetOutputPort("adaptor_status")
    assert status.size() == len(AdaptorStatus.get_fields())
    scheduler = controller.GetSubsystemByName("gait_scheduler")
    assert scheduler._offsets is None  # event mode
    periodic = MakeController(robot, Scenario())
    assert not periodic.HasSubsystemNamed("gait_adaptor")
    assert periodic.GetSubsystemByName("gait_scheduler")._offsets is not None


def test_the_adaptor_does_not_lift_a_leg_the_terrain_leaves_no_foothold_for(robot, library):
    """Walking forward with every foot 9 cm back, the free adaptor lifts a back leg;
    with the ground forbidden around their footholds, wider than they reach across even
    at the crossing height the body is lowered to beside it (the scheduler could not
    place them), it lifts no back leg: they leave the allowable set. (The strip ends
    2 cm short of the middle feet's y, 0.22 m.)"""
    from smartgait.adaptor.gait_adaptor import GaitAdaptor
    from smartgait.gait.foothold_map import FootholdMap, ForbiddenStrip

    back = np.array([robot.params.standing.footprint[leg][0] < -0.1 for leg in robot.leg_names])
    free = GaitAdaptor(robot, library)
    lift, _, free_status = decide(
        free, fixed_context(robot, free, [0.3, 0, 0], feet_shift=(-0.09, 0.0))
    )
    assert lift[back].any()
    behind = ForbiddenStrip(center=(-0.35, 0.0), heading=0.0, half_width=0.4, half_length=0.2)
    mapped = GaitAdaptor(robot, library, foothold_map=FootholdMap((behind,)))
    context = fixed_context(robot, mapped, [0.3, 0, 0], feet_shift=(-0.09, 0.0))
    lift, _, status = decide(mapped, context)
    assert not lift[back].any() and status.lifts == lift.sum()
    assert status.candidates < free_status.candidates


def test_the_rollouts_later_lifts_take_short_steps_to_a_strips_near_edge_as_the_scheduler():
    """A later lift whose rule foothold falls in a strip: the near edge is in reach at
    touch-down and over half the coming stance but not over all of it, the far edge not
    at all. With whole strokes only the rollout finds no foothold (the leg stays down);
    with the scheduler's short steps (FootholdPlanner with short_steps) it steps to the
    near edge, 2 cm past it (EXIT_CLEARANCES), as the scheduler will."""
    s = state(velocity=np.array([0.3, 0.0]))
    leg, t_land = 3, np.full(6, 0.24)
    whole, short = decider(), decider(short_step_strokes=(1.0, 0.5, 0.0))
    rule = whole.planned_footholds(s, t_land)[leg]
    near, far = rule.real - 0.06, rule.real + 0.2  # the strip across x, around the rule's
    s.forbidden = np.array([[0.5 * (near + far), 0.0, 0.0, 0.5 * (far - near), 1.0]])
    assert np.isnan(whole.later_footholds(s, t_land)[leg])
    landed = short.later_footholds(s, t_land)[leg]
    # At the landing clearance past the edge (the scheduler's EXIT_CLEARANCES).
    assert landed.real == pytest.approx(near - 0.02) and landed.imag == pytest.approx(rule.imag)
    stance = s.duty * s.period
    for t, reach in ((t_land, True), (t_land + 0.5 * stance, True), (t_land + stance, False)):
        assert short.reachable(np.full(6, landed), t, s)[leg] == reach


def widest_clear_strip(landed, rule: complex, clearance: float) -> float:
    """The widest half width (by bisection) of a strip across ``rule`` whose exit
    ``landed(half_width)`` lands ``clearance`` past its edge: just past it, not."""

    def clear(width):
        p = landed(width)
        return np.isfinite(p) and abs(abs(p.real - rule.real) - width - clearance) < 1e-9

    return widest(clear, 0.0, 0.3, 40)


def test_the_rollouts_later_lifts_exit_as_far_past_the_edge_as_the_leg_reaches():
    """The mirror of the scheduler's planner: each of EXIT_CLEARANCES wins where the leg
    reaches it and not the one before; the nearer edge where both are in reach."""
    d, s = decider(), state(velocity=np.array([0.3, 0.0]))
    leg, t_land = 3, np.full(6, 0.24)
    rule = d.planned_footholds(s, t_land)[leg]
    clearances = leg_lift.EXIT_CLEARANCES

    def landed(half_width, offset=0.0):
        s.forbidden = np.array([[rule.real + offset, rule.imag, 0.0, half_width, 1.0]])
        return d.later_footholds(s, t_land)[leg]

    # Standing, both edges of a narrow strip just ahead of the foothold in reach: the
    # nearer (back) edge's exit.
    standing = state()
    at = d.planned_footholds(standing, t_land)[leg]
    standing.forbidden = np.array([[at.real + 0.01, at.imag, 0.0, 0.02, 1.0]])
    assert d.reachable(np.full(6, at + 0.05), t_land + 0.36, standing)[leg]  # the far exit
    exit_point = d.later_footholds(standing, t_land)[leg]
    assert exit_point.real == pytest.approx(at.real + 0.01 - 0.02 - clearances[0])
    wide = widest_clear_strip(landed, rule, clearances[0])
    for clearance in clearances[1:]:
        # Half a millimetre short of the reach at this clearance, beyond it at the last.
        half_width = wide + clearances[0] - clearance - 5e-4
        assert abs(landed(half_width).real - rule.real) == pytest.approx(half_width + clearance)


def test_the_rollouts_later_lifts_take_a_short_step_at_a_clearance_before_a_smaller_one():
    """As the scheduler's planner: every share of the stance at one clearance before the
    next. A strip just too wide for the 2 cm exit over the whole stance, where the 1.5 cm
    exit holds it: with short steps the 2 cm exit for half the stance wins."""
    s = state(velocity=np.array([0.3, 0.0]))
    leg, t_land = 3, np.full(6, 0.24)
    whole, short = decider(), decider(short_step_strokes=(1.0, 0.5, 0.0))
    rule = whole.planned_footholds(s, t_land)[leg]
    clearances = leg_lift.EXIT_CLEARANCES

    def landed(dec, half_width):
        s.forbidden = np.array([[rule.real, rule.imag, 0.0, half_width, 1.0]])
        return dec.later_footholds(s, t_land)[leg]

    w_whole = widest_clear_strip(lambda w: landed(whole, w), rule, clearances[0])
    w_short = widest_clear_strip(lambda w: landed(short, w), rule, clearances[0])
    assert w_short > w_whole + 0.002
    half_width = w_whole + 0.001
    assert abs(landed(whole, half_width).real - rule.real) == pytest.approx(
        half_width + clearances[1]
    )
    assert abs(landed(short, half_width).real - rule.real) == pytest.approx(
        half_width + clearances[0]
    )


def test_a_walk_starting_from_a_stand_lifts_a_tripod_as_the_command_ramps_up():
    """Feet at their nominal footholds, the command at 0.1-0.2 m/s on its way to 0.4 m/s
    (1 m/s^2): the decider sees the body on the command as it will be and lifts a tripod
    now; taking the command as held, the feet look in reach for the whole horizon and it
    waits (at 0.2 m/s a tripod ties with lifting it a step later: a tie holds)."""
    d = decider()
    tripod = np.array([True, False, True, False, True, False])
    for v in (0.1, 0.15, 0.2):
        walking = dict(velocity=np.array([v, 0.0]), period=0.7, duty=0.55)
        walking["swing_time"] = np.full(6, 0.315)
        held = d.decide(state(**walking))
        assert not held.lift.any()
        ramping = d.decide(
            state(
                **walking, target=np.array([0.4, 0.0, 0.0]), acceleration=np.array([1.0, 1.0, 2.0])
            )
        )
        assert np.array_equal(ramping.lift, tripod) or np.array_equal(ramping.lift, ~tripod)
        assert ramping.cost_wait > ramping.cost


def test_bad_command_acceleration_is_named(robot, library):
    from smartgait.adaptor.gait_adaptor import GaitAdaptor

    with pytest.raises(ValueError, match=r"command_acceleration = \[1.0, 0.0, 2.0\]: must be 3"):
        GaitAdaptor(robot, library, command_acceleration=[1.0, 0.0, 2.0])


def test_a_tie_between_now_and_a_step_later_holds(monkeypatch):
    """Eq. (24) lifts only when waiting costs more: J+ above J by rounding is a tie,
    and a tie holds; by more than TIE_TOLERANCE of J, it lifts."""
    from smartgait.adaptor import leg_lift

    d = decider()
    s = state(velocity=np.array([0.3, 0.0]), feet=NOMINAL - [0.09, 0.0])
    real_play = leg_lift.play_rollout
    for excess, lifts in ((1e-15, False), (0.5 * leg_lift.TIE_TOLERANCE, False), (1e-6, True)):

        def play(decider, state, lift, delay, horizon, excess=excess):
            # Every row lifts now; J+ is then exactly J (1 + excess), from the batch (the
            # guess) or a second rollout.
            later = np.asarray(delay) == 1
            costs = real_play(decider, state, lift, np.zeros_like(delay), horizon)
            return np.where(later, costs * (1.0 + excess), costs)

        monkeypatch.setattr(leg_lift, "play_rollout", play)
        monkeypatch.setattr(d, "_guess", np.zeros(6, bool))
        decision = d.decide(s)
        assert decision.best[~s.swinging].any(), "the best must lift something"
        assert decision.lift.any() == lifts, excess


def test_no_candidate_or_later_lift_leaves_a_stance_set_the_table_cannot_stand_on():
    """A stance set with no finite support rate (module B's QP cannot balance on it)
    leaves the allowable set and the rollout's reflex, where the support rule on the
    feet alone allows it: here a tripod's, as if its QP had failed."""
    lifted = np.array([False, True, False, True, False, True])  # BL, FL, MR up
    code = int(lifted @ (1 << np.arange(6)))
    table = rates()
    table[code] = np.inf
    free, failed = decider(), decider(support_rate=table)
    s = state()
    assert free.allowed(s)[code] and not failed.allowed(s)[code]
    feet = free.planar(s.feet)
    directions = free.directions(feet)
    projections = (feet[:, None] * directions).real
    centre = free.horizon(s, directions).centre
    air = lifted & (np.arange(6) != 5)  # BL and FL up; lifting MR would leave the set
    land = np.where(air, 0.2, np.inf)
    args = (projections[None], air[None], land[None], 0.0, s.swing_time, centre)
    assert free.liftable(*args)[0, 5] and not failed.liftable(*args)[0, 5]
    assert free.supported(projections, lifted, np.where(lifted, 0.2, np.inf), 0.0, centre)
    assert not failed.supported(projections, lifted, np.where(lifted, 0.2, np.inf), 0.0, centre)


def test_the_adaptor_reads_the_commands_target_when_it_knows_the_acceleration(robot, library):
    from smartgait.adaptor.gait_adaptor import GaitAdaptor

    adaptor = GaitAdaptor(robot, library, command_acceleration=[1.0, 1.0, 2.0])
    context = fixed_context(robot, adaptor, [0.1, 0.0, 0.0])
    state, _ = adaptor.lift_state(context)
    assert state.target is None  # unconnected: the command holds
    adaptor.GetInputPort("command_target").FixValue(context, [0.4, 0.0, 0.0])
    state, _ = adaptor.lift_state(context)
    np.testing.assert_array_equal(state.target, [0.4, 0.0, 0.0])
    np.testing.assert_array_equal(state.acceleration, [1.0, 1.0, 2.0])
    adaptor.GetInputPort("command_target").FixValue(context, [np.nan, 0.0, 0.0])
    state, _ = adaptor.lift_state(context)
    assert state is not None and state.target is None  # a bad prediction input: it holds
    plain = GaitAdaptor(robot, library)
    context = fixed_context(robot, plain, [0.1, 0.0, 0.0])
    plain.GetInputPort("command_target").FixValue(context, [0.4, 0.0, 0.0])
    assert plain.lift_state(context)[0].target is None  # no acceleration known


def test_a_lift_with_nowhere_to_land_is_never_chosen():
    """Forbidden ground all around the back-right leg's footholds and no scheduler
    landing given: every candidate lifting it costs infinitely much, and it stays down
    even when it is beyond its reach."""
    d = decider()
    v = np.array([0.3, 0.0])
    feet = NOMINAL - [REACH + 0.02, 0.0]
    everywhere = np.array([[NOMINAL[0, 0], NOMINAL[0, 1], 0.0, 0.3, 0.15]])
    s = state(velocity=v, feet=feet, forbidden=everywhere)
    lifts = all_combinations(6)[d.allowed(s)]
    now, _ = d.costs(s, lifts)
    assert np.all(np.isinf(now[lifts[:, 0]])) and np.all(np.isfinite(now[~lifts[:, 0]]))
    decision = d.decide(s)
    assert decision.lift.any() and not decision.lift[0]


def test_a_leg_that_cannot_lift_later_lifts_now_instead_of_waiting():
    """On fresh footholds the adaptor waits (above); if waiting a step would leave the
    legs no allowed foothold (known terrain ahead), waiting keeps them down for the whole
    horizon, beyond their reach: it lifts now."""
    d = decider()
    v = np.array([0.3, 0.0])
    feet = NOMINAL.copy()
    assert not d.decide(state(velocity=v, feet=feet)).lift.any()
    blocked = np.ones(len(NOMINAL), bool)
    decision = d.decide(state(velocity=v, feet=feet, blocked_later=blocked))
    assert decision.lift.any() and decision.cost < decision.cost_wait
    assert (~decision.lift).sum() >= 3


@pytest.mark.parametrize("seed, case", [(2, 1), (2, 3), (3, 1)])
def test_a_lift_a_step_too_late_for_the_support_rule_is_scored_as_none(seed, case):
    """At 0.5 m/s the centre moves 3 cm in a forecast step: the same lifts a step later
    can leave it outside the polygon of the legs left down, and a decision then would
    not allow them. J+ of eq. (24) plays them as no lift, as the plain loop does."""
    d = decider()
    s = list(random_states(4, seed=seed))[case]
    s.velocity = np.array([0.5, 0.0])
    lifts = all_combinations(6)[d.allowed(s)] & ~s.swinging
    now, wait = d.costs(s, lifts)
    ref_now, ref_wait = reference_costs(d, s, lifts)
    np.testing.assert_allclose(now, ref_now, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(wait, ref_wait, rtol=1e-9, atol=1e-9)


def test_a_swing_is_shortened_only_as_far_as_its_foot_speed_allows():
    """speed_limited: eq. (20)'s shortening stops where the foot's mean speed over its
    step would pass MAX_SWING_SPEED; a swing is never made longer than the benchmark, and
    one whose step is unknown keeps its time."""
    from smartgait.adaptor.swing_time import MAX_SWING_SPEED, speed_limited

    times = np.array([0.12, 0.12, 0.2, 0.15, 0.21])
    steps = np.array([0.24, 0.45, 0.1, np.nan, 0.45])
    got = speed_limited(times, steps, benchmark=0.21)
    np.testing.assert_allclose(got, [0.24 / MAX_SWING_SPEED, 0.21, 0.2, 0.15, 0.21])
    with pytest.raises(ValueError, match="max_speed = 0.0 m/s"):
        speed_limited(times, steps, 0.21, max_speed=0.0)


def test_the_adaptor_shortens_a_ready_legs_swing_only_as_far_as_its_foot_speed_allows(
    robot, adaptor, monkeypatch
):
    """Tipped to the left while walking at 0.5 m/s with every foot 9 cm back, eq. (20)
    cuts the left legs' swings to 0.6-0.64 T_sw; their steps to the scheduler's footholds are
    then faster than MAX_SWING_SPEED, so the adaptor gives them more time: just enough
    (or T_sw), its foothold planned at that time."""
    from smartgait.adaptor import gait_adaptor
    from smartgait.adaptor.swing_time import MAX_SWING_SPEED
    from smartgait.messages import BodyState

    context = fixed_context(robot, adaptor, [0.5, 0, 0], roll=-0.12, feet_shift=(-0.09, 0.0))
    rotation = RotationMatrix(RollPitchYaw(-0.12, 0.0, 0.0))  # and moving at the command
    body = BodyState(np.array([0.0, 0.0, 0.33]), rotation, np.array([0.5, 0, 0]), np.zeros(3))
    adaptor.GetInputPort("body_state").FixValue(context, body.to_vector())
    limited, _ = adaptor.lift_state(context)
    monkeypatch.setattr(gait_adaptor, "speed_limited", lambda times, *_: times)
    unlimited, _ = adaptor.lift_state(context)
    benchmark = 0.4 * 0.6
    ready = limited.ready
    left = np.array([robot.params.standing.footprint[leg][1] > 0 for leg in robot.leg_names])
    assert np.all(unlimited.swing_time[left] < 0.65 * benchmark)
    assert np.all(limited.swing_time[left & ready] > unlimited.swing_time[left & ready] + 0.01)
    rule = adaptor.decider.planned_footholds(limited, limited.swing_time)
    speed = np.abs(rule - adaptor.decider.planar(limited.feet)) / limited.swing_time
    at_limit = np.isclose(speed, MAX_SWING_SPEED, rtol=0.02)
    assert np.all((at_limit | np.isclose(limited.swing_time, benchmark))[ready])
    # The right legs, not shortened, keep T_sw.
    np.testing.assert_allclose(limited.swing_time[~left], benchmark)


def test_a_decision_reads_the_reach_and_height_its_state_carries():
    """Beside forbidden ground the adaptor puts the reach polygons and LIP height of the
    lowered body into the LiftState (the decider's stay the nominal ones), so a recorded
    state decides the same wherever it is replayed. Feet a centimetre beyond the
    decider's reach lift; the same feet 11 cm inside a longer reach the state carries
    wait, as fresh footholds do."""
    d = decider()
    v = np.array([0.3, 0.0])
    back = NOMINAL - [REACH + 0.01, 0.0]
    assert d.decide(state(velocity=v, feet=back)).lift.any()
    longer = np.full((6, 12), REACH + 0.12)
    assert not d.decide(state(velocity=v, feet=back, reach=longer)).lift.any()
    assert d.reach.max() == REACH  # the decider's own is untouched
    assert d.height_of(state()) == 0.33 and d.height_of(state(body_height=0.26)) == 0.26
    with pytest.raises(ValueError, match=r"LiftState.reach has shape \(6, 4\)"):
        d.decide(state(velocity=v, feet=back, reach=np.full((6, 4), REACH)))


def test_beside_a_trench_the_adaptor_plans_at_the_body_planners_height(robot, library):
    """The adaptor's LiftState at the body planner's height target: at the nominal
    height no reach of its own (the decider's), at the crossing height the reach table
    there, halfway down the blend of the two."""
    from smartgait.adaptor.gait_adaptor import GaitAdaptor, reach_table
    from smartgait.gait.foothold_map import FootholdMap
    from smartgait.scenario import Terrain, Trench

    terrain = Terrain(trench=Trench(center=[0.9, 0.0], width=0.25, known=True))
    beside = GaitAdaptor(robot, library, foothold_map=FootholdMap.from_terrain(terrain, 0.05))
    context = fixed_context(robot, beside, [0.3, 0.0, 0.0])
    standing = robot.params.standing
    nominal, lowered = reach_table(robot), reach_table(robot, body_height=0.26)
    for height, reach in (
        (standing.body_height, nominal),
        (standing.crossing_height, lowered),
        (0.5 * (standing.body_height + standing.crossing_height), 0.5 * (nominal + lowered)),
    ):
        beside.GetInputPort("body_reference").FixValue(context, np.r_[0, 0, height, np.zeros(9)])
        lift_state = beside.lift_state(context)[0]
        assert np.allclose(lift_state.reach, reach) and lift_state.body_height == pytest.approx(
            height
        )
    assert np.array_equal(beside.decider.reach, nominal)  # never changed by a sample
    # No terrain known: the decider's own, always.
    assert adaptor_state_reach(robot, library) is None


def adaptor_state_reach(robot, library):
    from smartgait.adaptor.gait_adaptor import GaitAdaptor

    flat = GaitAdaptor(robot, library)
    context = fixed_context(robot, flat, [0.3, 0.0, 0.0])
    flat.GetInputPort("body_reference").FixValue(context, np.r_[0, 0, 0.26, np.zeros(9)])
    return flat.lift_state(context)[0].reach
