"""The hardware station: the real robot behind the sim station's ports, over ZeroMQ.

``MakeStation(scenario, hardware=True)`` returns a HardwareStation. The controller sees
the same port names as in simulation (the sim-only ground truth aside); inside, a
RobotStateReceiver reads the RobotLink's newest state and a JointCommandSender sends the
torques. The link's thread watches the state's age and sends damping on a fault, by
itself (smartgait.hardware.link).
"""

from __future__ import annotations

import time

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import (
    BasicVector,
    Diagram,
    DiagramBuilder,
    LeafSystem,
    ValueProducer,
)

from smartgait.hardware.link import LinkFault, LinkSnapshot, RobotLink
from smartgait.robot.description import RobotDescription
from smartgait.scenario import HardwareConfig, Scenario, validate_scenario
from smartgait.station.ports import STATION_STATUS_FIELDS, StationPorts


class RobotStateReceiver(LeafSystem):
    """The robot's newest state from the link, as the station's measured outputs.

    The outputs are read from the link when first evaluated at each time (a cache entry
    on the time), so a controller updating at time t uses the newest state there is, not
    one a tick old. The first evaluation waits for the first state (up to
    ``connect_timeout``; ConnectionError after). Every ``period`` an update compares the
    robot's clock with the diagram's: a controller that falls more than
    ``max_clock_lag`` behind is a fault (CLOCK_LAG).

    ::

                               +--------------------+--> joint_position_measured (n)
                               |                    |--> joint_velocity_measured (n)
                               |                    |--> joint_torque_measured (n)
        (link: robot state) -->| RobotStateReceiver |--> imu_orientation_measured (4)
                               |                    |--> imu_angular_velocity_measured (3)
                               |                    |--> imu_linear_acceleration_measured (3)
                               |                    |--> station_fault (1)
                               +--------------------+--> station_status
    """

    def __init__(self, link: RobotLink, num_joints: int, period: float, config: HardwareConfig):
        super().__init__()
        self.set_name("state_receiver")
        self._link = link
        self._config = config
        self._snapshot = self.DeclareCacheEntry(
            description="the link's newest state",
            value_producer=ValueProducer(
                allocate=lambda: AbstractValue.Make(None), calc=self._read
            ),
            prerequisites_of_calc={self.time_ticket()},
        )
        # [robot clock - diagram clock at the first tick, lag behind that since].
        self._clock = self.DeclareDiscreteState(np.array([np.nan, 0.0]))
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._check_clock)

        def vector_output(name, size, read):
            self.DeclareVectorOutputPort(
                name,
                BasicVector(size),
                lambda context, output: output.SetFromVector(read(self._state(context))),
                prerequisites_of_calc={self._snapshot.ticket()},
            )

        vector_output("joint_position_measured", num_joints, lambda s: s.q)
        vector_output("joint_velocity_measured", num_joints, lambda s: s.v)
        vector_output("joint_torque_measured", num_joints, lambda s: s.tau)
        vector_output("imu_orientation_measured", 4, lambda s: s.imu_orientation)
        vector_output("imu_angular_velocity_measured", 3, lambda s: s.imu_angular_velocity)
        vector_output("imu_linear_acceleration_measured", 3, lambda s: s.imu_linear_acceleration)
        self.DeclareVectorOutputPort("station_fault", BasicVector(1), self._calc_fault)
        self.DeclareVectorOutputPort(
            "station_status", BasicVector(len(STATION_STATUS_FIELDS)), self._calc_status
        )

    def _read(self, context, value) -> None:
        snapshot = self._link.snapshot()
        if snapshot.state is None:
            self._link.wait_for_first_state()
            snapshot = self._link.snapshot()
        value.set_value(snapshot)

    def _snapshot_of(self, context) -> LinkSnapshot:
        return self._snapshot.Eval(context)

    def _state(self, context):
        return self._snapshot_of(context).state

    def _check_clock(self, context, discrete_state) -> None:
        snapshot = self._snapshot_of(context)
        offset, _ = context.get_discrete_state(self._clock).get_value()
        now = context.get_time()
        if np.isnan(offset):
            offset = snapshot.robot_time - now
        lag = snapshot.robot_time - now - offset
        self._link.set_clock_lag_fault(lag > self._config.max_clock_lag)
        discrete_state.set_value(self._clock, np.array([offset, lag]))

    def _calc_fault(self, context, output) -> None:
        output.SetFromVector([float(self._snapshot_of(context).fault)])

    def _calc_status(self, context, output) -> None:
        snapshot = self._snapshot_of(context)
        lag = context.get_discrete_state(self._clock).get_value()[1]
        output.SetFromVector([snapshot.age, *snapshot.counters.as_list(), lag])


class JointCommandSender(LeafSystem):
    """Sends the commanded torques to the robot every ``period`` (a publish event).

    The link refuses a NaN or out-of-limit command, and any command while it is at
    fault, and sends the damping command instead.

    ::

                                      +--------------------+
        joint_torque_commanded (n) -->| JointCommandSender |--> (link: joint command)
                                      +--------------------+
    """

    def __init__(self, link: RobotLink, num_joints: int, period: float):
        super().__init__()
        self.set_name("command_sender")
        self._link = link
        self._torque = self.DeclareVectorInputPort("joint_torque_commanded", num_joints)
        self.DeclarePeriodicPublishEvent(period, 0.0, self._send)

    def _send(self, context) -> None:
        self._link.send_torque(self._torque.Eval(context), context.get_time())


class HardwareStation(Diagram):
    """The real robot (or smartgait-bridge) behind the station's ports.

    ::

                                    +-----------------+
                                    |                 |--> joint_position_measured
                                    |                 |--> joint_velocity_measured
                                    |                 |--> joint_torque_measured
        joint_torque_commanded ---->| HardwareStation |--> imu_orientation_measured
                                    |  (ZeroMQ link)  |--> imu_angular_velocity_measured
                                    |                 |--> imu_linear_acceleration_measured
                                    |                 |--> station_fault
                                    |                 |--> station_status
                                    +-----------------+

    Every name is prefixed with ``{robot}.``, as in MakeStation (StationPorts).

    A context manager: ``with MakeStation(scenario, hardware=True) as station:`` opens the
    link (sockets and the watchdog thread) and closes it after, sending a last damping
    command. Run it with ``run_realtime`` so the diagram keeps the robot's clock.
    """

    def __init__(self, scenario: Scenario):
        super().__init__()
        robot = RobotDescription.load(scenario.robot)
        validate_scenario(scenario, leg_names=robot.leg_names)
        self.robot = robot
        self.config = scenario.hardware
        period = 1.0 / scenario.controller.rate
        n = robot.num_joints
        self.link = RobotLink(scenario.hardware, n, robot.effort_limits, period, robot.joint_names)
        ports = StationPorts(robot.name)
        builder = DiagramBuilder()
        receiver = builder.AddSystem(RobotStateReceiver(self.link, n, period, scenario.hardware))
        sender = builder.AddSystem(JointCommandSender(self.link, n, period))
        builder.ExportInput(sender.get_input_port(), ports.joint_torque_commanded)
        for quantity in (
            "joint_position_measured",
            "joint_velocity_measured",
            "joint_torque_measured",
            "imu_orientation_measured",
            "imu_angular_velocity_measured",
            "imu_linear_acceleration_measured",
            "station_fault",
            "station_status",
        ):
            builder.ExportOutput(receiver.GetOutputPort(quantity), getattr(ports, quantity))
        builder.BuildInto(self)
        self.set_name("station")

    def __enter__(self) -> HardwareStation:
        self.link.start()
        return self

    def __exit__(self, *exc) -> None:
        self.link.close()


def run_realtime(simulator: Simulator, station: HardwareStation, duration: float) -> float:
    """Runs a diagram holding ``station`` on the robot's clock for ``duration`` seconds
    and returns the wall time. The first state is awaited before the clock starts, so
    the wait does not count as time the diagram must catch up on."""
    station.link.start()
    station.link.wait_for_first_state()
    simulator.set_target_realtime_rate(station.config.real_time_rate)
    start = time.perf_counter()
    simulator.Initialize()
    simulator.ResetStatistics()  # the pacing starts now, not before the connection
    simulator.AdvanceTo(duration)
    return time.perf_counter() - start


__all__ = ["HardwareStation", "JointCommandSender", "LinkFault", "RobotStateReceiver"]
