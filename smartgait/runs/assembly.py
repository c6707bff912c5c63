"""Assembling a run's diagram: a station, the controller it drives, and the loggers.

One set of functions for every job (walk, stand, the bridge, the benchmarks) and both
stations::

    builder = DiagramBuilder()
    station = builder.AddNamedSystem("station", MakeStation(scenario))
    controller, logs = add_walking_controller(builder, station, robot, scenario)

The controller only ever sees the station's port names (StationPorts), so the simulated
and the hardware station take the same controller and the same wiring.
"""

from __future__ import annotations

import dataclasses

from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput

from smartgait.control.controller import MakeController
from smartgait.control.standup import StandUpController
from smartgait.messages import StationPorts
from smartgait.metrics import RunLoggers
from smartgait.robot.description import RobotDescription
from smartgait.scenario import Scenario
from smartgait.station import MakeStation

LOG_PERIOD = 0.002
"""Sampling period of every run's loggers [s] (the control period at 500 Hz)."""

CONTROLLER_LOGS = (
    "command",
    "body_state_estimate",
    "rhythm_vector",
    "wbc_status",
    "foot_force_estimate",
    "library_fallback",
    "standup_status",
    "supervisor_status",
)
"""The walking controller's outputs every walk logs."""

OPTIONAL_CONTROLLER_LOGS = ("adaptor_status",)
"""Outputs a walk logs when its controller has them (the Gait Adaptor's, gait.mode
!Adaptive)."""

HARDWARE_STATION_LOGS = ("station_fault", "station_status")
"""The hardware station's outputs a run on the robot logs (its link's health)."""


@dataclasses.dataclass
class RunDiagram:
    """A built run: the diagram, its parts, and its loggers.

    Attributes:
        diagram: station + controller + loggers.
        station: the station subsystem (sim: the plant inside; hardware: the link).
        controller: the walking controller Diagram or the StandUpController.
        robot: the robot's description.
        loggers: output name -> VectorLogSink on the controller's or station's outputs.
        ground_truth: the sim station's ground-truth loggers (None on hardware).
        hardware: the station is the robot over the link (runs on its clock).
    """

    diagram: Diagram
    station: object
    controller: object
    robot: RobotDescription
    loggers: dict
    ground_truth: RunLoggers | None
    hardware: bool


def connect_station_to_controller(builder: DiagramBuilder, station, controller, ports) -> None:
    """Every controller input from the station output of the same name, and the joint
    commands (torque, PD) back: the same wiring for the sim and the hardware station."""
    for i in range(controller.num_input_ports()):
        name = controller.get_input_port(i).get_name()
        builder.Connect(station.GetOutputPort(name), controller.GetInputPort(name))
    for name in (ports.joint_torque_commanded, ports.joint_pd_commanded):
        builder.Connect(controller.GetOutputPort(name), station.GetInputPort(name))


def add_walking_controller(
    builder: DiagramBuilder, station, robot: RobotDescription, scenario: Scenario
):
    """The scenario's walking controller, wired to ``station``, with loggers on its
    CONTROLLER_LOGS outputs: (controller, loggers by output name)."""
    ports = StationPorts(robot.name)
    controller = builder.AddNamedSystem("controller", MakeController(robot, scenario))
    connect_station_to_controller(builder, station, controller, ports)
    names = CONTROLLER_LOGS + tuple(
        name for name in OPTIONAL_CONTROLLER_LOGS if controller.HasOutputPort(name)
    )
    loggers = {
        name: LogVectorOutput(controller.GetOutputPort(name), builder, LOG_PERIOD) for name in names
    }
    return controller, loggers


STANDUP_MEASUREMENTS = {
    "joint_position_measured": "joint_position_measured",
    "joint_velocity_measured": "joint_velocity_measured",
    "imu_orientation": "imu_orientation_measured",
    "imu_angular_velocity": "imu_angular_velocity_measured",
}
"""The stand-up controller's measurement inputs and the station outputs they read."""


def add_standup_controller(builder: DiagramBuilder, station, robot: RobotDescription):
    """The stand-up controller alone (the standing job), wired to ``station``.

    ::

        +---------+  joint_position_measured  +-------------------+
        |         |-------------------------->|                   |
        |         |  joint_velocity_measured  |                   |
        |         |-------------------------->|                   |
        |         |  imu_orientation_measured |                   |
        | station |-------------------------->| StandUpController |--> status
        |         |  imu_angular_velocity_m.  |                   |
        |         |-------------------------->|                   |
        |         |<--------------------------|                   |
        |         |  joint_torque_commanded   |                   |
        |         |<--------------------------|                   |
        +---------+  joint_pd_commanded       +-------------------+
    """
    ports = StationPorts(robot.name)
    controller = builder.AddNamedSystem("standup_controller", StandUpController(robot))
    for inport, quantity in STANDUP_MEASUREMENTS.items():
        builder.Connect(
            station.GetOutputPort(getattr(ports, quantity)), controller.GetInputPort(inport)
        )
    builder.Connect(
        controller.GetOutputPort("joint_torque_commanded"),
        station.GetInputPort(ports.joint_torque_commanded),
    )
    builder.Connect(
        controller.GetOutputPort("joint_pd_commanded"),
        station.GetInputPort(ports.joint_pd_commanded),
    )
    return controller


def log_station_outputs(builder: DiagramBuilder, station, robot: RobotDescription, names):
    """Loggers on station outputs named by their StationPorts attribute."""
    ports = StationPorts(robot.name)
    return {
        name: LogVectorOutput(station.GetOutputPort(getattr(ports, name)), builder, LOG_PERIOD)
        for name in names
    }


def build_run_diagram(
    scenario: Scenario, controller: str, hardware: bool = False, meshcat=None
) -> RunDiagram:
    """The run's whole diagram: the scenario's station (simulated, or the robot over the
    link with ``hardware``) driven by the ``"walking"`` controller or the ``"standup"``
    controller alone, with loggers: ground truth in simulation, the link's health on
    hardware, and the walking controller's outputs."""
    if controller not in ("walking", "standup"):
        raise ValueError(f"controller {controller!r}: must be 'walking' or 'standup'")
    robot = RobotDescription.load(scenario.robot)
    ports = StationPorts(robot.name)
    builder = DiagramBuilder()
    station = builder.AddNamedSystem(
        "station", MakeStation(scenario, hardware=hardware, meshcat=meshcat)
    )
    if controller == "walking":
        system, loggers = add_walking_controller(builder, station, robot, scenario)
    else:
        system = add_standup_controller(builder, station, robot)
        loggers = {
            "standup_status": LogVectorOutput(system.GetOutputPort("status"), builder, LOG_PERIOD)
        }
    ground_truth = None
    if hardware:
        names = HARDWARE_STATION_LOGS
        if controller == "standup":
            names = ("joint_position_measured", *names)
        loggers |= log_station_outputs(builder, station, robot, names)
    else:
        ground_truth = RunLoggers.add(builder, station, ports, LOG_PERIOD)
    diagram = builder.Build()
    diagram.set_name(
        ("hardware_" if hardware else "") + ("walk" if controller == "walking" else "stand")
    )
    return RunDiagram(diagram, station, system, robot, loggers, ground_truth, hardware)
