"""The standing job: stand the robot up from its start pose, hold it, take what the
scenario throws at it. ``diagrams/stand.py`` is its command line; tests call
:func:`run_stand` directly.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from pydrake.systems.framework import Diagram, DiagramBuilder

from smartgait.control.standup import StandUpController
from smartgait.control.standup_plan import StandUpPlan
from smartgait.metrics import RunLoggers, RunRecord, compute_metrics
from smartgait.robot.description import RobotDescription
from smartgait.robot.poses import named_pose
from smartgait.scenario import Scenario
from smartgait.simulation import make_simulator, simulate
from smartgait.station import MakeStation, StationPorts
from smartgait.visualization.replay import MeshcatReplay

LOG_PERIOD = 0.002
"""Sampling period of the run's loggers [s]."""


@dataclasses.dataclass
class StandRun:
    metrics: dict
    record: RunRecord
    diagram: Diagram
    standup_duration: float


def build_stand_diagram(
    scenario: Scenario, meshcat=None
) -> tuple[Diagram, RobotDescription, RunLoggers]:
    """station + StandUpController, with loggers on the ground truth and torques.

    ::

        +---------+  joint_position_measured  +-------------------+
        |         |-------------------------->|                   |
        |         |  joint_velocity_measured  |                   |
        | station |-------------------------->| StandUpController |
        |         |<--------------------------|                   |
        |         |  joint_torque_commanded   |                   |
        |         |<--------------------------|                   |
        +---------+  joint_pd_commanded       +-------------------+
    """
    builder = DiagramBuilder()
    station = builder.AddNamedSystem("station", MakeStation(scenario, meshcat=meshcat))
    robot = RobotDescription.load(scenario.robot)
    ports = StationPorts(robot.name)
    controller = builder.AddNamedSystem("standup_controller", StandUpController(robot))
    builder.Connect(
        station.GetOutputPort(ports.joint_position_measured),
        controller.GetInputPort("joint_position_measured"),
    )
    builder.Connect(
        station.GetOutputPort(ports.joint_velocity_measured),
        controller.GetInputPort("joint_velocity_measured"),
    )
    connect_commands(builder, controller, station, ports)
    loggers = RunLoggers.add(builder, station, ports, LOG_PERIOD)
    diagram = builder.Build()
    diagram.set_name("stand")
    return diagram, robot, loggers


def connect_commands(builder, standup: StandUpController, station, ports: StationPorts) -> None:
    """The stand-up controller's torque and PD commands to the station."""
    builder.Connect(
        standup.GetOutputPort("joint_torque_commanded"),
        station.GetInputPort(ports.joint_torque_commanded),
    )
    builder.Connect(
        standup.GetOutputPort("joint_pd_commanded"), station.GetInputPort(ports.joint_pd_commanded)
    )


def run_stand(scenario: Scenario, replay_path: Path | None = None) -> StandRun:
    """Simulates the scenario; metrics are over the time after the stand-up finishes."""
    replay = MeshcatReplay() if replay_path else None
    diagram, robot, loggers = build_stand_diagram(
        scenario, meshcat=replay.meshcat if replay else None
    )
    simulator = make_simulator(diagram, scenario)
    context = simulator.get_mutable_context()

    station = diagram.GetSubsystemByName("station")
    plant = station.GetSubsystemByName("plant")
    ports = StationPorts(robot.name)
    q0 = station.GetOutputPort(ports.joint_position_measured).Eval(
        station.GetMyContextFromRoot(context)
    )
    plan = StandUpPlan(robot, q0)  # the plan the controller will build at initialization
    wall = simulate(simulator, scenario.duration, replay, replay_path)
    record = RunRecord.from_loggers(loggers, diagram, context)
    window_start = min(plan.duration, scenario.duration)
    metrics = compute_metrics(robot, plant, record, window_start=window_start, wall_time_s=wall)
    metrics["standup"] = {
        "start_pose": scenario.initial_pose.kind,
        "plan": plan.kind,
        "duration_s": plan.duration,
        "completed": scenario.duration >= plan.duration,
    }
    nominal = named_pose(robot, "standing").body_height
    metrics["standup"]["height_error_m"] = metrics["body_height"]["final_m"] - nominal
    return StandRun(metrics, record, diagram, plan.duration)


def run_stand_on_hardware(scenario: Scenario) -> dict:
    """The stand-up controller on the hardware station (the robot or smartgait-bridge) for
    ``scenario.duration`` robot-clock seconds; returns the controller side's logs, as
    name -> (times, samples): the measured joint angles, the station's fault code and
    status (STATION_STATUS_FIELDS); and ``wall_time_s`` and the link's ``fault_log``
    (FaultRecord.as_dict of each)."""
    from pydrake.systems.primitives import LogVectorOutput

    from smartgait.station.hardware_station import run_realtime

    robot = RobotDescription.load(scenario.robot)
    ports = StationPorts(robot.name)
    builder = DiagramBuilder()
    station = builder.AddNamedSystem("station", MakeStation(scenario, hardware=True))
    controller = builder.AddNamedSystem("standup_controller", StandUpController(robot))
    for quantity in ("joint_position_measured", "joint_velocity_measured"):
        builder.Connect(
            station.GetOutputPort(getattr(ports, quantity)), controller.GetInputPort(quantity)
        )
    connect_commands(builder, controller, station, ports)
    loggers = {
        name: LogVectorOutput(station.GetOutputPort(getattr(ports, name)), builder, LOG_PERIOD)
        for name in ("joint_position_measured", "station_fault", "station_status")
    }
    diagram = builder.Build()
    simulator = make_simulator(diagram, scenario)
    wall = run_realtime(simulator, station, scenario.duration)
    context = simulator.get_context()
    logs = {
        "wall_time_s": wall,
        "fault_log": [record.as_dict() for record in station.link.fault_log()],
    }
    for name, logger in loggers.items():
        log = logger.FindLog(context)
        logs[name] = (log.sample_times().copy(), log.data().T.copy())
    return logs
