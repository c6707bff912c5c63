"""Every leg's kinematics in one vectorized pass: the controller's per-tick hot path.

LegKinematics works on one leg; the estimator needs all six every 2 ms, and
six passes of small NumPy expressions cost more than the arithmetic itself (each NumPy
call on a scalar is about a microsecond). Here the same formulas act on (legs,) arrays;
tests check them against LegKinematics.
"""

from __future__ import annotations

import numpy as np

from smartgait.robot.description import RobotDescription


class AllLegsKinematics:
    """Forward kinematics, Jacobians and rolling-point velocities of all legs at once.

    Joint vectors are the description's 18-vectors (legs in ``robot.leg_names`` order,
    hip/thigh/shank each); positions are (legs, 3) arrays, in the BCS where named so.
    """

    def __init__(self, robot: RobotDescription):
        legs = [robot.legs[leg] for leg in robot.leg_names]
        self.leg_names = tuple(robot.leg_names)
        self.l1 = np.array([leg.thigh_length for leg in legs])
        self.l2 = np.array([leg.shank_length for leg in legs])
        self.d = np.array([leg.lateral_offset for leg in legs])
        self.hips = np.array([robot.hip_positions[leg] for leg in robot.leg_names])

    def _angles(self, q: np.ndarray):
        q = np.asarray(q, float).reshape(-1, 3)
        q1, q2, q23 = q[:, 0], q[:, 1], q[:, 1] + q[:, 2]
        return np.sin(q1), np.cos(q1), np.sin(q2), np.cos(q2), np.sin(q23), np.cos(q23)

    def feet_lcs(self, q: np.ndarray) -> np.ndarray:
        """Foot centres in each leg's LCS (BCS axes at the hip), (legs, 3)."""
        s1, c1, s2, c2, s23, c23 = self._angles(q)
        xs = -self.l1 * s2 - self.l2 * s23
        zs = -self.l1 * c2 - self.l2 * c23
        return np.stack([xs, c1 * self.d - s1 * zs, s1 * self.d + c1 * zs], axis=1)

    def feet_bcs(self, q: np.ndarray) -> np.ndarray:
        """Foot centres in the BCS, (legs, 3)."""
        return self.hips + self.feet_lcs(q)

    def jacobians(self, q: np.ndarray) -> np.ndarray:
        """d(foot in LCS)/d(leg joints), (legs, 3, 3)."""
        s1, c1, s2, c2, s23, c23 = self._angles(q)
        zs = -self.l1 * c2 - self.l2 * c23
        dxs2, dxs3 = -self.l1 * c2 - self.l2 * c23, -self.l2 * c23
        dzs2, dzs3 = self.l1 * s2 + self.l2 * s23, self.l2 * s23
        J = np.zeros((len(self.l1), 3, 3))
        J[:, 0, 1], J[:, 0, 2] = dxs2, dxs3
        J[:, 1, 0], J[:, 1, 1], J[:, 1, 2] = -s1 * self.d - c1 * zs, -s1 * dzs2, -s1 * dzs3
        J[:, 2, 0], J[:, 2, 1], J[:, 2, 2] = c1 * self.d - s1 * zs, c1 * dzs2, c1 * dzs3
        return J

    def feet_and_rolling_velocities(
        self, q: np.ndarray, qdot: np.ndarray, offset_bcs: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """(feet_bcs(q), the velocity relative to the body (BCS axes) of each shank's
        material point at ``offset_bcs`` (3,) from its foot centre: LegKinematics'
        rolling_point_velocity for every leg), with one set of sines and cosines and the
        Jacobian-velocity products written out (the estimator's pass, every tick)."""
        q = np.asarray(q, float)
        qd = np.asarray(qdot, float)
        s1, c1, s2, c2, s23, c23 = self._angles(q)
        l1, l2, d = self.l1, self.l2, self.d
        qd1, qd2, qd3 = qd[0::3], qd[1::3], qd[2::3]
        xs = -l1 * s2 - l2 * s23
        zs = -l1 * c2 - l2 * c23
        feet = np.empty((len(l1), 3))
        feet[:, 0] = xs
        feet[:, 1] = c1 * d - s1 * zs
        feet[:, 2] = s1 * d + c1 * zs
        feet += self.hips
        pitch = qd2 + qd3
        dxs = zs * qd2 - l2 * c23 * qd3  # d xs/dt (d xs/d q2 = zs)
        dzs = -xs * qd2 + l2 * s23 * qd3  # d zs/dt (d zs/d q2 = -xs)
        # The foot in the LCS is rotated by the hip angle: y = c1 d - s1 zs, z = s1 d + c1 zs.
        velocity = np.empty((len(l1), 3))
        velocity[:, 0] = dxs
        velocity[:, 1] = -(s1 * d + c1 * zs) * qd1 - s1 * dzs
        velocity[:, 2] = (c1 * d - s1 * zs) * qd1 + c1 * dzs
        # Plus the shank's rotation (qd1 about x; the thigh and knee pitch about the
        # hip-rotated y axis) carrying the offset point.
        wx, wy, wz = qd1, c1 * pitch, s1 * pitch
        ox, oy, oz = float(offset_bcs[0]), float(offset_bcs[1]), float(offset_bcs[2])
        velocity[:, 0] += wy * oz - wz * oy
        velocity[:, 1] += wz * ox - wx * oz
        velocity[:, 2] += wx * oy - wy * ox
        return feet, velocity
