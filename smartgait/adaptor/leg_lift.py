"""Which stance legs to lift now: eqs. (21)-(24) of the paper, as one numpy batch.

Every decision enumerates the leg-stage combinations s (bit i set: leg i swings) that
eq. (22) allows, scores all of them at once with eq. (21),

    J_s(s) = J*_st(s, T*_sw) + int_0^T_h E(t) dt,
    E(t)   = |e_b''|^2_Qa + |e_b'|^2_Qv + |e_b|^2_Qp + sum_{i in c(t)} |e_l,i(t)|^2_Ql,

takes the best, s*_c (eq. 23), and lifts its new legs only if that is cheaper now than
at the next decision (eq. 24): J_s(s*_c) < J+_s(s*_c), the same lifts one decision
later. Otherwise the current stages s_c hold.

The predicted contact sequence of a candidate, on ``horizon_steps`` midpoints of
[0, T_h], T_h = ``horizon_periods`` x T >= T_sw + T_c (the paper's rule): a leg now in
swing lands after its remaining swing time on its planned foothold; a leg the candidate
lifts swings for its T*_sw,i (eqs. 17-20) and lands on the foothold the scheduler would
plan (the nominal one about the body at touch-down, half a stance stroke ahead, plus the
velocity-error correction); every other leg stays where it stands. The body's centre
moves on at the commanded velocity (and yaw rate). Uniform steps suffice: every term is
smooth in time but the contact switches, and those are resolved to one step (T_h / 10
by default, 0.06 s for a 0.6 s period, a quarter of a swing).

The three terms (where the paper is silent, the choices are said here):

* J*_st: module B's stance cost (eq. 14) with the candidate's stages instead of the
  tripod's: the support-torque rate of its stance set (``support_rate``, one value per
  combination, from the force-distribution QP of eq. 13, solved offline at the nominal
  posture) integrated over the horizon, plus J_sw of every leg it lifts (module A's
  library at T*_sw,i). The stance legs' own dynamics (tau_J of eq. 14) are the same for
  every candidate and left out.
* Body balance: eq. (12) with unilateral contact (the friction pyramid's normal row of
  eq. 13) for vertical forces reduces to: the centre of pressure the body needs must lie
  in the support polygon of the stance feet. The needed centre of pressure is the body's
  centre plus the offset that rights it: the capture point of its velocity error,
  sqrt(h / g) (v - v_cmd), and the shift h (tilt_y, -tilt_x) of a body tipped by
  ``tilt`` about its feet; that offset decays over one swing time (a step corrects it).
  Where it is outside the polygon by d, the body accelerates away at e_b'' = (g / h) d
  (the linear inverted pendulum): integrated twice into e_b' and e_b. The distance is
  the polygon's support function h(u) = max_{i in c} u . x_i taken on the normals u of
  the lines through every ordered pair of feet now: max_u (u . p - h(u)). For a point
  inside, that is exactly minus its distance to the polygon's boundary (every edge of the
  polygon of the feet now is such a pair); outside, it is the distance to the farthest
  edge line, at most the true distance. Feet that have moved (landed swings) shift the
  edges a little off these normals; a few millimetres for strides of a few centimetres.
  It is one masked max over a (legs, candidates, steps, directions) array: no hull, no
  loop.
* Workspace: each stance foot's excess over its leg's reach about the nominal foothold,
  in the direction it is displaced (``reach``, from the leg's kinematics), as the body
  moves on: squared, weighted, integrated.

The allowable set of eq. (22): legs in swing stay in swing; stance legs marked ready (the
caller's rule, e.g. a minimum stance time) may lift or hold; others hold; at least
``min_stance_legs`` stay down; and the legs left down must hold the body: its centre now
and where it will be when the first swing of the candidate ends lies in their support
polygon by ``min_support_margin``. The current stages (no new lift) are always allowed:
holding is always possible, even when the polygon is already poor.

Pure numpy, no Drake: constants are built once in the constructor; a decision is about
ten array expressions over the candidates.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

STANDARD_GRAVITY = 9.81
_FAR = 1e3
"""[m] A leg in the air projects this far behind every direction: out of the support
polygon's max (a finite stand-in for -inf, so no inf - inf arises)."""


@dataclasses.dataclass(frozen=True)
class LiftWeights:
    """The weights of eq. (21). One set for every scenario (the paper gives none).

    The units make the terms comparable: J*_st is in (N m)^2 s (alpha = 1, module B's
    weight), so lifting a tripod for 0.2 s costs about 30 (its support torques are three
    times those of six legs) plus three J_sw of about 2.5.

    Attributes:
        energy: factor on J*_st (module B's units).
        acceleration: Q_a on e_b'' [per (m/s^2)^2 s]. The balance weights make a body
            unsupported by 5 cm for 0.2 s (it would fall) cost about 400, far above any
            lift's energy: balance first, energy among the balanced.
        velocity: Q_v on e_b' [per (m/s)^2 s].
        position: Q_p on e_b [per m^2 s].
        workspace: Q_l on a stance foot's excess over its reach [per m^2 s]: 1 cm beyond
            for 0.1 s costs 10, as much as a third of a tripod lift.
    """

    energy: float = 1.0
    acceleration: float = 100.0
    velocity: float = 1e4
    position: float = 1e6
    workspace: float = 1e6

    def check(self) -> None:
        for field in dataclasses.fields(self):
            value = getattr(self, field.name)
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"weights.{field.name} = {value!r}: must be finite and >= 0")


@dataclasses.dataclass
class LiftState:
    """What one decision reads. Planar vectors are in the heading frame (x along the
    body's heading, z up) with the origin below the body's centre now; per-leg arrays
    are in the robot's leg order.

    Attributes:
        swinging: (legs,) bool, legs in swing now.
        remaining: (legs,) remaining swing time of the swinging legs [s].
        ready: (legs,) bool, stance legs that may lift now.
        feet: (legs, 2) feet now [m].
        touch_down: (legs, 2) planned touch-downs of the swinging legs [m].
        velocity: commanded (vx, vy) [m/s].
        yaw_rate: commanded yaw rate [rad/s].
        velocity_error: estimated minus commanded (vx, vy) [m/s].
        tilt: (roll, pitch) of the body relative to its target, heading axes [rad].
        swing_time: (legs,) T*_sw,i (eq. 17) [s].
        swing_cost: (legs,) J_sw of a swing of each leg at T*_sw,i.
        period, duty: the gait period [s] and duty in force.
        forecast: the delay of J+_s, eq. (24): the time to the next decision [s].
    """

    swinging: np.ndarray
    remaining: np.ndarray
    ready: np.ndarray
    feet: np.ndarray
    touch_down: np.ndarray
    velocity: np.ndarray
    yaw_rate: float
    velocity_error: np.ndarray
    tilt: np.ndarray
    swing_time: np.ndarray
    swing_cost: np.ndarray
    period: float
    duty: float
    forecast: float


@dataclasses.dataclass
class LiftDecision:
    """One decision's outcome.

    Attributes:
        lift: (legs,) bool, stance legs to lift now (all False when holding).
        best: (legs,) bool, s*_c: the best allowed combination (1 = swing).
        best_code: s*_c as an integer, bit i for leg i.
        cost: J_s(s*_c).
        cost_wait: J+_s(s*_c), the same lifts one forecast step later (= cost when s*_c
            lifts nothing).
        candidates: allowed combinations evaluated.
    """

    lift: np.ndarray
    best: np.ndarray
    best_code: int
    cost: float
    cost_wait: float
    candidates: int


def all_combinations(legs: int) -> np.ndarray:
    """(2^legs, legs) bool: row c is the combination with code c (bit i: leg i swings)."""
    codes = np.arange(2**legs)
    return ((codes[:, None] >> np.arange(legs)) & 1).astype(bool)


class LegLiftDecider:
    """Eqs. (21)-(24) for one robot (see the module's docstring).

    Args:
        nominal_feet: (legs, 2) nominal footholds about the body's centre, BCS [m].
        reach: (legs, K) each foot's reach [m] from its nominal foothold in K horizontal
            directions 2 pi k / K (BCS), K >= 4.
        support_rate: (2^legs,) J*_st rate [cost / s] of each combination's stance set,
            indexed by code; infinite or NaN where it cannot stand (never chosen then).
        body_height: h, the body centre's height over the ground [m].
        weights: the weights of eq. (21).
        horizon_periods: T_h / T, >= 1 (the paper: T_h >= T_sw + T_c).
        horizon_steps: time steps on the horizon, >= 4.
        min_stance_legs: legs that always stay down, >= 3 (a body on fewer falls).
        min_support_margin: how far inside the polygon of the legs left down the body's
            centre must stay [m], >= 0.
        foothold_velocity_gain: the scheduler's Raibert gain [s] (its foothold rule).
        gravity: [m/s^2].

    Raises:
        ValueError: an argument of the wrong shape or outside its range; the message
            names it and the limit.
    """

    def __init__(
        self,
        nominal_feet: np.ndarray,
        reach: np.ndarray,
        support_rate: np.ndarray,
        body_height: float,
        weights: LiftWeights = LiftWeights(),
        *,
        horizon_periods: float = 1.0,
        horizon_steps: int = 10,
        min_stance_legs: int = 3,
        min_support_margin: float = 0.02,
        foothold_velocity_gain: float = 0.08,
        gravity: float = STANDARD_GRAVITY,
    ):
        nominal = np.asarray(nominal_feet, float)
        if nominal.ndim != 2 or nominal.shape[1] != 2 or not 3 <= nominal.shape[0] <= 12:
            raise ValueError(
                f"nominal_feet has shape {nominal.shape}: must be (legs, 2) with 3..12 legs"
            )
        legs = nominal.shape[0]
        reach = np.asarray(reach, float)
        if reach.ndim != 2 or reach.shape[0] != legs or reach.shape[1] < 4:
            raise ValueError(f"reach has shape {reach.shape}: must be ({legs}, K) with K >= 4")
        if not np.all(np.isfinite(reach)) or np.any(reach <= 0):
            raise ValueError(f"reach: every entry must be finite and > 0 (min {reach.min()})")
        rate = np.asarray(support_rate, float)
        if rate.shape != (2**legs,):
            raise ValueError(f"support_rate has shape {rate.shape}: must be ({2**legs},)")
        if not (math.isfinite(body_height) and body_height > 0):
            raise ValueError(f"body_height = {body_height!r} m: must be > 0")
        if not (math.isfinite(horizon_periods) and horizon_periods >= 1.0):
            raise ValueError(
                f"horizon_periods = {horizon_periods!r}: must be >= 1 (eq. 21 needs "
                "T_h >= T_sw + T_c, one period)"
            )
        if int(horizon_steps) != horizon_steps or horizon_steps < 4:
            raise ValueError(f"horizon_steps = {horizon_steps!r}: must be an integer >= 4")
        if int(min_stance_legs) != min_stance_legs or not 3 <= min_stance_legs <= legs:
            raise ValueError(
                f"min_stance_legs = {min_stance_legs!r}: must be an integer in [3, {legs}]"
            )
        if not (math.isfinite(min_support_margin) and min_support_margin >= 0):
            raise ValueError(f"min_support_margin = {min_support_margin!r} m: must be >= 0")
        if not (math.isfinite(foothold_velocity_gain) and foothold_velocity_gain >= 0):
            raise ValueError(f"foothold_velocity_gain = {foothold_velocity_gain!r} s: must be >= 0")
        if not (math.isfinite(gravity) and gravity > 0):
            raise ValueError(f"gravity = {gravity!r} m/s^2: must be > 0")
        weights.check()
        self.legs = legs
        self.nominal = nominal
        self.reach = reach
        self.weights = weights
        self.height = float(body_height)
        self.gravity = float(gravity)
        self.horizon_periods = float(horizon_periods)
        self.steps = int(horizon_steps)
        self.min_stance_legs = int(min_stance_legs)
        self.min_support_margin = float(min_support_margin)
        self.foothold_gain = float(foothold_velocity_gain)
        # Infeasible stance sets are never chosen: an infinite rate would turn 0 x inf
        # into NaN in the sums, so they cost a finite amount far above any other.
        finite = np.isfinite(rate)
        worst = float(rate[finite].max()) if finite.any() else 1.0
        self.support_rate = np.where(finite, rate, 1e3 * max(worst, 1.0))
        self.combinations = all_combinations(legs)
        self._weights_of_bits = 1 << np.arange(legs)
        self._codes = np.arange(2**legs)
        self._stance_count = legs - self.combinations.sum(axis=1)
        self._enough_down = self._stance_count >= self.min_stance_legs
        first, second = np.nonzero(~np.eye(legs, dtype=bool))
        self._pairs = (first, second)  # every ordered pair of legs
        self._fractions = (np.arange(self.steps) + 0.5) / self.steps  # step midpoints / T_h
        self._reach_bins = reach.shape[1]
        self._leg_index = np.arange(legs)

    # -- pieces ----------------------------------------------------------------------
    def directions(self, feet: np.ndarray) -> np.ndarray:
        """(pairs, 2) unit normals (to the right) of the lines from foot i to foot j for
        every ordered pair: the support polygon's edge normals are among them. A pair of
        coincident feet gets the x axis (any unit vector keeps the max a lower bound)."""
        edge = feet[self._pairs[1]] - feet[self._pairs[0]]
        length = np.hypot(edge[:, 0], edge[:, 1])
        normal = np.stack([edge[:, 1], -edge[:, 0]], axis=1)
        return np.where(
            length[:, None] > 1e-9, normal / np.maximum(length, 1e-9)[:, None], [1.0, 0.0]
        )

    def allowed(self, state: LiftState) -> np.ndarray:
        """(2^legs,) bool: the allowable set of eq. (22) (see the module's docstring)."""
        swinging = np.asarray(state.swinging, bool)
        swing_code = self.code(swinging)
        free_code = self.code(np.asarray(state.ready, bool) & ~swinging)
        codes = self._codes
        # Swinging legs stay in swing; only ready stance legs lift; enough stay down.
        allowed = ((codes & swing_code) == swing_code) & ((codes & ~(swing_code | free_code)) == 0)
        allowed &= self._enough_down
        rows = np.flatnonzero(allowed)
        # Support: the centre, now and when the candidate's first swing ends, inside the
        # polygon of the legs left down by the margin.
        s = self.combinations[rows]
        remaining = np.where(swinging, state.remaining, np.inf).min()
        ends = np.where(s & ~swinging, state.swing_time, np.inf).min(axis=1)
        first_end = np.minimum(remaining, ends)
        first_end[~np.isfinite(first_end)] = 0.0
        feet = np.asarray(state.feet, float)
        directions = self.directions(feet)
        projections = feet @ directions.T  # (legs, P)
        support = np.where(s.T[:, :, None], -_FAR, projections[:, None]).max(axis=0)  # (rows, P)
        later = first_end[:, None] * (np.asarray(state.velocity, float) @ directions.T)
        distance = np.maximum((-support).max(axis=1), (later - support).max(axis=1))
        allowed[rows] = distance <= -self.min_support_margin
        allowed[swing_code] = True  # holding (no new lift) is always possible
        return allowed

    def code(self, stages) -> int:
        """The integer code of a combination (bit i: leg i swings)."""
        return int(np.asarray(stages, bool) @ self._weights_of_bits)

    def planned_footholds(self, state: LiftState, delays) -> np.ndarray:
        """(delays, legs, 2): where each leg would land if lifted each of ``delays``
        seconds from now, by the scheduler's rule, in the heading frame now."""
        v = np.asarray(state.velocity, float)
        wz = float(state.yaw_rate)
        t_land = np.asarray(delays, float)[:, None] + np.asarray(state.swing_time, float)
        # In the body frame a stance foot moves at -(v + w z x r); it lands half a stroke
        # ahead of its nominal foothold, in the body's heading at touch-down.
        half = 0.5 * state.duty * state.period
        ax = self.nominal[:, 0] + half * (v[0] - wz * self.nominal[:, 1])
        ay = self.nominal[:, 1] + half * (v[1] + wz * self.nominal[:, 0])
        c, s = np.cos(wz * t_land), np.sin(wz * t_land)
        gain = self.foothold_gain
        out = np.empty((*t_land.shape, 2))
        out[..., 0] = c * ax - s * ay + t_land * v[0] + gain * float(state.velocity_error[0])
        out[..., 1] = s * ax + c * ay + t_land * v[1] + gain * float(state.velocity_error[1])
        return out

    def excess(self, positions: np.ndarray, centre: np.ndarray, yaw: np.ndarray) -> np.ndarray:
        """(steps, ..., legs): each foot's distance beyond its reach [m], feet at
        ``positions`` (..., legs, 2) with the body at ``centre`` (steps, 2) and heading
        ``yaw`` (steps,) relative to now."""
        extra = (1,) * (positions.ndim - 1)
        relative = positions[None] - centre.reshape(-1, *extra, 2)  # (steps, ..., legs, 2)
        c, s = np.cos(yaw).reshape(-1, *extra), np.sin(yaw).reshape(-1, *extra)
        x = c * relative[..., 0] + s * relative[..., 1] - self.nominal[:, 0]
        y = -s * relative[..., 0] + c * relative[..., 1] - self.nominal[:, 1]
        distance = np.hypot(x, y)
        bins = np.rint(np.arctan2(y, x) * (self._reach_bins / (2 * np.pi))).astype(int)
        reach = self.reach[self._leg_index, bins % self._reach_bins]
        return np.maximum(distance - reach, 0.0)

    def time_grid(self, state: LiftState) -> tuple[np.ndarray, np.ndarray]:
        """(sample times, their weights) on [0, T_h] [s]: the forecast step [0, delta]
        first, then ``horizon_steps`` equal steps (midpoints). The first step makes the
        one difference between lifting now and lifting at the next decision (the legs'
        stance over [0, delta]) visible to eq. (24) however coarse the rest."""
        horizon = self.horizon_periods * state.period
        delta = min(max(float(state.forecast), 0.0), 0.5 * horizon)
        step = (horizon - delta) / self.steps
        t = np.empty(self.steps + 1)
        t[0] = 0.5 * delta
        t[1:] = delta + (np.arange(self.steps) + 0.5) * step
        weights = np.full(self.steps + 1, step)
        weights[0] = delta
        return t, weights

    def branches(self, state: LiftState, t: np.ndarray):
        """Each leg's course over the horizon on its three branches: 0 not lifted (a
        swinging leg lands on its planned touch-down, a stance leg stays), 1 lifted now,
        2 lifted at the forecast step (stance until then). Returns (air (3, N, legs),
        landed (3, N, legs), landing positions (3, legs, 2))."""
        swinging = np.asarray(state.swinging, bool)
        swing_time = np.asarray(state.swing_time, float)
        remaining = np.where(swinging, state.remaining, 0.0)
        delta = t[0] * 2.0
        tt = t[:, None]
        air = np.empty((3, len(t), self.legs), bool)
        air[0] = swinging & (tt < remaining)
        air[1] = tt < swing_time
        air[2] = (tt >= delta) & (tt < delta + swing_time)
        landed = np.empty_like(air)
        landed[0] = swinging & ~air[0]
        landed[1] = ~air[1]
        landed[2] = tt >= delta + swing_time
        positions = np.empty((3, self.legs, 2))
        positions[0] = state.touch_down
        positions[1:] = self.planned_footholds(state, (0.0, delta))
        return air, landed, positions

    def costs(self, state: LiftState, lift: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """J_s of eq. (21) for every row of ``lift`` ((candidates, legs) bool: stance legs
        lifted), lifting now, and J+_s of eq. (24), the same lifts at the next decision:
        ((candidates,), (candidates,)), in one batch.

        A leg's course has three branches only (see ``branches``); each is computed once
        per leg and step on small (steps, legs) arrays, and a row picks one per leg. The
        one array of the candidates' size is the support polygon's selection, over the
        legs that may lift ("free"); the others' share is one max.
        """
        w = self.weights
        lift = np.asarray(lift, bool)
        rows = len(lift)
        t, dt = self.time_grid(state)
        v = np.asarray(state.velocity, float)
        centre = t[:, None] * v  # (N, 2)
        air, landed, landings = self.branches(state, t)
        feet = np.asarray(state.feet, float)
        directions = self.directions(feet)  # (P, 2)
        # Branch per leg of every row: rows [0, C) lift now, rows [C, 2C) wait.
        branch = np.concatenate([lift * 1, lift * 2])  # (R, legs)
        one = (branch == 1).astype(float)
        two = (branch == 2).astype(float)
        # Support function of every branch's foot, legs first: (3, legs, N, P).
        proj_feet = feet @ directions.T  # (legs, P)
        proj_landed = landings @ directions.T  # (3, legs, P)
        proj = np.where(
            landed.transpose(0, 2, 1)[..., None], proj_landed[:, :, None], proj_feet[:, None]
        )
        proj[air.transpose(0, 2, 1)] = -_FAR
        lifted_somewhere = lift.any(axis=0)
        free = np.flatnonzero(lifted_somewhere)
        fixed = np.flatnonzero(~lifted_somewhere)
        support = np.full((rows * 2, len(t), len(directions)), -_FAR)
        if len(fixed):
            support[:] = proj[0, fixed].max(axis=0)
        if len(free):
            picked = proj[branch[:, free].T, free[:, None]]  # (free, R, N, P)
            np.maximum(support, picked.max(axis=0), out=support)
        # Body balance against the needed centre of pressure.
        h, g = self.height, self.gravity
        tilt = np.asarray(state.tilt, float)
        offset = math.sqrt(h / g) * np.asarray(state.velocity_error, float) + h * np.array(
            [tilt[1], -tilt[0]]
        )
        decay = np.exp(-t / max(float(np.max(state.swing_time)), 1e-3))
        needed = (centre + decay[:, None] * offset) @ directions.T  # (N, P)
        signed = (needed - support).max(axis=2)  # (R, N)
        acceleration = (g / h) * np.clip(signed, 0.0, h)  # a fallen body goes no farther
        velocity = np.cumsum(acceleration * dt, axis=1)
        position = np.cumsum(velocity * dt, axis=1)
        balance = (
            w.acceleration * acceleration**2 + w.velocity * velocity**2 + w.position * position**2
        ) @ dt
        # Workspace: each branch's stance feet beyond reach, integrated per leg.
        yaw = state.yaw_rate * t
        excess = self.excess(np.concatenate([feet[None], landings]), centre, yaw)  # (N, 4, legs)
        excess = np.where(landed, excess[:, 1:].transpose(1, 0, 2), excess[:, 0][None])
        per_leg = np.where(air, 0.0, excess * excess).transpose(0, 2, 1) @ dt  # (3, legs)
        workspace = w.workspace * (
            per_leg[0].sum() + one @ (per_leg[1] - per_leg[0]) + two @ (per_leg[2] - per_leg[0])
        )
        # J*_st: the support rate of each step's stance set (its code: the legs in the
        # air), plus the lifted legs' swings.
        bits = air * self._weights_of_bits  # (3, N, legs)
        codes = (
            bits[0].sum(axis=1)
            + (one @ (bits[1] - bits[0]).T).astype(int)
            + (two @ (bits[2] - bits[0]).T).astype(int)
        )  # (R, N)
        swings = (one + two) @ np.asarray(state.swing_cost, float)
        energy = self.support_rate[codes] @ dt + swings
        total = w.energy * energy + balance + workspace
        return total[:rows], total[rows:]

    # -- the decision ------------------------------------------------------------------
    def decide(self, state: LiftState) -> LiftDecision:
        """Eqs. (22)-(24): the allowable set, its best combination, lift now or wait."""
        swinging = np.asarray(state.swinging, bool)
        allowed = self.allowed(state)
        candidates = self.combinations[allowed]
        lifts = candidates & ~swinging
        costs, waits = self.costs(state, lifts)
        best = int(np.argmin(costs))
        cost = float(costs[best])
        cost_wait = float(waits[best]) if lifts[best].any() else cost
        lift = lifts[best] if cost < cost_wait else np.zeros(self.legs, bool)
        return LiftDecision(
            lift=lift,
            best=candidates[best].copy(),
            best_code=self.code(candidates[best]),
            cost=cost,
            cost_wait=cost_wait,
            candidates=int(len(candidates)),
        )
