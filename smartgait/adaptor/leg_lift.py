"""Which stance legs to lift now: eqs. (21)-(24) of the paper, as one numpy batch.

Every decision enumerates the leg-stage combinations s (bit i set: leg i swings) that
eq. (22) allows, scores all of them at once with eq. (21),

    J_s(s) = J*_st(s, T*_sw) + int_0^T_h E(t) dt,
    E(t)   = |e_b''|^2_Qa + |e_b'|^2_Qv + |e_b|^2_Qp + sum_{i in c(t)} |e_l,i(t)|^2_Ql,

takes the best, s*_c (eq. 23), and lifts its new legs only if that is cheaper now than
at the next forecast moment (eq. 24): J_s(s*_c) < J+_s(s*_c), the same lifts one
prediction step later. Otherwise the current stages s_c hold. The forecast moment is
the horizon's next sample, not the adaptor's next decision (10 ms): with a delay
shorter than a step, J+ differed from J by which sample a shifted landing fell on
(a sampling artefact of a whole step's support cost, which decided lifts in the first
walks: legs lifted again 0.06 s after landing); shifted by exactly one step, both see
the same swing, and they differ by what waiting a step really changes: the lifted legs'
stance (and their excess over reach) in the first step, the landing a step later.
Often it changes nothing: when the lifts and every later event shift by one step inside
the horizon with no foot beyond its reach, J+ sums the same support rates in another
order, and J = J+ but for rounding (a quarter of the decisions to lift or wait over the
16 s stroll; the rest differ by 1e-4 J and more). Those hold, as eq. (24) says for
J >= J+: a lift goes out only when waiting costs more than ``TIE_TOLERANCE`` of J, so no
decision turns on the order of a sum.

The predicted contact sequence of a candidate, on ``horizon_steps`` midpoints of
[0, T_h], T_h = ``horizon_periods`` x T >= T_sw + T_c (the paper's rule), is a rollout:
a leg now in swing lands after its remaining swing time on its planned foothold; a leg
the candidate lifts swings for its T*_sw,i (eqs. 17-20) and lands on the foothold the
scheduler plans for it now (``landing``; without known terrain, the scheduler's rule:
the nominal foothold about the body at touch-down, half a stance stroke ahead, plus the
velocity-error correction). The legs left down are not left down for good: from the
next step on, the later decisions are played by a reflex, at each step lifting every
stance leg that is out of its reach, the furthest out first, unless it would find no
foothold (``later_footholds``) or lifting it would break the support rule of eq. (22)
that a decision then would apply (``allowed``): on the feet where the rollout has them
then, the centre at the lift and when the first swing ends inside the polygon of the
legs left down; it swings for its T*_sw,i and lands by the scheduler's rule. A row's own
lift a forecast step later (J+ of eq. 24) obeys the same rule. The body's centre moves
on with the command: toward the command's target at its acceleration limits, each axis on
its own, as the command source shapes it (``CommandMotion``), then at the target. With
the command as it is now held instead, a walk starting from a stand (the command ramping
up to 0.3 m/s over 0.3 s) looked slower than it would be: lifting a diagonal pair looked
cheaper than a tripod, and a pair in the air leaves no middle leg free to lift (the
diagonal runs through the centre), so a middle foot was left down until 0.2 m behind its
nominal foothold, twice its reach, in every one of eight seeded starts. Uniform steps
suffice:
every term is smooth in time but the contact switches, and those are resolved to one
step (T_h / 10 by default, 0.06 s for a 0.6 s period, a quarter of a swing).

Why a rollout. Scored with the legs left down kept down, every leg that would run out of
reach within the horizon rode along with whichever leg had to lift (in closed loop legs
lifted again 0.06 s after landing, and the walk cost 45% more torque than the tripod);
counted only until a lift now would have landed (T*_sw,i), a candidate looked free of
what it did to the legs it held down: lifting a leg's neighbour holds that leg down for
the neighbour's whole swing. From a stand the first lifts then split the tripods into
waves, a back leg held down by its neighbours' swings ran 0.05 m and more past its
reach, its knee to the joint limit, and the WBC's QP failed: walking forward at 0.3 m/s
from eight seeded starts, 2 walks were clean and 2 fell. With the rollout a candidate
pays for the legs it holds down, and lifting a tripod before the other one runs out of
reach (a whole swing before) is what the costs ask for: 8 clean of 8
(``diagrams/gait_robustness.py``).

Why the support rule on the rollout's own feet. With a table of which legs' swings hold
which others down at the nominal stand, the rollout let a leg lift that no decision
would: before a known trench (``forbidden``) the feet gather at its near edge while the
body walks on over them, and the polygon of the legs left down no longer holds the
centre. The rollout had the front legs cross there later; the decisions then could lift
nothing, and the body ran past its feet until the WBC's QP failed (forward over the
0.25 m trench, every start fell). Played by the rule the decisions use, waiting shows
as what it is, the body left unsupported, and the front legs cross while the legs left
down still hold it (``diagrams/gait_robustness.py``, README).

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
  It is one masked max per step over a (candidates, legs, directions) array: no hull.
* Workspace: each stance foot's excess over its leg's reach about the nominal foothold,
  in the direction it is displaced (``reach``, from the leg's kinematics), as the body
  moves on: squared, weighted, integrated over the rollout. At rest (the command zero,
  the body still and level) the reach of a foot standing still shrinks to
  ``rest_tolerance`` about its nominal foothold, any way: a push or a drag that left the
  feet elsewhere is answered by settling steps back to the nominal stance, the reflex
  taking them in the rollout too. (Where the paper is silent: without them a 100 N
  drag left the robot standing with its feet up to 5 cm off, the dragged one 2.3 cm.)

The allowable set of eq. (22): legs in swing stay in swing; stance legs marked ready (the
caller's rule, e.g. a minimum stance time) may lift or hold; others hold; at least
``min_stance_legs`` stay down, in a stance set the support-rate table can stand on (not
three neighbours, such as FL, FR and MR); and the legs left down must hold the body: its
centre now and where it will be when the first swing of the candidate ends lies in
their support polygon by ``min_support_margin``. The current stages (no new lift) are
always allowed:
holding is always possible, even when the polygon is already poor.

No Drake: constants are built once in the constructor; a decision is one rollout of
every candidate lifting now, with the best's lifts a step later (J+) in the same batch
when the last decision's best guessed it, else in a second rollout of one row. What the
rollouts share (the horizon: the footholds, the reach excess of every place a foot can
stand at every step, the support projections) is numpy, as arrays over the legs and
steps; the rollout itself, each row's contact sequence step by step under the reflex
and its integrals, is compiled (``rollout_kernel``, numba: as numpy arrays over the
candidates it was about 30 interpreter round trips a step, 1-3 ms a decision). A row's
cost does not depend on the other rows of its batch, to the last bit, and is the
whole-array form's to the last bit.
"""

from __future__ import annotations

import copy
import dataclasses
import math

import numpy as np

from smartgait.adaptor import rollout_kernel

STANDARD_GRAVITY = 9.81
EXIT_CLEARANCES = (0.02, 0.015, 0.01, 0.005, 1e-4)
"""[m] A foothold moved off forbidden ground lands this far past the edge, the first
that its leg reaches (the scheduler's, smartgait.gait.foothold_map.EXIT_CLEARANCES: this
module stays free of the rest of the package; a test checks that they agree)."""
REST_TOLERANCE = 0.015
"""[m] At rest, a stance foot further than this from its nominal foothold is due for a
settling step (``LegLiftDecider.excess``)."""
REST_SPEED = 0.03
"""[m/s] The body moves slower than this, by the estimate, for settling steps."""
REST_TURN_RATE = 0.1
"""[rad/s] The body turns slower than this, by the estimate, for settling steps (a body
turning back to its heading carries its feet round as a moving one does)."""
REST_TILT = 0.05
"""[rad] The body tilts less than this from its target for settling steps."""
TIE_TOLERANCE = 1e-9
"""Relative: eq. (24) lifts only if J+ exceeds J by more than this share of |J| (at
least 1): rounding noise is a tie, and a tie holds."""
_FAR = rollout_kernel.FAR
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
        landing: (legs, 2) where a lift now would land, as the scheduler will plan it
            around known forbidden terrain (NaN rows: the rule of planned_footholds);
            None: the rule for every leg (no terrain known).
        blocked_later: (legs,) bool, ready legs the terrain leaves no foothold for if
            they lift a forecast step from now (the foot runs out of allowed ground):
            waiting keeps them down for the whole horizon. None: no such leg.
        forbidden: (strips, 5) the known forbidden ground, each strip as (centre x,
            centre y, the direction it is crossed in [rad], half width, half length),
            heading frame (FootholdMap's strips); None: none known. The rollout's later
            lifts land off it (see ``LegLiftDecider.later_footholds``).
        target: (vx, vy, wz) the command is moving toward [m/s, rad/s], heading frame
            now; None: the command holds over the horizon.
        acceleration: (3,) the command's acceleration limits toward ``target`` [m/s^2,
            rad/s^2] (the command source's), > 0; None with ``target`` None.
        still: (legs,) bool, stance feet standing still on the ground (not dragged or
            sliding): at rest, the ones a settling step may correct
            (``LegLiftDecider.excess``); None: not known, no settling steps.
        yaw_rate_error: estimated minus commanded yaw rate [rad/s].
        reach: (legs, K) this decision's reach polygons (the decider's ``reach`` at
            another body height: the body lowered beside forbidden ground); None: the
            decider's.
        body_height: this decision's body height for the LIP [m]; None: the decider's.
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
    landing: np.ndarray | None = None
    blocked_later: np.ndarray | None = None
    forbidden: np.ndarray | None = None
    target: np.ndarray | None = None
    acceleration: np.ndarray | None = None
    still: np.ndarray | None = None
    yaw_rate_error: float = 0.0
    reach: np.ndarray | None = None
    body_height: float | None = None


class CommandMotion:
    """The command over the horizon, and the body on it: each axis of (vx, vy, wz) moves
    from the command now toward its target at its acceleration limit (as the command
    source shapes it), then holds; the body's centre and heading are its integrals, in the
    heading frame now (the path is not turned by the heading on the way, as everywhere in
    the rollout). ``steady``: the command holds (no target, or there already); then every
    formula is the constant-velocity one, to the last bit.

    Raises:
        ValueError: a target that is not 3 finite values, or without 3 finite
            acceleration limits > 0; the message names the value."""

    def __init__(self, state: LiftState):
        self.start = np.array([state.velocity[0], state.velocity[1], state.yaw_rate], float)
        self.v = complex(self.start[0], self.start[1])
        self.wz = float(self.start[2])
        change = np.zeros(3)
        if state.target is not None:
            target = np.asarray(state.target, float)
            if target.shape != (3,) or not np.isfinite(target).all():
                raise ValueError(f"target = {state.target!r}: must be 3 finite values")
            limit = np.asarray(np.nan if state.acceleration is None else state.acceleration, float)
            if limit.shape != (3,) or not (np.isfinite(limit).all() and (limit > 0).all()):
                raise ValueError(
                    f"acceleration = {state.acceleration!r} with a target: must be 3 "
                    "finite values > 0 [m/s^2, m/s^2, rad/s^2]"
                )
            change = target - self.start
        self.steady = not change.any()
        self.at_rest = self.steady and not self.start.any()
        """The command is zero and stays zero (no target elsewhere)."""
        if not self.steady:
            self._rate = np.sign(change) * limit  # the acceleration while it ramps
            self._ramp = np.abs(change) / limit  # how long each axis ramps [s]

    def _ramped(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(..., 3) the command and its integral since now at times ``t`` (...) [s]."""
        t = np.asarray(t, float)[..., None]
        ramping = np.minimum(t, self._ramp)
        command = self.start + self._rate * ramping
        integral = self.start * t + self._rate * (0.5 * ramping**2 + self._ramp * (t - ramping))
        return command, integral

    def velocity(self, t: np.ndarray) -> tuple:
        """(v complex, yaw rate) of the command at times ``t`` [s]."""
        if self.steady:
            return self.v, self.wz
        command, _ = self._ramped(t)
        return command[..., 0] + 1j * command[..., 1], command[..., 2]

    def travel(self, t: np.ndarray) -> tuple:
        """(centre complex [m], heading [rad]) of the body at times ``t`` [s], from now."""
        if self.steady:
            return t * self.v, self.wz * t
        _, integral = self._ramped(t)
        return integral[..., 0] + 1j * integral[..., 1], integral[..., 2]


class _Centre:
    """The body's centre at given times, projected on the support directions: a
    callable t (...) -> (..., P) [m]."""

    def __init__(self, motion: CommandMotion, directions: np.ndarray):
        self._motion = motion
        self._directions = directions
        # The constant-velocity case as it always was: t times v projected.
        self._velocity = (motion.v * directions).real
        # The same for the compiled rollout (rollout_kernel._centre).
        ramping = not motion.steady
        self.kernel_arguments = (
            motion.steady,
            np.ascontiguousarray(self._velocity),
            motion.start,
            motion._rate if ramping else np.zeros(3),
            motion._ramp if ramping else np.zeros(3),
            np.ascontiguousarray(directions.real),
            np.ascontiguousarray(directions.imag),
        )

    def __call__(self, t) -> np.ndarray:
        if self._motion.steady:
            return np.asarray(t, float)[..., None] * self._velocity
        centre, _ = self._motion.travel(t)
        return (np.asarray(centre)[..., None] * self._directions).real


@dataclasses.dataclass
class _Horizon:
    """The arrays every rollout of one decision shares (LegLiftDecider.horizon)."""

    t: np.ndarray  # (N,) step midpoints [s]
    delta: float  # the step [s]
    needed: np.ndarray  # (N, P) the needed centre of pressure, projected
    centre: _Centre  # the body's centre at times t, projected
    excess_at: np.ndarray  # (N, S, legs) each place's reach excess at each step
    projections_at: np.ndarray  # (S, legs, P) each place's support projections
    eligible: np.ndarray  # (N, legs) bool: the reflex may lift a leg at step k
    now_finite: np.ndarray  # (legs,) bool: a lift now lands somewhere
    later_finite: np.ndarray  # (legs,) bool: a lift a step later lands somewhere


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


def _kernel_array(value, dtype) -> np.ndarray:
    """``value`` as the compiled loops take it: contiguous and writeable (a read-only or
    strided array would make numba compile another version, for seconds, in a tick)."""
    return np.require(value, dtype, ["C", "W"])


def _per_leg(value, dtype, name: str, shape: tuple) -> np.ndarray:
    """A per-leg input for the compiled loops, checked: they index it by leg unchecked."""
    array = _kernel_array(value, dtype)
    if array.shape != shape:
        raise ValueError(f"{name} has shape {array.shape}: must be {shape} (one per leg)")
    return array


def _support_rows(decider, projections, air, land) -> tuple:
    """``supported``'s and ``liftable``'s arrays, checked, as rows: (rows, legs, P),
    (rows, legs), (rows, legs), and the leading shape of ``air``."""
    air = np.asarray(air, bool)
    projections = np.asarray(projections, float)
    legs = decider.legs
    lead = air.shape[:-1]
    if air.ndim < 1 or air.shape[-1] != legs or projections.shape[:-1] != (*lead, legs):
        raise ValueError(
            f"projections has shape {projections.shape} and air {air.shape}: must be "
            f"(..., {legs}, directions) and (..., {legs})"
        )
    try:
        land = np.broadcast_to(np.asarray(land, float), air.shape)
    except ValueError:
        raise ValueError(
            f"land has shape {np.shape(land)}: must broadcast to air's {air.shape}"
        ) from None
    rows = int(np.prod(lead))
    return (
        _kernel_array(projections.reshape(rows, legs, projections.shape[-1]), float),
        _kernel_array(air.reshape(rows, legs), bool),
        _kernel_array(land.reshape(rows, legs), float),
        lead,
    )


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
        short_step_strokes: the shares of the coming stance stroke, in order, an exit
            from forbidden ground must stay in reach for (the scheduler's planner's,
            FootholdPlanner.short_step_strokes): (1.0,) for whole strokes only; each in
            [0, 1].
        rest_tolerance: how far from its nominal foothold a stance foot may stand at
            rest before it is due for a settling step [m], > 0 (inf: no settling).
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
        short_step_strokes: tuple = (1.0,),
        rest_tolerance: float = REST_TOLERANCE,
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
        strokes = tuple(float(x) for x in short_step_strokes)
        if not strokes or not all(0.0 <= x <= 1.0 for x in strokes):
            raise ValueError(
                f"short_step_strokes = {short_step_strokes!r}: must be shares in [0, 1], "
                "at least one"
            )
        if not (rest_tolerance > 0):  # inf: no settling steps
            # 0 would step for ever: every landing misses by a few millimetres.
            raise ValueError(f"rest_tolerance = {rest_tolerance!r} m: must be > 0 (inf: none)")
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
        self.short_step_strokes = strokes
        self.rest_tolerance = float(rest_tolerance)
        # Infeasible stance sets are never chosen: an infinite rate would turn 0 x inf
        # into NaN in the sums, so they cost a finite amount far above any other.
        finite = np.isfinite(rate)
        worst = float(rate[finite].max()) if finite.any() else 1.0
        self.support_rate = np.where(finite, rate, 1e3 * max(worst, 1.0))
        # The stance sets that can carry the body (the table's finite rates): the
        # allowable set and the rollout's later lifts never leave the legs down in
        # another. The support rule alone, on the feet where they are, let the rollout
        # lift into a set the table cannot stand on (three neighbours: FL, FR, MR); it
        # then paid that set's stand-in rate (some 14000 a step) for what it predicted,
        # and the decision took whatever lift avoided the prediction.
        self._can_stand = finite
        # The support rule's constants as the compiled rollout takes them.
        self.support_rules = (self._can_stand, self.min_stance_legs, self.min_support_margin)
        self._kernel_weights = np.array(
            [
                weights.energy,
                weights.acceleration,
                weights.velocity,
                weights.position,
                weights.workspace,
            ]
        )
        rollout_kernel.warm_up()  # no decision waits on the compiler
        self.combinations = all_combinations(legs)
        self._transposed = np.ascontiguousarray(self.combinations.T)  # (legs, 2^legs)
        self._weights_of_bits = 1 << np.arange(legs)
        self._codes = np.arange(2**legs)
        self._stance_count = legs - self.combinations.sum(axis=1)
        self._enough_down = self._stance_count >= self.min_stance_legs
        first, second = np.nonzero(~np.eye(legs, dtype=bool))
        self._pairs = (first, second)  # every ordered pair of legs
        # Planar vectors are complex numbers x + iy below: a rotation is one product,
        # a dot product u . x is Re(conj(u) x), and a (.., 2) array needs no stacking.
        self._nominal = nominal[:, 0] + 1j * nominal[:, 1]
        bins = reach.shape[1]
        self._reach_directions = np.conj(np.exp(2j * np.pi * np.arange(bins) / bins))
        self._t_unit = np.arange(self.steps) + 0.5  # step midpoints, in steps
        # The lifts of the last decision's best: ``decide``'s guess at this one's, for
        # speed only (it never changes a decision).
        self._guess = np.zeros(legs, bool)

    # -- pieces ----------------------------------------------------------------------
    @staticmethod
    def planar(points) -> np.ndarray:
        """(n, 2) points as (n,) complex numbers."""
        points = np.asarray(points, float)
        return points[..., 0] + 1j * points[..., 1]

    def directions(self, feet: np.ndarray) -> np.ndarray:
        """(P,) conjugated unit normals (to the right, complex) of the lines from foot i
        to foot j, for every ordered pair of ``feet`` ((legs,) complex), each distinct
        one once: the support polygon's edge normals are among them; u . x is
        Re(result x). A pair of coincident feet gets the x axis (any unit vector keeps
        the max a lower bound)."""
        edge = feet[self._pairs[1]] - feet[self._pairs[0]]
        length = np.abs(edge)
        # normal = -i edge / |edge|; its conjugate i conj(edge) / |edge|
        normals = np.where(length > 1e-9, 1j * np.conj(edge) / np.maximum(length, 1e-9), 1.0)
        # Parallel edges share a normal (a symmetric footprint has many): one is enough,
        # and it halves the batch's largest arrays at a symmetric stand.
        _, first = np.unique(np.rint(np.angle(normals) * 1e4), return_index=True)
        return normals[first]

    def allowed(self, state: LiftState, directions: np.ndarray | None = None) -> np.ndarray:
        """(2^legs,) bool: the allowable set of eq. (22) (see the module's docstring).
        ``directions``: ``self.directions`` of the feet now, if already at hand."""
        swinging = np.asarray(state.swinging, bool)
        swing_code = self.code(swinging)
        free_code = self.code(np.asarray(state.ready, bool) & ~swinging)
        codes = self._codes
        # Swinging legs stay in swing; only ready stance legs lift; enough stay down.
        allowed = ((codes & swing_code) == swing_code) & ((codes & ~(swing_code | free_code)) == 0)
        allowed &= self._enough_down & self._can_stand
        allowed[swing_code] = False
        rows = np.flatnonzero(allowed)
        if len(rows):
            # Support: the centre, now and when the candidate's first swing ends, inside
            # the polygon of the legs left down by the margin.
            up = self._transposed[:, rows]  # (legs, rows)
            remaining = float(np.min(state.remaining[swinging])) if swing_code else np.inf
            ends = np.where(up & ~swinging[:, None], state.swing_time[:, None], np.inf).min(0)
            first_end = np.minimum(ends, remaining)
            feet = self.planar(state.feet)
            if directions is None:
                directions = self.directions(feet)
            projections = (feet[:, None] * directions).real  # (legs, P)
            support = np.where(up[..., None], -_FAR, projections[:, None]).max(axis=0)
            centre = _Centre(CommandMotion(state), directions)
            later = centre(np.minimum(first_end, _FAR)) - support  # (rows, P)
            distance = np.maximum((-support).max(axis=1), later.max(axis=1))
            allowed[rows] = distance <= -self.min_support_margin
        allowed[swing_code] = True  # holding (no new lift) is always possible
        return allowed

    def code(self, stages) -> int:
        """The integer code of a combination (bit i: leg i swings)."""
        return int(np.asarray(stages, bool) @ self._weights_of_bits)

    def forecast_step(self, period: float) -> float:
        """The horizon's step for a gait period [s]: also the forecast step of eq. (24)."""
        return self.horizon_periods * float(period) / self.steps

    def time_grid(self, state: LiftState) -> tuple[np.ndarray, np.ndarray]:
        """(sample times, their weights) on [0, T_h] [s]: ``horizon_steps`` equal steps,
        at their midpoints. One step is also the forecast step of eq. (24)."""
        step = self.forecast_step(state.period)
        return self._t_unit * step, np.full(self.steps, step)

    def planned_footholds(
        self, state: LiftState, t_land: np.ndarray, motion: CommandMotion | None = None
    ) -> np.ndarray:
        """Where each leg lands (complex, heading frame now) after a swing ending at
        ``t_land`` ((..., legs) [s]), by the scheduler's rule: in the body frame a stance
        foot moves at -(v + w z x r), so it lands half a stance stroke ahead of its
        nominal foothold, in the body's heading at touch-down, plus the velocity-error
        correction. ``motion``: the state's CommandMotion, if already at hand."""
        motion = motion if motion is not None else CommandMotion(state)
        error = complex(state.velocity_error[0], state.velocity_error[1])
        half = 0.5 * float(state.duty) * float(state.period)
        # The command at touch-down (the scheduler plans the foothold again every tick
        # of the swing, with the command then) and the body there.
        v, wz = motion.velocity(t_land)
        centre, heading = motion.travel(t_land)
        ahead = self._nominal + half * (v + 1j * wz * self._nominal)
        return np.exp(1j * heading) * ahead + (centre + self.foothold_gain * error)

    def excess(
        self,
        positions: np.ndarray,
        t: np.ndarray,
        state: LiftState,
        motion: CommandMotion | None = None,
    ) -> np.ndarray:
        """(steps, ..., legs): each foot's distance beyond its reach [m], the feet at
        ``positions`` ((steps, ..., legs) complex, heading frame now) with the body
        where the command takes it by ``t`` (``CommandMotion``). The reach is the
        polygon {d : u_k . d <= reach_k} of the K directions, so the excess is
        max_k (u_k . d - reach_k), clipped at 0: the distance beyond along the worst
        direction (conservative between directions).

        While settling (``settling``: the command at rest, the body still and level) a
        foot standing still (``_settled_legs``) counts as beyond once it is more than
        ``rest_tolerance`` from its nominal foothold, any way, if that is more: a standing
        robot's stance is the nominal one, and a foot a push, a drag or a stop left
        elsewhere is due for a settling step."""
        motion = motion if motion is not None else CommandMotion(state)
        t = np.reshape(t, (-1,) + (1,) * (positions.ndim - 1))
        beyond = self._beyond_reach(positions, t, state, motion)
        if self.settling(state, motion):
            off = np.abs(self._displaced(positions, t, motion)) - self.rest_tolerance
            beyond = np.maximum(beyond, np.where(self._settled_legs(state), off, -np.inf))
        return np.maximum(beyond, 0.0)

    def _settled_legs(self, state: LiftState) -> np.ndarray:
        """(legs,) bool: the legs a settling step may correct: feet standing still whose
        step would land within ``rest_tolerance`` of the nominal foothold. Beside known
        forbidden ground the scheduler puts a foot up to 2 cm past the edge instead;
        measured against the nominal foothold such a foot would step again and again
        onto the same exit."""
        legs = np.asarray(state.still, bool)
        if state.landing is not None:
            landing = self.planar(state.landing)
            known = np.isfinite(landing)
            near = np.abs(landing - self._nominal) <= self.rest_tolerance
            legs = legs & (~known | near)
        return legs

    def settling(self, state: LiftState, motion: CommandMotion | None = None) -> bool:
        """Whether displaced feet are due for settling steps (``excess``): the command at
        rest, the body still by the estimate (under REST_SPEED, REST_TURN_RATE and
        REST_TILT), and some stance foot standing still (``LiftState.still``; only those
        are settled). While a push still carries the body, the feet are where the balance
        needs them; settling them then chased the body: every landing was off again. A
        foot lifted while dragged (the body still) was pulled away through its swing, and
        the robot went on stepping about for two seconds."""
        motion = motion if motion is not None else CommandMotion(state)
        return (
            motion.at_rest
            and math.isfinite(self.rest_tolerance)
            and state.still is not None
            and bool(np.any(state.still))
            and math.hypot(*state.velocity_error) < REST_SPEED
            and abs(state.yaw_rate_error) < REST_TURN_RATE
            and math.hypot(*state.tilt) < REST_TILT
        )

    def _displaced(self, points: np.ndarray, t: np.ndarray, motion: CommandMotion) -> np.ndarray:
        """Each foot at ``points`` less its nominal foothold (complex, body frame), the
        body where the command takes it by ``t``."""
        centre, heading = motion.travel(t)
        return (points - centre) * np.exp(-1j * heading) - self._nominal

    def _beyond_reach(
        self,
        points: np.ndarray,
        t: np.ndarray,
        state: LiftState,
        motion: CommandMotion | None = None,
    ) -> np.ndarray:
        """max_k (u_k . d - reach_k) of each foot at ``points`` ((..., legs) complex,
        heading frame now), the body where the command takes it by ``t``
        (``CommandMotion``), ``t`` broadcast with
        ``points``: signed, > 0 beyond the reach polygon. ``motion``: the state's
        CommandMotion, if already at hand."""
        motion = motion if motion is not None else CommandMotion(state)
        displaced = self._displaced(points, t, motion)
        reach = self.reach if state.reach is None else state.reach
        if reach.shape != self.reach.shape:
            raise ValueError(f"LiftState.reach has shape {reach.shape}: must be {self.reach.shape}")
        along = (displaced[..., None] * self._reach_directions).real - reach
        return along.max(axis=-1)

    def reachable(
        self,
        points: np.ndarray,
        t: np.ndarray,
        state: LiftState,
        motion: CommandMotion | None = None,
    ) -> np.ndarray:
        """Whether each foothold of ``points`` ((..., legs) complex, heading frame now) is
        inside its leg's reach polygon about the nominal foothold with the body where it
        is at ``t`` (same shape) [s]."""
        return self._beyond_reach(points, t, state, motion) <= 1e-9

    def height_of(self, state: LiftState) -> float:
        """The body height [m] of ``state``'s decision (its own, else the decider's)."""
        return self.height if state.body_height is None else float(state.body_height)

    def later_footholds(self, state: LiftState, t_land: np.ndarray) -> np.ndarray:
        """Where lifts of later decisions land ((..., legs) complex, heading frame now),
        landing at ``t_land`` ((..., legs) [s]): the scheduler's rule
        (``planned_footholds``); one on known forbidden ground moves straight across the
        strip as the scheduler's planner moves it (FootholdPlanner, with the reach polygon
        for the leg's workspace): at each of EXIT_CLEARANCES in turn past an edge, an
        exit in reach over the whole stance, else over each of the short steps' shares in
        turn, at each share the nearer edge's before the farther's; NaN where none: no
        lift then. Strips are taken in turn (the map has one per known trench); a
        foothold no exit of one strip frees is dropped, where the scheduler would also
        try the exits of other strips that overlap it (and would pool their exits at
        each clearance)."""
        motion = CommandMotion(state)
        rule = self.planned_footholds(state, t_land, motion)
        return self._off_forbidden(rule, t_land, state, motion)

    def _off_forbidden(
        self, points: np.ndarray, t_land: np.ndarray, state: LiftState, motion: CommandMotion
    ):
        """``later_footholds`` from the rule's footholds ``points``."""
        if state.forbidden is None:
            return points
        strips = np.asarray(state.forbidden, float).reshape(-1, 5)
        stance = float(state.duty) * float(state.period)
        # One landing time per point: the batch's axes below line up with the points'.
        t_land = np.broadcast_to(np.asarray(t_land, float), points.shape)
        for strip in strips:
            local, inside, axis = self._in_strip(points, strip)
            if not inside.any():
                continue
            # As the scheduler's planner: at each clearance in turn, an exit in reach over
            # the whole stance, else (short steps) over the first share of it that has
            # one; at each, the nearer edge's before the farther's. Every clearance, share
            # and edge at once, (clearances, shares, 2 edges, ...) arrays, and the first
            # in that order that the leg reaches wins: a few numpy calls on larger arrays
            # cost less than a loop's many on small ones.
            shape = (1,) * points.ndim
            clearances = np.reshape(EXIT_CLEARANCES, (-1, 1, *shape))
            sides = np.reshape([1.0, -1.0], (1, 2, *shape))  # the nearer edge, the farther
            nearer = np.where(local.real >= 0.0, 1.0, -1.0)
            edge = sides * nearer * (strip[3] + clearances)  # (clearances, 2, ...)
            exits = points + (edge - local.real) * axis
            # Allowed and in reach at touch-down: the same for every share of the stance.
            landable = self.reachable(exits, t_land, state, motion) & self._off(exits, strips)
            shares = np.reshape(self.short_step_strokes, (-1, 1, 1, *shape))
            ok = landable & self.reachable(exits, t_land + shares * stance, state, motion)
            ok = np.swapaxes(ok, 0, 1)  # (clearances, shares, 2, ...): the order tried
            exits = np.broadcast_to(exits[:, None], ok.shape).reshape(-1, *points.shape)
            ok = ok.reshape(-1, *points.shape)
            first = ok.argmax(axis=0)
            found = np.take_along_axis(exits, first[None], axis=0)[0]
            moved = np.where(ok.any(axis=0), found, complex(np.nan, np.nan))
            points = np.where(inside, moved, points)
        return points

    @staticmethod
    def _in_strip(points: np.ndarray, strip: np.ndarray):
        """(local, inside, axis): the points in the strip's frame (across + i along),
        whether each is inside it, and its crossing direction (complex unit)."""
        cx, cy, angle, half_width, half_length = strip
        axis = complex(math.cos(angle), math.sin(angle))
        local = (points - complex(cx, cy)) * axis.conjugate()
        inside = (np.abs(local.real) < half_width) & (np.abs(local.imag) < half_length)
        return local, inside, axis

    @classmethod
    def _off(cls, points: np.ndarray, strips: np.ndarray) -> np.ndarray:
        """Whether each point is outside every strip (and finite)."""
        free = np.isfinite(points)
        for strip in strips:
            free &= ~cls._in_strip(points, strip)[1]
        return free

    def horizon(self, state: LiftState, directions: np.ndarray | None = None) -> _Horizon:
        """What every rollout of one decision shares (``rollout``): the time grid, where
        lifts land, the needed centre of pressure, and every place a foot can stand with
        its reach excess at each step and its support projections. ``directions``:
        ``self.directions`` of the feet now, if already at hand."""
        legs = self.legs
        t, dt = self.time_grid(state)
        delta, steps = float(dt[0]), len(t)
        blocked = (
            np.zeros(legs, bool)
            if state.blocked_later is None
            else np.asarray(state.blocked_later, bool)
        )
        swing_time = np.asarray(state.swing_time, float)
        feet = self.planar(state.feet)
        if directions is None:
            directions = self.directions(feet)
        # Where a lift at each step lands (later decisions' lifts), and this decision's:
        # on the scheduler's own footholds (``landing``) now; a step later those moved on
        # by what the rule's moves in a step (a leg the terrain blocks then: none).
        t_land = np.arange(steps)[:, None] * delta + swing_time  # (N, legs)
        motion = CommandMotion(state)
        rule = self.planned_footholds(state, t_land, motion)
        footholds = self._off_forbidden(rule, t_land, state, motion)
        now, later = footholds[0], footholds[1]
        if state.landing is not None:
            given = self.planar(state.landing)
            known = np.isfinite(given)
            now = np.where(known, given, now)
            later = np.where(known, given + rule[1] - rule[0], later)
        later = np.where(blocked, complex(np.nan, np.nan), later)
        # The needed centre of pressure on the support directions, per step: (N, P).
        h, g = self.height_of(state), self.gravity
        offset = math.sqrt(h / g) * complex(
            state.velocity_error[0], state.velocity_error[1]
        ) + h * complex(state.tilt[1], -state.tilt[0])
        needed = motion.travel(t)[0] + np.exp(-t / max(float(swing_time.max()), 1e-3)) * offset
        # Every place a foot can stand on the horizon, per leg: where it stands now, a
        # swing's planned touch-down, this decision's landing now or a step later, and a
        # later decision's landing at each step: (S, legs). Rows keep indices into it,
        # and each place's reach excess at every step and support projections are
        # computed once: (N, S, legs) and (S, legs, P).
        places = np.concatenate(
            [feet[None], self.planar(state.touch_down)[None], now[None], later[None], footholds]
        )
        with np.errstate(invalid="ignore"):  # the NaN places: no foothold, never stood on
            excess_at = self.excess(
                np.broadcast_to(places, (steps, *places.shape)), t, state, motion
            )
        return _Horizon(
            t=t,
            delta=delta,
            needed=np.ascontiguousarray((needed[:, None] * directions).real),
            centre=_Centre(motion, directions),
            excess_at=np.ascontiguousarray(excess_at),
            projections_at=np.ascontiguousarray((places[..., None] * directions).real),
            # Where the reflex may lift a leg at each step: it has a foothold then and
            # the terrain does not block it.
            eligible=np.isfinite(footholds) & ~blocked,
            now_finite=np.isfinite(now),
            later_finite=np.isfinite(later),
        )

    def supported(
        self,
        projections: np.ndarray,
        air: np.ndarray,
        land: np.ndarray,
        t0: float,
        centre,
    ) -> np.ndarray:
        """(...,) bool: the support rule of ``allowed`` for the legs of ``air``
        ((..., legs) bool) in the air, landing at ``land`` ((..., legs) [s]), at time
        ``t0`` [s]: at least ``min_stance_legs`` down, in a stance set that can carry
        the body (the support-rate table's), and the body's centre at
        ``t0`` and when the first of the swings ends at least ``min_support_margin``
        inside the polygon of the feet down. ``projections``: (..., legs, P) the feet's
        support projections on the directions; ``centre``: the horizon's ``_Centre``.
        The centre moves on a line at a steady command, so the two ends bound the whole
        interval (while the command ramps, nearly: its curve is a parabola); the yaw
        rate is left out, as ``allowed`` leaves it out. (The rollout's own check,
        ``rollout_kernel.supported``, row by row.)"""
        projections, air, land, lead = _support_rows(self, projections, air, land)
        out = np.array(
            [
                rollout_kernel.supported(
                    feet, up, landing, float(t0), centre.kernel_arguments, *self.support_rules
                )
                for feet, up, landing in zip(projections, air, land, strict=True)
            ],
            bool,
        )
        return out.reshape(lead)

    def liftable(
        self,
        projections: np.ndarray,
        air: np.ndarray,
        land: np.ndarray,
        t0: float,
        swing_time: np.ndarray,
        centre,
    ) -> np.ndarray:
        """(rows, legs) bool: whether each leg down, lifted alone at ``t0`` [s] for its
        ``swing_time`` with the legs of ``air`` ((rows, legs)) in the air, landing at
        ``land``, keeps the support rule (``supported``; ``projections`` (rows, legs,
        P)); False for the legs of ``air``. The rollout's reflex asks it
        (``rollout_kernel.liftable``) for the legs it would lift."""
        if np.ndim(air) != 2:
            raise ValueError(f"air has shape {np.shape(air)}: must be (rows, {self.legs})")
        projections, air, land, _ = _support_rows(self, projections, air, land)
        swing_time = _per_leg(swing_time, float, "swing_time", (self.legs,))
        out = np.zeros(air.shape, bool)
        for row in range(len(air)):
            rollout_kernel.liftable(
                projections[row],
                air[row],
                land[row],
                float(t0),
                swing_time,
                centre.kernel_arguments,
                *self.support_rules,
                ~air[row],
                out[row],
            )
        return out

    def rollout(
        self,
        state: LiftState,
        lift: np.ndarray,
        delay: np.ndarray,
        horizon: _Horizon | None = None,
    ) -> np.ndarray:
        """J_s of eq. (21) for every row of ``lift`` ((rows, legs) bool: the stance legs
        the row lifts), lifted ``delay`` ((rows,), 0 or 1) forecast steps from now, with
        the legs' future on the horizon simulated under the reflex of later decisions
        (see the module's docstring), all rows at once: (rows,). Rows are independent:
        a row's cost does not depend on the others in the batch. ``horizon``: this
        state's ``horizon``, if already at hand."""
        if horizon is None:
            horizon = self.horizon(state)
        return play_rollout(self, state, lift, delay, horizon)

    def costs(self, state: LiftState, lift: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """J_s of eq. (21) for every row of ``lift`` ((candidates, legs) bool: stance legs
        lifted), lifting now, and J+_s of eq. (24), the same lifts a forecast step
        later: ((candidates,), (candidates,)), from one rollout of both."""
        lift = np.asarray(lift, bool)
        rows = len(lift)
        both = self.rollout(state, np.concatenate([lift, lift]), np.repeat(np.array([0, 1]), rows))
        return both[:rows], both[rows:]

    # -- the decision ------------------------------------------------------------------
    def decide(self, state: LiftState) -> LiftDecision:
        """Eqs. (22)-(24): the allowable set, its best combination, lift now or wait.

        When holding is the only allowed combination there is nothing to compare and
        nothing is scored (cost and cost_wait are NaN): the common case while a tripod
        swings. (``Deliberation`` works the same decision out a few pieces at a time.)"""
        deliberation = Deliberation(self, state, self._guess)
        deliberation.work(math.inf)
        if deliberation.guess_next is not None:
            self._guess = deliberation.guess_next
        return deliberation.decision


def play_rollout(
    decider: LegLiftDecider,
    state: LiftState,
    lift: np.ndarray,
    delay: np.ndarray,
    horizon: _Horizon,
) -> np.ndarray:
    """``LegLiftDecider.rollout`` on a horizon at hand: (rows,) J_s of every row, played
    by the compiled loop
    (``rollout_kernel.play``: each row's contact sequence over the horizon's steps, then
    its costs)."""
    lift, delay = _kernel_array(lift, bool), _kernel_array(delay, np.int64)
    if lift.ndim != 2 or lift.shape[1] != decider.legs or delay.shape != (len(lift),):
        raise ValueError(
            f"lift has shape {lift.shape} and delay {delay.shape}: must be (rows, "
            f"{decider.legs}) and (rows,)"
        )
    legs = (decider.legs,)
    return rollout_kernel.play(
        lift,
        delay,
        _per_leg(state.swinging, bool, "swinging", legs),
        _per_leg(state.remaining, float, "remaining", legs),
        _per_leg(state.swing_time, float, "swing_time", legs),
        _per_leg(state.swing_cost, float, "swing_cost", legs),
        horizon.t,
        horizon.delta,
        horizon.now_finite,
        horizon.later_finite,
        horizon.eligible,
        horizon.excess_at,
        horizon.projections_at,
        horizon.needed,
        horizon.centre.kernel_arguments,
        *decider.support_rules,
        decider.support_rate,
        decider._kernel_weights,
        decider.height_of(state),
        decider.gravity,
    )


class Deliberation:
    """One decision of ``LegLiftDecider.decide``, worked out in pieces: a control tick's
    share of it at a time (``GaitAdaptor``), the same decision to the last bit however
    it is split.

    The pieces, in order:

    1. the allowable set of eq. (22) (``LegLiftDecider.allowed``); holding the only
       choice: decided;
    2. the horizon every rollout shares (``LegLiftDecider.horizon``);
    3. the rollout of every candidate lifting now, with J+ of ``guess`` (the lifts of the
       last scored decision's best, ``guess_next`` of the last deliberation; None: no
       guess);
    4. the costs and the best (eq. 23); decided if J+ is known (the best lifts nothing,
       or the guess was right);
    5. else J+ of the best, a rollout of one row; then eq. (24).

    Work is counted in units of about 0.12 ms on the development machine, from what each
    piece did, not from a clock: the same state splits the same way on any machine, so a
    simulation is repeatable. The pieces' constants below are their medians measured
    against the clock over the recorded decisions of a stroll, a walk and two trench
    crossings (README, Module C); a rollout's work grows with its rows (``ROW_WORK``;
    the reflex's support checks add little once compiled).

    The guess changes the work (a wrong one costs the second rollout), never the
    decision; the caller keeps it (``decide``: the decider; the GaitAdaptor: its
    Context, so a run's split over ticks does not depend on calls made elsewhere).

    ``work(budget)`` does pieces until ``budget`` is spent (at least one; the last may
    overrun it by its own work); ``advanced(budget)`` does the same on a copy and leaves
    this one as it was (a deliberation kept in a Context is never changed: copies of it
    may share it).
    """

    ALLOWED_WORK = 1.2
    HORIZON_WORK = 2.5
    ROLLOUT_WORK = 0.3
    ROW_WORK = 0.08
    CHOOSE_WORK = 0.2

    def __init__(self, decider: LegLiftDecider, state: LiftState, guess: np.ndarray | None = None):
        self._decider = decider
        self.state = state
        self._guess = np.zeros(decider.legs, bool) if guess is None else np.asarray(guess, bool)
        self.decision: LiftDecision | None = None
        self.guess_next: np.ndarray | None = None  # the next decision's guess, once scored
        self.pieces = 0  # pieces done
        self.spent = 0.0  # work done
        self._next = "_allowed"  # the next piece (a method's name: a copy calls its own)

    def __deepcopy__(self, memo) -> Deliberation:
        return self  # never changed once made (see the class docstring)

    @property
    def done(self) -> bool:
        return self.decision is not None

    def work(self, budget: float) -> float:
        """Does the next pieces until ``budget`` is spent (at least one, unless decided);
        returns the work done."""
        spent = 0.0
        while not self.done and (spent == 0.0 or spent < budget):
            spent += getattr(self, self._next)()
            self.pieces += 1
        self.spent += spent
        return spent

    def advanced(self, budget: float) -> Deliberation:
        """A copy with ``work(budget)`` done; this one is left as it was (the pieces
        replace what they change, never change it in place)."""
        other = copy.copy(self)
        other.work(budget)
        return other

    # -- the pieces ------------------------------------------------------------------
    def _decided(self, lift, best: int, cost: float, cost_wait: float) -> None:
        candidates = self._candidates
        self.decision = LiftDecision(
            lift=lift,
            best=candidates[best].copy(),
            best_code=self._decider.code(candidates[best]),
            cost=cost,
            cost_wait=cost_wait,
            candidates=int(len(candidates)),
        )
        self._next = None

    def _allowed(self) -> float:
        decider, state = self._decider, self.state
        self._directions = decider.directions(decider.planar(state.feet))
        self._candidates = decider.combinations[decider.allowed(state, self._directions)]
        if len(self._candidates) == 1:
            self._decided(np.zeros(decider.legs, bool), 0, math.nan, math.nan)
        else:
            self._lifts = self._candidates & ~np.asarray(state.swinging, bool)
            self._next = "_horizon"
        return self.ALLOWED_WORK

    def _horizon(self) -> float:
        self._shared = self._decider.horizon(self.state, self._directions)
        self._next = "_rollout"
        return self.HORIZON_WORK

    def _play(self, lift: np.ndarray, delay: np.ndarray) -> tuple[np.ndarray, float]:
        """A rollout of ``lift`` and ``delay``'s rows: their costs, and its work."""
        costs = play_rollout(self._decider, self.state, lift, delay, self._shared)
        return costs, self.ROLLOUT_WORK + self.ROW_WORK * len(lift)

    def _rollout(self) -> float:
        # J+ (eq. 24) is needed of the best only, known after the rollout. So the batch
        # carries J+ of a guess at the best: the last scored decision's best, the same
        # lifts in most decisions that need J+ (9 in 10 over the 16 s stroll); none after
        # a best that lifts nothing (the best of most of the next ones, no J+ needed); a
        # wrong guess costs a second rollout of one row. A row's cost does not depend on
        # the others in its batch, so the guess changes the time, never the decision.
        lifts, guess = self._lifts, self._guess
        self._guess_row = np.flatnonzero((lifts == guess).all(axis=1))[: int(guess.any())]
        count = len(lifts)
        self._costs, work = self._play(
            np.concatenate([lifts, lifts[self._guess_row]]),
            np.repeat(np.array([0, 1]), [count, len(self._guess_row)]),
        )
        self._next = "_choose"
        return work

    def _choose(self) -> float:
        count = len(self._lifts)
        costs = self._costs[:count]
        best = int(np.argmin(costs))
        self._best, self._cost = best, float(costs[best])
        lifted = self._lifts[best]
        self.guess_next = lifted.copy()
        if not lifted.any():
            self._eq_24(self._cost)
        elif len(self._guess_row) and self._guess_row[0] == best:
            self._eq_24(float(self._costs[count]))
        else:
            self._next = "_wait"
        return self.CHOOSE_WORK

    def _wait(self) -> float:
        cost_wait, work = self._play(self._lifts[self._best][None], np.ones(1, int))
        self._eq_24(float(cost_wait[0]))
        return work

    def _eq_24(self, cost_wait: float) -> None:
        cost = self._cost
        waiting_costs_more = cost_wait - cost > TIE_TOLERANCE * max(abs(cost), 1.0)
        lifted = self._lifts[self._best]
        lift = lifted.copy() if waiting_costs_more else np.zeros(self._decider.legs, bool)
        self._decided(lift, self._best, cost, cost_wait)
