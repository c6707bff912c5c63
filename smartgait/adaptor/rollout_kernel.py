"""The leg-lift rollout's inner loop, compiled: every row's contact sequence over the
horizon under the later decisions' reflex, and its cost J_s of eq. (21).

``leg_lift`` builds what a decision's rollouts share (its ``_Horizon``) with numpy; this
module plays the rows over the horizon's steps and integrates their costs, the loop
``leg_lift``'s module docstring describes, row by row in compiled loops (numba): the
same arithmetic as numpy's whole-array form, but without an interpreter round trip per
array operation (about 30 of them a step, on arrays of a few dozen numbers, made a
decision's rollout 1-3 ms; here it takes 0.05-0.4 ms, about 0.01 ms a row).

Sums run in numpy's order (``pairwise_sum``: its pairwise summation of a contiguous
axis), so a row's cost is what the whole-array form gave, to the last bit; a row's cost
depends on no other row. The first call compiles (a few seconds; where the machine code
is kept: ``compiled``); ``warm_up`` does it ahead of a run. The loops trust their
arrays' shapes (numba checks no bounds): ``leg_lift`` checks them before each call.
"""

from __future__ import annotations

import math

import numpy as np

from smartgait.adaptor.compiled import compiled
from smartgait.adaptor.pairwise_sum import pairwise_sum

FAR = 1e3
"""[m] A leg in the air projects this far behind every direction (leg_lift._FAR)."""


@compiled
def _centre(t, p, centre):
    """The body's centre at time ``t`` [s] projected on support direction ``p``
    (leg_lift._Centre; ``centre``: its ``kernel_arguments``)."""
    steady, velocity, start, rate, ramp, dir_re, dir_im = centre
    if steady:
        return t * velocity[p]
    x = 0.0
    y = 0.0
    for axis in range(2):
        ramping = _least(t, ramp[axis])
        value = start[axis] * t + rate[axis] * (0.5 * ramping**2 + ramp[axis] * (t - ramping))
        if axis == 0:
            x = value
        else:
            y = value
    return x * dir_re[p] - y * dir_im[p]


@compiled
def _furthest(a, b):
    """numpy's maximum: NaN if either is NaN."""
    if math.isnan(a) or math.isnan(b):
        return math.nan
    return a if a >= b else b


@compiled
def _least(a, b):
    """numpy's minimum: NaN if either is NaN."""
    if math.isnan(a) or math.isnan(b):
        return math.nan
    return a if a <= b else b


@compiled
def _support(projections, air, p):
    """The support function of the legs down on direction ``p``: their largest
    projection (``projections`` (legs, P)); numpy's max: NaN if any is NaN."""
    best = -np.inf
    for i in range(air.shape[0]):
        value = -FAR if air[i] else projections[i, p]
        if math.isnan(value):
            return math.nan
        if value > best:
            best = value
    return best


@compiled
def supported(projections, air, land, t0, centre, can_stand, min_stance_legs, margin):
    """LegLiftDecider.supported for one row: the legs of ``air`` (legs,) in the air,
    landing at ``land`` (legs,) [s], the feet down projecting ``projections`` (legs, P)."""
    legs, directions = projections.shape
    code = 0
    down = 0
    first_end = np.inf
    for i in range(legs):
        if air[i]:
            code |= 1 << i
            first_end = _least(first_end, land[i])
        else:
            down += 1
    first_end = _least(first_end, FAR)
    worst = -np.inf
    for p in range(directions):
        support = _support(projections, air, p)
        start = _centre(t0, p, centre) - support
        end = _centre(first_end, p, centre) - support
        worst = _furthest(worst, _furthest(start, end))
    return down >= min_stance_legs and can_stand[code] and worst <= -margin


@compiled
def liftable(
    projections,
    air,
    land,
    t0,
    swing_time,
    centre,
    can_stand,
    min_stance_legs,
    margin,
    asked,
    out,
):
    """LegLiftDecider.liftable for one row, for the legs of ``asked`` (legs,) that are
    down: whether each, lifted alone at ``t0`` [s] for its ``swing_time`` with the legs
    of ``air`` in the air (landing at ``land``), keeps the support rule (``supported``);
    into ``out`` (legs,) bool (False for the others). The support function of the legs
    down less one leg is their largest projection, or the second largest where that leg
    gave the largest (ranked as numpy's argmax and partition rank them: a NaN above
    every number)."""
    legs, directions = projections.shape
    code = 0
    in_air = 0
    first_landing = np.inf
    for i in range(legs):
        out[i] = False
        if air[i]:
            code |= 1 << i
            in_air += 1
            first_landing = _least(first_landing, land[i])
    if in_air >= legs - min_stance_legs:
        return  # no leg down to spare
    first = np.empty(directions)
    second = np.empty(directions)
    largest = np.empty(directions, np.int64)
    for p in range(directions):
        top, runner, top_leg = -np.inf, -np.inf, -1
        nans, nan_leg = 0, -1
        for i in range(legs):
            value = -FAR if air[i] else projections[i, p]
            if math.isnan(value):
                nans += 1
                if nan_leg < 0:
                    nan_leg = i
            elif top_leg < 0 or value > top:
                runner, top, top_leg = top, value, i
            elif value > runner:
                runner = value
        if nans == 0:
            first[p], second[p], largest[p] = top, runner, top_leg
        else:
            second[p] = top if nans == 1 else math.nan
            first[p], largest[p] = math.nan, nan_leg
    for i in range(legs):
        if not asked[i] or air[i] or not can_stand[code | (1 << i)]:
            continue
        end = _least(first_landing, t0 + swing_time[i])
        worst = -np.inf
        for p in range(directions):
            without = second[p] if largest[p] == i else first[p]
            start = _centre(t0, p, centre) - without
            finish = _centre(end, p, centre) - without
            worst = _furthest(worst, _furthest(start, finish))
        out[i] = worst <= -margin


@compiled
def play(
    lift,
    delay,
    swinging,
    remaining,
    swing_time,
    swing_cost,
    t,
    delta,
    now_finite,
    later_finite,
    eligible,
    excess_at,
    projections_at,
    needed,
    centre,
    can_stand,
    min_stance_legs,
    margin,
    support_rate,
    weights,
    height,
    gravity,
):
    """(rows,) J_s of every row of ``lift`` ((rows, legs) bool) lifted ``delay`` ((rows,)
    0 or 1) steps from now, from the horizon's arrays (leg_lift._Horizon) and the
    decider's rules (``weights``: energy, acceleration, velocity, position, workspace)."""
    rows, legs = lift.shape
    steps = t.shape[0]
    directions = needed.shape[1]
    spare_legs = legs - min_stance_legs
    costs = np.empty(rows)
    air = np.empty(legs, np.bool_)
    tried = np.empty(legs, np.bool_)
    land = np.empty(legs)
    tried_land = np.empty(legs)
    stands = np.empty(legs, np.int64)
    lands = np.empty(legs, np.int64)
    due = np.empty(legs, np.bool_)
    free = np.empty(legs, np.bool_)
    excess = np.empty(legs)
    lifted_cost = np.empty(legs)
    # The support projections of the feet where they stand (stands): set when a row
    # starts and when a leg lands.
    feet = np.empty((legs, directions))
    rates = np.empty(steps)
    signed = np.empty(steps)
    beyond = np.empty(steps * legs)
    square = np.empty(steps * legs)
    acceleration = np.empty(steps)
    velocity = np.empty(steps)
    error = np.empty(steps)
    for row in range(rows):
        for i in range(legs):
            air[i] = swinging[i]
            land[i] = remaining[i] if swinging[i] else np.inf
            stands[i] = 0  # each leg's place: where it stands
            lands[i] = 1  # and where it lands
            for p in range(directions):
                feet[i, p] = projections_at[0, i, p]
        energy = 0.0  # the swings'; the stance sets' below
        # A row that lifts a leg now with nowhere to land is no candidate.
        unlandable = False
        if delay[row] == 0:
            for i in range(legs):
                unlandable = unlandable or (lift[row, i] and not now_finite[i])
        for k in range(steps):
            for i in range(legs):
                if air[i] and land[i] <= t[k]:
                    stands[i] = lands[i]
                    air[i] = False
                    for p in range(directions):
                        feet[i, p] = projections_at[stands[i], i, p]
            if k <= 1 and delay[row] == k:
                # The row's own lifts, now (place 2) or a step later (place 3).
                starts = False
                for i in range(legs):
                    due[i] = lift[row, i] and (now_finite[i] if k == 0 else later_finite[i])
                    starts = starts or due[i]
                if k == 1 and starts:
                    # A step later, the decision then allows the lift only if the legs
                    # left down still hold the body: J+ sees a lift too late as none.
                    for i in range(legs):
                        tried[i] = air[i] or due[i]
                        tried_land[i] = delta + swing_time[i] if due[i] else land[i]
                    starts = supported(
                        feet, tried, tried_land, delta, centre, can_stand, min_stance_legs, margin
                    )
                if starts:
                    for i in range(legs):
                        if due[i]:
                            air[i] = True
                            land[i] = k * delta + swing_time[i]
                            lands[i] = 2 + k
                        lifted_cost[i] = swing_cost[i] if due[i] else 0.0
                    energy += pairwise_sum(lifted_cost)
            for i in range(legs):
                excess[i] = excess_at[k, stands[i], i]
            if k >= 1:
                # Later decisions: the reflex lifts each stance leg out of its reach that
                # may lift, the furthest out first, one at a time.
                in_air = 0
                for i in range(legs):
                    in_air += air[i]
                any_due = False
                for i in range(legs):
                    due[i] = excess[i] > 0.0 and eligible[k, i] and not air[i]
                    due[i] = due[i] and in_air < spare_legs
                    any_due = any_due or due[i]
                while any_due:
                    liftable(
                        feet,
                        air,
                        land,
                        k * delta,
                        swing_time,
                        centre,
                        can_stand,
                        min_stance_legs,
                        margin,
                        due,
                        free,
                    )
                    chosen, furthest = -1, -1.0
                    for i in range(legs):
                        if free[i] and excess[i] > furthest:
                            chosen, furthest = i, excess[i]
                    if chosen < 0:
                        break
                    air[chosen] = True
                    land[chosen] = k * delta + swing_time[chosen]
                    lands[chosen] = 4 + k  # places[4 + k]: a later lift at step k
                    energy += swing_cost[chosen]
                    due[chosen] = False
                    any_due = False
                    for i in range(legs):
                        any_due = any_due or due[i]
            # What the cost terms integrate at this step: the stance set's support rate,
            # the needed centre of pressure's shortfall outside the polygon of the feet
            # down, the stance feet's reach excess.
            code = 0
            for i in range(legs):
                if air[i]:
                    code |= 1 << i
            rates[k] = support_rate[code]
            shortfall = -np.inf
            for p in range(directions):
                shortfall = _furthest(shortfall, needed[k, p] - _support(feet, air, p))
            signed[k] = shortfall
            for i in range(legs):
                beyond[k * legs + i] = excess[i] * (0.0 if air[i] else 1.0)
        # The integrals over the horizon, summed as numpy sums a contiguous axis.
        energy = energy + pairwise_sum(rates) * delta
        # Body balance: the shortfall drives the linear inverted pendulum (clipped at h:
        # a fallen body goes no farther), integrated twice.
        for k in range(steps):
            acceleration[k] = _least(_furthest(signed[k], 0.0), height) * (gravity / height)
        running = 0.0
        for k in range(steps):
            running += acceleration[k]
            velocity[k] = running * delta
        running = 0.0
        for k in range(steps):
            running += velocity[k]
            error[k] = running * delta
        balance = 0.0
        for weight, series in (
            (weights[1], acceleration),
            (weights[2], velocity),
            (weights[3], error),
        ):
            for k in range(steps):
                square[k] = series[k] * series[k]
            balance += weight * pairwise_sum(square[:steps])
        balance = delta * balance
        for j in range(steps * legs):
            square[j] = beyond[j] * beyond[j]
        workspace = (weights[4] * delta) * pairwise_sum(square)
        costs[row] = np.inf if unlandable else weights[0] * energy + balance + workspace
    return costs


def warm_up() -> None:
    """Compiles (or loads from the cache) ``play``, ``liftable`` and ``supported`` for the
    argument types ``leg_lift`` passes, on a two-leg toy: a controller calls it before
    it runs, so no control tick waits on the compiler (seconds)."""
    legs, steps, directions = 2, 4, 3
    ones = np.ones(legs)
    flags = np.ones(legs, np.bool_)
    projections = np.zeros((legs, directions))
    for steady in (True, False):
        centre = (
            steady,
            np.zeros(directions),
            np.zeros(3),
            np.ones(3),
            np.ones(3),
            np.ones(directions),
            np.zeros(directions),
        )
        rules = (np.ones(2**legs, np.bool_), 1, 0.0)
        play(
            np.zeros((1, legs), np.bool_),
            np.zeros(1, np.int64),
            ~flags,
            ones,
            ones,
            ones,
            np.arange(steps) + 0.5,
            1.0,
            flags,
            flags,
            np.ones((steps, legs), np.bool_),
            np.zeros((steps, 5, legs)),
            np.zeros((5, legs, directions)),
            np.zeros((steps, directions)),
            centre,
            *rules,
            ones.repeat(2),
            np.ones(5),
            1.0,
            1.0,
        )
        supported(projections, ~flags, ones, 0.0, centre, *rules)
        liftable(projections, ~flags, ones, 0.0, ones, centre, *rules, flags, ~flags)
