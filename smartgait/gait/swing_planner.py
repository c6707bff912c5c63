"""The Swing Planner: reference position, velocity and acceleration of every foot."""

from __future__ import annotations

import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, ValueProducer

from smartgait.messages import GaitRhythm, LegRhythm
from smartgait.swing.baseline_curves import SWING_FAMILIES, swing_reference
from smartgait.swing.bezier import TwoSegmentBezier
from smartgait.timing import TimedLeafSystem

FOOT_REFERENCE_SIZE = 9
"""Per leg: position (3), velocity (3), acceleration (3), WCS."""
OPTIMIZED = "optimized"
FALLBACK_FAMILY = "cycloid"
"""Used for a swing the library does not cover (reported on ``library_fallback``)."""


CURVE_CACHE_SIZE = 256
HORIZONTAL_ARRIVAL = 0.9
"""Share of a library swing by which its horizontal motion is done: x and y run on the
swing's progress over this share, z on the progress itself. Module A's curves come down
to within millimetres of the ground while the foot still moves forward at up to 2 m/s
(the optimum spends little on height); a foot tracking its height closely touched the
ground early and friction stopped it, short of its foothold: 1.8-2.6 cm for the right
legs at 0.4 m/s, and up to 6 cm on a long step across a trench's strip. With the
horizontal motion done by 90% of the swing, every leg lands within 0.5 cm of its
foothold. At the arrival the horizontal reference comes to rest (at the library's grid
speeds exactly; between them its end velocity is off by up to 6 cm/s, as it was at
touch-down before), and its acceleration feed-forward drops to zero in one step, while
the foot is a few millimetres above the ground."""
PRECISE_HORIZONTAL_ARRIVAL = 0.7
"""The share of a library swing by which its horizontal motion is done when it lands
beside known forbidden ground (``LegRhythm.precise_landing``): there a foot a few
centimetres short of its foothold is a foot in the trench's margin. On a long step
across a trench's strip at the crossing height the foot ran 1.5 cm below its reference
(0.7 cm of tracking, the rest the estimate's attitude error on a front foot), touched
the ground at 74% of the swing while its horizontal reference still had 6 cm to go, and
stopped there, 2-7 cm short: over 16 seeded starts forward over 0.25 m, half of the
walks of either gait put a foot in the margins. At 70% the reference is still about
3 cm above the touch-down, twice that error (earlier, 60%, the faster horizontal motion
lands worse again). The price: the horizontal motion is 9/7 as fast, its peak
acceleration feed-forward about 1.6 times (on a 0.42 m step in 0.21 s). Elsewhere the
90% of HORIZONTAL_ARRIVAL stands: its slower horizontal motion costs less, and a
centimetre does not matter on open ground."""


def library_swing_reference(
    curve,
    leg_rhythm: LegRhythm,
    duration: float,
    s: float,
    arrival: float = HORIZONTAL_ARRIVAL,
):
    """A library curve (LCS; its nodes or a TwoSegmentBezier) placed in the WCS between
    the actual lift-off and touch-down points (paper eq. 10, with the body moving at the
    commanded velocity).

    The LCS curve plus the body's travel gives the WCS curve, at rest at both ends; the
    difference between where it ends and the planned touch-down is blended in with
    3 s^2 - 2 s^3, whose zero end slopes keep both ends at rest. The horizontal
    components run ahead, on s / ``arrival`` (done and at rest from then on): the foot
    comes down onto its foothold instead of sliding into it. ``arrival`` in (0, 1]."""
    if not 0.0 < arrival <= 1.0:
        raise ValueError(f"arrival = {arrival!r}: must be in (0, 1] (a share of the swing)")
    if not isinstance(curve, TwoSegmentBezier):
        curve = TwoSegmentBezier(curve, duration)
    # On Python floats: R is a rotation about z by the lift-off yaw, so only x and y mix;
    # a dozen numpy calls on 3-vectors cost more than this arithmetic (every swinging
    # leg, every tick).
    (_, _, plz), (_, _, vlz), (_, _, alz) = (v.tolist() for v in curve.evaluate(s * duration))
    s_z, s = s, min(s / arrival, 1.0)  # z's progress, and x and y's
    rate = 1.0 / arrival if s < 1.0 else 0.0  # ds/ds_z
    t = s * duration
    (plx, ply, _), (vlx, vly, _), (alx, aly, _) = (v.tolist() for v in curve.evaluate(t))
    (sx, sy, sz), (ex, ey, ez) = curve.start.tolist(), curve.end.tolist()
    c, sn = math.cos(leg_rhythm.lift_off_yaw), math.sin(leg_rhythm.lift_off_yaw)
    vbx, vby = (float(v) for v in leg_rhythm.lift_off_velocity)
    p0x, p0y, p0z = leg_rhythm.lift_off_position.tolist()
    tdx, tdy, tdz = leg_rhythm.touch_down_position.tolist()
    # The planned touch-down less where the body-carried curve would end.
    dx0, dy0 = ex - sx + vbx * duration, ey - sy + vby * duration
    dx = tdx - (p0x + c * dx0 - sn * dy0)
    dy = tdy - (p0y + sn * dx0 + c * dy0)
    dz = tdz - (p0z + ez - sz)
    blend, dblend, ddblend = 3 * s**2 - 2 * s**3, 6 * s - 6 * s**2, 6 - 12 * s
    blend_z, dblend_z, ddblend_z = 3 * s_z**2 - 2 * s_z**3, 6 * s_z - 6 * s_z**2, 6 - 12 * s_z
    rx, ry = plx - sx + vbx * t, ply - sy + vby * t
    position = np.array(
        (
            p0x + c * rx - sn * ry + blend * dx,
            p0y + sn * rx + c * ry + blend * dy,
            p0z + plz - sz + blend_z * dz,
        )
    )
    # The horizontal derivatives by the chain rule, d/dt = rate d/dt on x and y's clock.
    k = dblend / duration
    ux, uy = vlx + vbx, vly + vby
    velocity = np.array(
        (
            rate * (c * ux - sn * uy + k * dx),
            rate * (sn * ux + c * uy + k * dy),
            vlz + dblend_z / duration * dz,
        )
    )
    k = ddblend / duration**2
    acceleration = np.array(
        (
            rate**2 * (c * alx - sn * aly + k * dx),
            rate**2 * (sn * alx + c * aly + k * dy),
            alz + ddblend_z / duration**2 * dz,
        )
    )
    return position, velocity, acceleration


class SwingPlanner(TimedLeafSystem):
    """Foot references from the gait rhythm and a swing-curve family.

    A swinging leg follows its curve from its lift-off point to its planned touch-down
    point. ``optimized`` (module A): the swing library's curve for the leg, the commanded
    velocity at lift-off, the swing time and the duty, mapped from the LCS to the WCS
    (paper eq. 10, see library_swing_reference), its horizontal motion done by
    HORIZONTAL_ARRIVAL of the swing, or by PRECISE_HORIZONTAL_ARRIVAL for a swing the
    scheduler marked ``precise_landing`` (beside known forbidden ground); a swing outside
    the library falls back to the cycloid and raises its ``library_fallback`` flag. ``cycloid`` and
    ``polynomial``: the baseline families, defined in the WCS (smartgait.swing.baseline_curves). A
    stance leg's reference is its foothold, at rest. Legs in the robot's order.

    ::

                        +--------------+--> foot_reference (9 x legs)
        rhythm -------->| SwingPlanner |
                        +--------------+--> library_fallback (legs)
    """

    def __init__(self, leg_names, kind: str, step_height: float, library=None):
        super().__init__()
        self.set_name("swing_planner")
        known = (*SWING_FAMILIES, OPTIMIZED)
        if kind not in known:
            raise ValueError(f"swing trajectory {kind!r} is unknown (known: {', '.join(known)})")
        if kind == OPTIMIZED and library is None:
            raise ValueError("the optimized swing trajectory needs a swing library")
        self._legs = tuple(leg_names)
        self._kind = kind
        self._height = step_height
        self._library = library
        # Library curves by (leg, vx, vy, T_sw, duty): a swing's query is the same on
        # every tick, and the interpolation is the planner's largest cost.
        self._curves: dict[tuple, tuple] = {}
        self._rhythm = self.DeclareAbstractInputPort("rhythm", AbstractValue.Make(GaitRhythm()))
        self.DeclareVectorOutputPort(
            "foot_reference", BasicVector(FOOT_REFERENCE_SIZE * len(self._legs)), self._calc
        )
        self.DeclareVectorOutputPort(
            "library_fallback", BasicVector(len(self._legs)), self._calc_fallback
        )
        # Both outputs come from one evaluation of the curves per rhythm.
        self._references = self.DeclareCacheEntry(
            description="foot references and library fallback flags",
            value_producer=ValueProducer(
                allocate=lambda: AbstractValue.Make((None, None)), calc=self._calc_references
            ),
            prerequisites_of_calc={self._rhythm.ticket()},
        )

    def _swing(self, leg: str, leg_rhythm: LegRhythm, duty: float):
        """(p, v, a, fell back to the cycloid)."""
        if self._kind == OPTIMIZED:
            curve = self._library_curve(leg, leg_rhythm, duty)
            if curve is not None:
                return (
                    *library_swing_reference(
                        curve,
                        leg_rhythm,
                        leg_rhythm.swing_duration,
                        leg_rhythm.progress,
                        PRECISE_HORIZONTAL_ARRIVAL
                        if leg_rhythm.precise_landing
                        else HORIZONTAL_ARRIVAL,
                    ),
                    False,
                )
            kind = FALLBACK_FAMILY
        else:
            kind = self._kind
        p, v, a = swing_reference(
            kind,
            leg_rhythm.lift_off_position,
            leg_rhythm.touch_down_position,
            leg_rhythm.swing_duration,
            leg_rhythm.progress,
            self._height,
        )
        return p, v, a, self._kind == OPTIMIZED

    def _library_curve(self, leg: str, leg_rhythm: LegRhythm, duty: float):
        vx, vy = leg_rhythm.lift_off_velocity
        key = (leg, float(vx), float(vy), float(leg_rhythm.swing_duration), float(duty))
        if key not in self._curves:
            if len(self._curves) >= CURVE_CACHE_SIZE:
                self._curves.clear()
            nodes, _ = self._library.lookup(leg, vx, vy, leg_rhythm.swing_duration, duty)
            self._curves[key] = (
                None if nodes is None else TwoSegmentBezier(nodes, leg_rhythm.swing_duration)
            )
        return self._curves[key]

    def _calc_references(self, context, value) -> None:
        rhythm: GaitRhythm = self._rhythm.Eval(context)
        out = np.zeros(FOOT_REFERENCE_SIZE * len(self._legs))
        fallback = np.zeros(len(self._legs))
        for i, leg in enumerate(self._legs):
            leg_rhythm = rhythm.legs[leg]
            block = slice(FOOT_REFERENCE_SIZE * i, FOOT_REFERENCE_SIZE * (i + 1))
            if leg_rhythm.swinging:
                p, v, a, fell_back = self._swing(leg, leg_rhythm, rhythm.duty)
                out[block] = (*p, *v, *a)
                fallback[i] = float(fell_back)
            else:
                # At rest on its foothold: the velocity and acceleration stay 0.
                out[block.start : block.start + 3] = leg_rhythm.touch_down_position
        value.set_value((out, fallback))

    def _calc(self, context, output) -> None:
        output.SetFromVector(self._references.Eval(context)[0])

    def _calc_fallback(self, context, output) -> None:
        output.SetFromVector(self._references.Eval(context)[1])
