"""Small geometry written once, for the controller's hot path (3-vectors as numpy arrays).

numpy's general routines (``np.cross``, ``np.linalg.norm``) cost microseconds of argument
handling on a 3-vector; these do the arithmetic and nothing else.
"""

from __future__ import annotations

import math

import numpy as np

STANDARD_GRAVITY = 9.81
"""[m/s^2] The gravity the controller and the metrics assume (the plant's default)."""
GRAVITY = np.array([0.0, 0.0, -STANDARD_GRAVITY])
"""Gravity in the WCS [m/s^2]."""


def cross3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b for two 3-vectors."""
    return np.array(
        [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
    )


def heading_to_world(yaw: float, x: float, y: float) -> tuple[float, float]:
    """A horizontal vector (x, y) in the heading frame, in WCS axes."""
    c, s = math.cos(yaw), math.sin(yaw)
    return c * x - s * y, s * x + c * y


def world_to_heading(yaw: float, x: float, y: float) -> tuple[float, float]:
    """A horizontal vector (x, y) in WCS axes, in the heading frame."""
    c, s = math.cos(yaw), math.sin(yaw)
    return c * x + s * y, -s * x + c * y


def finite_or_zero(v: np.ndarray) -> np.ndarray:
    """``v`` itself when every entry is finite (the usual case, checked fast), else a copy
    with NaN as 0 and infinities as the largest finite floats (``np.nan_to_num``)."""
    return v if np.isfinite(v).all() else np.nan_to_num(v)


def orientation_error(rpy_desired, quaternion_wxyz) -> tuple[float, float, float]:
    """The rotation vector (axis x angle, angle in [0, pi]) of R_desired R^T, WCS: the
    rotation that takes the orientation ``quaternion_wxyz`` (unit, body to world) to the
    one of the roll-pitch-yaw angles ``rpy_desired`` (Drake's RollPitchYaw: R = Rz Ry Rx).

    In quaternions, without building the rotation matrices (a third of the time); pass
    Python floats (``array.tolist()``): numpy scalars would make every product slow."""
    roll, pitch, yaw = rpy_desired
    cr, sr = math.cos(0.5 * roll), math.sin(0.5 * roll)
    cp, sp = math.cos(0.5 * pitch), math.sin(0.5 * pitch)
    cy, sy = math.cos(0.5 * yaw), math.sin(0.5 * yaw)
    dw = cr * cp * cy + sr * sp * sy
    dx = sr * cp * cy - cr * sp * sy
    dy = cr * sp * cy + sr * cp * sy
    dz = cr * cp * sy - sr * sp * cy
    w, x, y, z = quaternion_wxyz
    # e = desired * conjugate(actual)
    ew = dw * w + dx * x + dy * y + dz * z
    ex = -dw * x + dx * w - dy * z + dz * y
    ey = -dw * y + dx * z + dy * w - dz * x
    ez = -dw * z - dx * y + dy * x + dz * w
    if ew < 0.0:  # the same rotation, the shorter way round
        ew, ex, ey, ez = -ew, -ex, -ey, -ez
    s = math.sqrt(ex * ex + ey * ey + ez * ez)
    # angle / sin(angle / 2), continuous at 0 (where it tends to 2)
    k = 2.0 * math.atan2(s, ew) / s if s > 1e-12 else 2.0
    return k * ex, k * ey, k * ez
