"""Swing-foot curve families: the paper's geometric baselines.

Each family maps swing progress s = t / T_sw in [0, 1] to a foot position between the
lift-off point p0 and the touch-down point p1, with a bump of ``height`` on top. Both start
and end at rest in the WCS, which is the stance motion they join: a stance foot stands
still on the ground (in the LCS it moves at -v, the paper's eq. 9 end velocity).

- ``cycloid``: horizontal s - sin(2 pi s)/(2 pi), vertical bump h (1 - cos 2 pi s)/2.
- ``polynomial``: horizontal 3 s^2 - 2 s^3, vertical a symmetric cubic rising to h at
  mid-swing with zero slope there and at both ends.

Module A's optimized two-segment Bezier curves plug in beside these.
"""

from __future__ import annotations

import numpy as np

TWO_PI = 2.0 * np.pi


def _cycloid(s: float, height: float):
    c = s - np.sin(TWO_PI * s) / TWO_PI
    dc = 1.0 - np.cos(TWO_PI * s)
    ddc = TWO_PI * np.sin(TWO_PI * s)
    b = 0.5 * height * (1.0 - np.cos(TWO_PI * s))
    db = 0.5 * height * TWO_PI * np.sin(TWO_PI * s)
    ddb = 0.5 * height * TWO_PI**2 * np.cos(TWO_PI * s)
    return c, dc, ddc, b, db, ddb


def _polynomial(s: float, height: float):
    c = 3 * s**2 - 2 * s**3
    dc = 6 * s - 6 * s**2
    ddc = 6 - 12 * s
    if s < 0.5:
        u, du = 2 * s, 2.0
    else:
        u, du = 2 * (1 - s), -2.0
    b = height * (3 * u**2 - 2 * u**3)
    db = height * (6 * u - 6 * u**2) * du
    ddb = height * (6 - 12 * u) * du * du
    return c, dc, ddc, b, db, ddb


SWING_FAMILIES = {"cycloid": _cycloid, "polynomial": _polynomial}


def swing_reference(
    kind: str, p0: np.ndarray, p1: np.ndarray, duration: float, s: float, height: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Position, velocity and acceleration (WCS) of a swinging foot at progress s."""
    try:
        family = SWING_FAMILIES[kind]
    except KeyError:
        raise ValueError(
            f"swing trajectory {kind!r} is unknown (known: {', '.join(SWING_FAMILIES)})"
        ) from None
    s = min(max(float(s), 0.0), 1.0)
    c, dc, ddc, b, db, ddb = family(s, height)
    delta = np.asarray(p1, float) - np.asarray(p0, float)
    up = np.array([0.0, 0.0, 1.0])
    position = p0 + delta * c + up * b
    velocity = (delta * dc + up * db) / duration
    acceleration = (delta * ddc + up * ddb) / duration**2
    return position, velocity, acceleration
