"""Names of the station's exported ports, shared by the sim and hardware stations.

Port names follow ``{robot}.{quantity}``, with ``_measured`` for what the robot reports
and ``_commanded`` for what it is told. The controller connects to these names only.
"""

from __future__ import annotations

import dataclasses

from pydrake.common.containers import namedview

STATION_STATUS_FIELDS = (
    "state_age",
    "states_received",
    "states_malformed",
    "states_missed",
    "commands_sent",
    "commands_rejected",
    "damping_sent",
    "fault_onsets",
    "robot_restarts",
    "deadline_misses",
    "clock_lag",
)
"""The entries of the ``station_status`` output, in order (all zero in simulation):
the newest state's age [s], counts of states received, rejected as malformed and missed
(sequence gaps), of commands sent and rejected (NaN, beyond a limit), of damping commands
sent, of faults begun, of robot restarts (its sequence began again) and of deadline misses
(commands sent more than a control period after the state they answer was read), and
how far the controller's clock is behind the robot's [s]."""

MEASURED_QUANTITIES = (
    "joint_position_measured",
    "joint_velocity_measured",
    "joint_torque_measured",
    "imu_orientation_measured",
    "imu_angular_velocity_measured",
    "imu_linear_acceleration_measured",
)
"""What the robot measures, as StationPorts attributes (the port names less the robot's
prefix), in the order of the state message."""


def measured_sizes(num_joints: int) -> dict[str, int]:
    """Each of MEASURED_QUANTITIES -> its vector's size."""
    return dict(zip(MEASURED_QUANTITIES, (num_joints,) * 3 + (4, 3, 3), strict=True))


StationStatus = namedview("StationStatus", STATION_STATUS_FIELDS)
"""The ``station_status`` vector by name: ``StationStatus(x).clock_lag``."""


@dataclasses.dataclass(frozen=True)
class StationPorts:
    """The port names of a station for the robot called ``robot``.

    Attributes (all port names):
        joint_torque_commanded: input, joint torques [N m] in the description's joint order
            (the feed-forward, when a PD command comes with it).
        joint_pd_commanded: input (optional), a PD law for the drives to close at their own
            rate (no link delay): [q_desired (n) rad, qdot_desired (n) rad/s, kp (n)
            N m/rad, kd (n) N m s/rad] (smartgait.station.drives); unconnected, or all
            gains zero, the drives apply the torque alone.
        joint_position_measured: output, joint angles [rad].
        joint_velocity_measured: output, joint speeds [rad/s].
        joint_torque_measured: output, joint torques the drivers applied (after their
            saturation at the peak torque) [N m].
        imu_orientation_measured: output, IMU frame orientation in the WCS, quaternion
            [w, x, y, z].
        imu_angular_velocity_measured: output, gyroscope, IMU frame [rad/s].
        imu_linear_acceleration_measured: output, accelerometer (proper acceleration,
            so +g up at rest), IMU frame [m/s^2].
        state_ground_truth: sim only. The robot's full plant state [q; v]: body
            quaternion wxyz and position (WCS), 18 joint angles, body angular and
            linear velocity (WCS), 18 joint speeds. For tests and plots, never the
            controller.
        station_fault: output (1), the link's fault code (smartgait.hardware.link
            LinkFault), 0 when healthy; always 0 in simulation.
        station_status: output, the link's figures (STATION_STATUS_FIELDS).
        foot_forces_ground_truth: sim only. The contact force on each foot (WCS, 3 per
            leg), for slip and gait checks.
    """

    robot: str

    def _name(self, quantity: str) -> str:
        return f"{self.robot}.{quantity}"

    @property
    def joint_torque_commanded(self) -> str:
        return self._name("joint_torque_commanded")

    @property
    def joint_pd_commanded(self) -> str:
        return self._name("joint_pd_commanded")

    @property
    def joint_position_measured(self) -> str:
        return self._name("joint_position_measured")

    @property
    def joint_velocity_measured(self) -> str:
        return self._name("joint_velocity_measured")

    @property
    def joint_torque_measured(self) -> str:
        return self._name("joint_torque_measured")

    @property
    def imu_orientation_measured(self) -> str:
        return self._name("imu_orientation_measured")

    @property
    def imu_angular_velocity_measured(self) -> str:
        return self._name("imu_angular_velocity_measured")

    @property
    def imu_linear_acceleration_measured(self) -> str:
        return self._name("imu_linear_acceleration_measured")

    @property
    def station_fault(self) -> str:
        return self._name("station_fault")

    @property
    def station_status(self) -> str:
        return self._name("station_status")

    @property
    def state_ground_truth(self) -> str:
        return self._name("state_ground_truth")

    @property
    def foot_forces_ground_truth(self) -> str:
        return self._name("foot_forces_ground_truth")

    def robot_ports(self) -> set[str]:
        """The ports every station has (sim and hardware)."""
        return {
            self.joint_torque_commanded,
            self.joint_pd_commanded,
            self.joint_position_measured,
            self.joint_velocity_measured,
            self.joint_torque_measured,
            self.imu_orientation_measured,
            self.imu_angular_velocity_measured,
            self.imu_linear_acceleration_measured,
            self.station_fault,
            self.station_status,
        }

    def sim_only_ports(self) -> set[str]:
        return {self.state_ground_truth, self.foot_forces_ground_truth}
