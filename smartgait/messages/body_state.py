"""The body-state vector the estimator outputs and the controller reads."""

from __future__ import annotations

import math

import numpy as np
from pydrake.common.eigen_geometry import Quaternion
from pydrake.math import RollPitchYaw, RotationMatrix

BODY_STATE_SIZE = 13
"""[position (3, WCS), orientation quaternion wxyz (4), linear velocity (3, WCS),
angular velocity (3, WCS)]"""
POSITION = slice(0, 3)
ORIENTATION = slice(3, 7)
LINEAR_VELOCITY = slice(7, 10)
ANGULAR_VELOCITY = slice(10, 13)
"""The body-state vector's parts, for logs of it (rows of samples): ``log[:, POSITION]``."""


class BodyState:
    """The body's pose and twist (WCS): ``position``, ``rotation`` (a RotationMatrix),
    ``linear_velocity``, ``angular_velocity``.

    Read from the 13-vector every tick by several systems, so :meth:`from_vector` keeps
    the quaternion and builds the RotationMatrix only when one is asked for (``yaw``
    comes straight from the quaternion).
    """

    def __init__(self, position, rotation: RotationMatrix, linear_velocity, angular_velocity):
        self.position = np.asarray(position, float)
        self._rotation = rotation
        self._wxyz = None
        self.linear_velocity = np.asarray(linear_velocity, float)
        self.angular_velocity = np.asarray(angular_velocity, float)

    @staticmethod
    def from_vector(x: np.ndarray) -> BodyState:
        w, qx, qy, qz = (float(v) for v in x[3:7])
        norm = math.sqrt(w * w + qx * qx + qy * qy + qz * qz)
        if norm > 0 and math.isfinite(norm):
            wxyz = (w / norm, qx / norm, qy / norm, qz / norm)
        else:
            wxyz = (1.0, 0.0, 0.0, 0.0)
        state = BodyState.__new__(BodyState)
        state.position = np.array(x[0:3], float)
        state._rotation = None
        state._wxyz = wxyz
        state.linear_velocity = np.array(x[7:10], float)
        state.angular_velocity = np.array(x[10:13], float)
        return state

    @property
    def rotation(self) -> RotationMatrix:
        if self._rotation is None:
            self._rotation = RotationMatrix(Quaternion(np.array(self._wxyz)))
        return self._rotation

    @property
    def wxyz(self) -> np.ndarray:
        """The orientation as a unit quaternion [w, x, y, z]."""
        if self._wxyz is None:
            return self.rotation.ToQuaternion().wxyz()
        return np.array(self._wxyz)

    def to_vector(self) -> np.ndarray:
        return np.concatenate(
            [self.position, self.wxyz, self.linear_velocity, self.angular_velocity]
        )

    @property
    def yaw(self) -> float:
        if self._wxyz is None:
            return float(RollPitchYaw(self.rotation).yaw_angle())
        w, x, y, z = self._wxyz
        return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))

    @staticmethod
    def from_plant_state(x: np.ndarray) -> BodyState:
        """From a floating-base plant state [qw qx qy qz x y z, joints; w, v, joints]."""
        nq = 7 + (len(x) - 13) // 2
        return BodyState.from_vector(
            np.concatenate([x[4:7], x[0:4], x[nq + 3 : nq + 6], x[nq : nq + 3]])
        )
