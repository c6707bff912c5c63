"""The body-state vector the estimator outputs and the controller reads."""

from __future__ import annotations

import dataclasses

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


@dataclasses.dataclass
class BodyState:
    position: np.ndarray
    rotation: RotationMatrix
    linear_velocity: np.ndarray
    angular_velocity: np.ndarray

    @staticmethod
    def from_vector(x: np.ndarray) -> BodyState:
        q = np.asarray(x[3:7], float)
        norm = np.linalg.norm(q)
        q = q / norm if norm > 0 else np.array([1.0, 0.0, 0.0, 0.0])
        return BodyState(
            position=np.asarray(x[0:3], float),
            rotation=RotationMatrix(Quaternion(q)),
            linear_velocity=np.asarray(x[7:10], float),
            angular_velocity=np.asarray(x[10:13], float),
        )

    def to_vector(self) -> np.ndarray:
        return np.concatenate(
            [
                self.position,
                self.rotation.ToQuaternion().wxyz(),
                self.linear_velocity,
                self.angular_velocity,
            ]
        )

    @property
    def yaw(self) -> float:
        return float(RollPitchYaw(self.rotation).yaw_angle())

    @staticmethod
    def from_plant_state(x: np.ndarray) -> BodyState:
        """From a floating-base plant state [qw qx qy qz x y z, joints; w, v, joints]."""
        nq = 7 + (len(x) - 13) // 2
        return BodyState.from_vector(
            np.concatenate([x[4:7], x[0:4], x[nq + 3 : nq + 6], x[nq : nq + 3]])
        )
