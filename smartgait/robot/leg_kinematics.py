"""Closed-form kinematics of one hip-thigh-shank leg in its Leg Coordinate System (LCS).

The LCS has the BCS axes and its origin at the hip (abduction) joint. The leg is
``hip (about x) -> lateral offset d -> thigh (about y) -> L1 -> shank (about y) -> L2 ->
foot``; at zero angles it hangs straight down. With the sagittal-plane coordinates

    x_s = -L1 sin(q2) - L2 sin(q2 + q3),    z_s = -L1 cos(q2) - L2 cos(q2 + q3),

the foot in the LCS is ``Rx(q1) @ [x_s, d, z_s]`` with ``d`` signed (+ for a left leg).
A positive shank angle puts the knee ahead of the hip-foot line; that is the branch the
inverse kinematics returns. Every function is written with numpy ufuncs, so it accepts
float arrays and pydrake AutoDiffXd arrays alike (gradients for the optimizers).
"""

from __future__ import annotations

import dataclasses
import functools
import math

import numpy as np

from smartgait.geometry import cross3


def _clamp(x, lower: float, upper: float):
    """x limited to [lower, upper], keeping its scalar type (a clamped AutoDiffXd has
    zero derivatives)."""
    value = x.value() if hasattr(x, "value") else x
    if value < lower:
        return 0.0 * x + lower
    if value > upper:
        return 0.0 * x + upper
    return x


class WorkspaceError(ValueError):
    """A foot position the leg cannot reach; the message names the point and the limit."""


@dataclasses.dataclass(frozen=True)
class LegKinematics:
    """Geometry of one leg, read from the model (see RobotDescription).

    Attributes:
        name: leg name, e.g. "BR".
        lateral_offset: signed distance from the hip axis to the thigh joint along y [m].
        thigh_length: thigh joint to knee [m].
        shank_length: knee to foot centre [m].
        lower: lower joint limits (hip, thigh, shank) [rad].
        upper: upper joint limits [rad].
    """

    name: str
    lateral_offset: float
    thigh_length: float
    shank_length: float
    lower: np.ndarray
    upper: np.ndarray

    @property
    def reach_max(self) -> float:
        """Largest thigh-joint-to-foot distance (knee straight)."""
        return self.thigh_length + self.shank_length

    @functools.cached_property
    def reach_min(self) -> float:
        """Smallest thigh-joint-to-foot distance the shank limit allows."""
        l1, l2 = self.thigh_length, self.shank_length
        c = np.cos(min(self.upper[2], np.pi))
        return float(np.sqrt(l1**2 + l2**2 + 2 * l1 * l2 * c))

    def forward(self, q):
        """Foot position in the LCS for joint angles q = (hip, thigh, shank)."""
        q1, q2, q3 = q[0], q[1], q[2]
        l1, l2, d = self.thigh_length, self.shank_length, self.lateral_offset
        xs = -l1 * np.sin(q2) - l2 * np.sin(q2 + q3)
        zs = -l1 * np.cos(q2) - l2 * np.cos(q2 + q3)
        c1, s1 = np.cos(q1), np.sin(q1)
        return np.array([xs, c1 * d - s1 * zs, s1 * d + c1 * zs])

    def jacobian(self, q):
        """d(foot position in LCS)/dq, 3x3."""
        q1, q2, q3 = q[0], q[1], q[2]
        l1, l2, d = self.thigh_length, self.shank_length, self.lateral_offset
        s2, c2 = np.sin(q2), np.cos(q2)
        s23, c23 = np.sin(q2 + q3), np.cos(q2 + q3)
        zs = -l1 * c2 - l2 * c23
        dxs = np.array([-l1 * c2 - l2 * c23, -l2 * c23])  # d xs / d(q2, q3)
        dzs = np.array([l1 * s2 + l2 * s23, l2 * s23])  # d zs / d(q2, q3)
        c1, s1 = np.cos(q1), np.sin(q1)
        zero = 0.0 * q1
        return np.array(
            [
                [zero, dxs[0], dxs[1]],
                [-s1 * d - c1 * zs, -s1 * dzs[0], -s1 * dzs[1]],
                [c1 * d - s1 * zs, c1 * dzs[0], c1 * dzs[1]],
            ]
        )

    def shank_angular_velocity(self, q, qdot) -> np.ndarray:
        """Angular velocity of the shank relative to the body, LCS axes."""
        c1, s1 = np.cos(q[0]), np.sin(q[0])
        pitch = qdot[1] + qdot[2]
        return np.array([qdot[0], c1 * pitch, s1 * pitch])

    def rolling_point_velocity(self, q, qdot, offset) -> np.ndarray:
        """Velocity relative to the body (LCS axes) of the shank's material point at
        ``offset`` from the foot centre (e.g. down to the ground contact, -r z_world in
        LCS axes). A rolling foot's contact point has zero world velocity, its centre not."""
        return self.jacobian(q) @ qdot + cross3(self.shank_angular_velocity(q, qdot), offset)

    def inverse(self, p, check_limits: bool = True) -> np.ndarray:
        """Joint angles (knee-forward branch) that put the foot at LCS point p.

        Raises:
            WorkspaceError: p is out of reach, or (with check_limits) the angles leave the
                joint limits. The message names the point, the distance and the limit.
        """
        px, py, pz = (float(v) for v in p)
        solution = self._inverse_scalars(px, py, pz)
        d, l1, l2 = self.lateral_offset, self.thigh_length, self.shank_length
        if solution is None:
            r_yz = math.sqrt(py * py + pz * pz)
            if r_yz < abs(d):
                raise WorkspaceError(
                    f"leg {self.name}: foot {np.round(p, 4).tolist()} is {r_yz:.4f} m "
                    f"from the hip axis, inside the lateral offset {abs(d):.4f} m"
                )
            reach = math.hypot(px, math.sqrt(r_yz * r_yz - d * d))
            raise WorkspaceError(
                f"leg {self.name}: foot {np.round(p, 4).tolist()} is {reach:.4f} m from the "
                f"thigh joint; the leg reaches [{abs(l1 - l2):.4f}, {self.reach_max:.4f}] m"
            )
        q = np.array(solution[:3])
        if check_limits:
            self.check_joint_limits(q, p)
        return q

    def _inverse_scalars(self, px: float, py: float, pz: float):
        """(q1, q2, q3, reach) for the LCS point, or None out of reach: on Python floats
        (math, not numpy: the scheduler checks footholds with it for every swinging leg
        every tick, and a numpy function on a scalar costs a microsecond)."""
        d = self.lateral_offset
        l1, l2 = self.thigh_length, self.shank_length
        r_yz_sq = py * py + pz * pz
        if r_yz_sq < d * d:
            return None
        zs = -math.sqrt(r_yz_sq - d * d)
        q1 = math.atan2(pz, py) - math.atan2(zs, d)
        q1 = (q1 + math.pi) % (2 * math.pi) - math.pi
        reach = math.hypot(px, zs)
        if reach > self.reach_max + 1e-12 or reach < abs(l1 - l2) - 1e-12:
            return None
        c3 = min(max((reach**2 - l1**2 - l2**2) / (2 * l1 * l2), -1.0), 1.0)
        q3 = math.acos(c3)
        alpha = math.atan2(-px, -zs)
        q2 = alpha - math.atan2(l2 * math.sin(q3), l1 + l2 * math.cos(q3))
        return q1, q2, q3, reach

    @functools.cached_property
    def _limits(self) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """(lower, upper) joint limits as Python floats, for the scalar checks."""
        return tuple(float(v) for v in self.lower), tuple(float(v) for v in self.upper)

    def inverse_any(self, p):
        """The knee-forward inverse kinematics for any scalar type (float or AutoDiffXd),
        without reach or limit checks: for optimizers that keep p in the workspace by
        constraints of their own (use ``inverse`` everywhere else). Out of reach, the
        square root and arccosine arguments are clamped, so a solver exploring outside
        the workspace gets finite values (with zero slope there), never NaN."""
        from pydrake.math import acos, atan2, cos, sin, sqrt

        px, py, pz = p[0], p[1], p[2]
        d, l1, l2 = self.lateral_offset, self.thigh_length, self.shank_length
        zs = -sqrt(_clamp(py * py + pz * pz - d * d, 1e-12, np.inf))
        q1 = atan2(pz, py) - atan2(zs, 0.0 * zs + d)
        reach_sq = px * px + zs * zs
        q3 = acos(_clamp((reach_sq - l1 * l1 - l2 * l2) / (2.0 * l1 * l2), -1 + 1e-9, 1 - 1e-9))
        q2 = atan2(-px, -zs) - atan2(l2 * sin(q3), l1 + l2 * cos(q3))
        return np.array([q1, q2, q3])

    def check_joint_limits(self, q, p=None, tolerance: float = 1e-9) -> None:
        """Raises WorkspaceError naming the joint, the angle and its limits."""
        for i, joint in enumerate(("hip", "thigh", "shank")):
            if not float(self.lower[i]) - tolerance <= q[i] <= float(self.upper[i]) + tolerance:
                where = f" for foot {np.round(p, 4).tolist()}" if p is not None else ""
                raise WorkspaceError(
                    f"leg {self.name}: {self.name}_{joint} = {q[i]:.4f} rad{where} is outside "
                    f"its limits [{self.lower[i]:.4f}, {self.upper[i]:.4f}]"
                )

    def in_workspace(self, p, margin: float = 0.0) -> bool:
        """True if p is reachable within the joint limits, with ``margin`` [m] to spare
        (margin 0: the limits with inverse's tolerance of 1e-9 rad)."""
        px, py, pz = (float(v) for v in p)
        solution = self._inverse_scalars(px, py, pz)
        if solution is None:
            return False
        *q, reach = solution
        lower, upper = self._limits
        if margin <= 0:
            return all(lower[i] - 1e-9 <= q[i] <= upper[i] + 1e-9 for i in range(3))
        return self.reach_min + margin <= reach <= self.reach_max - margin and all(
            lower[i] <= q[i] <= upper[i] for i in range(3)
        )
