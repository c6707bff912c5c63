"""The orientation part of the simulated IMU (the accelerometer and gyroscope are Drake's).

The IMU reports its attitude as a unit quaternion [w, x, y, z] (WCS <- IMU frame), as
the attitude filter on the real IMU does. The IMU is fixed to the robot's floating body,
so its quaternion is the body's (in the plant's state) times the fixed mounting
quaternion q_BS, and a product by a fixed quaternion on the right is linear in the
left one: q_WS = q_WB * q_BS = M(q_BS) q_WB. A MatrixGain on the plant's state computes
it, and a SymbolicVectorSystem divides it by its norm (the discrete plant lets its
quaternion's norm drift, by about 1e-7 in 0.05 s of a fall; a real IMU reports a unit
quaternion): both in C++, with no Python call (the LeafSystem they replaced, reading
every body's pose, cost about as much per tick as a controller system).
"""

from __future__ import annotations

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import Frame
from pydrake.symbolic import MakeVectorVariable, sqrt
from pydrake.systems.framework import DiagramBuilder, OutputPort
from pydrake.systems.primitives import MatrixGain, SymbolicVectorSystem


def right_product_matrix(p_wxyz) -> np.ndarray:
    """M(p) with q * p = M(p) q for quaternions [w, x, y, z] (Hamilton product)."""
    w, x, y, z = p_wxyz
    return np.array(
        [
            [w, -x, -y, -z],
            [x, w, z, -y],
            [y, -z, w, x],
            [z, y, -x, w],
        ]
    )


def add_imu_orientation(
    builder: DiagramBuilder, plant: MultibodyPlant, imu_frame: Frame
) -> OutputPort:
    """Adds the IMU's orientation on ``imu_frame`` and returns its output port: the unit
    quaternion [w, x, y, z] of R_WS, of either sign (q and -q are the same rotation; the
    plant's quaternion may have w < 0, and every reader takes the rotation, not the sign).

    ::

                               +-----------------+    +-----------------------+
        plant.state (nq+nv) -->| imu_orientation |--->| imu_orientation_unit  |--> (4)
                               |  (MatrixGain)   |    | (SymbolicVectorSystem)|
                               +-----------------+    +-----------------------+

    Raises ValueError if the frame's body is not a floating body with a quaternion (a
    plant built with other floating joints would need another model)."""
    body = imu_frame.body()
    if not body.is_floating_base_body() or not body.has_quaternion_dofs():
        raise ValueError(
            f"imu_orientation: the IMU frame {imu_frame.name()!r} is on body "
            f"{body.name()!r}, which is not a floating body with a quaternion"
        )
    start = body.floating_positions_start()
    q_BS = imu_frame.GetFixedPoseInBodyFrame().rotation().ToQuaternion().wxyz()
    selector = np.zeros((4, plant.num_multibody_states()))
    selector[:, start : start + 4] = right_product_matrix(q_BS)
    gain = builder.AddNamedSystem("imu_orientation", MatrixGain(selector))
    builder.Connect(plant.get_state_output_port(), gain.get_input_port())
    q = MakeVectorVariable(4, "q")
    norm = sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    unit = builder.AddNamedSystem(
        "imu_orientation_unit",
        SymbolicVectorSystem(input=q, output=[q[i] / norm for i in range(4)]),
    )
    builder.Connect(gain.get_output_port(), unit.get_input_port())
    return unit.get_output_port()
