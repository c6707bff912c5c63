"""The orientation part of the IMU (the accelerometer and gyroscope are Drake's)."""

from __future__ import annotations

from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.multibody.tree import Frame
from pydrake.systems.framework import BasicVector, LeafSystem


class ImuOrientation(LeafSystem):
    """Orientation of the IMU frame in the world, as an attitude filter on the real
    IMU reports it: a unit quaternion [w, x, y, z] (WCS <- IMU frame).

    ::

                      +----------------+
        body_poses -->| ImuOrientation |--> orientation (4)
                      +----------------+
    """

    def __init__(self, imu_frame: Frame):
        super().__init__()
        self.set_name("imu_orientation")
        self._body_index = imu_frame.body().index()
        self._X_BS = imu_frame.GetFixedPoseInBodyFrame()
        self._poses = self.DeclareAbstractInputPort(
            "body_poses", AbstractValue.Make([RigidTransform()])
        )
        self.DeclareVectorOutputPort("orientation", BasicVector(4), self._calc)

    def _calc(self, context, output) -> None:
        X_WB = self._poses.Eval(context)[int(self._body_index)]
        output.SetFromVector((X_WB @ self._X_BS).rotation().ToQuaternion().wxyz())
