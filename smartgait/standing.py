"""The standing job: stand the robot up from its start pose, hold it, take what the
scenario throws at it. ``diagrams/stand.py`` is its command line; tests call
:func:`run_stand` directly.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput

from smartgait.control.standup import PLAN_KINDS, StandUpController
from smartgait.messages import StandUpStatus, column
from smartgait.metrics import RunLoggers, RunRecord, body_trajectory, compute_metrics
from smartgait.robot.description import RobotDescription
from smartgait.scenario import Scenario
from smartgait.simulation import make_simulator, simulate
from smartgait.station import MakeStation, StationPorts
from smartgait.station.terrain import terrain_height
from smartgait.visualization.replay import MeshcatReplay

LOG_PERIOD = 0.002
"""Sampling period of the run's loggers [s]."""


@dataclasses.dataclass
class StandRun:
    metrics: dict
    record: RunRecord
    diagram: Diagram
    standup_duration: float
    """When the stand-up first reported its stance held [s] (the run's duration if never)."""
    standup_status: tuple[np.ndarray, np.ndarray]
    """The stand-up controller's logged status: (times, StandUpStatus samples)."""


def build_stand_diagram(
    scenario: Scenario, meshcat=None
) -> tuple[Diagram, RobotDescription, RunLoggers]:
    """station + StandUpController, with loggers on the ground truth and torques, and on
    the controller's status (the system ``standup_status_logger``).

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
    builder = DiagramBuilder()
    station = builder.AddNamedSystem("station", MakeStation(scenario, meshcat=meshcat))
    robot = RobotDescription.load(scenario.robot)
    ports = StationPorts(robot.name)
    controller = builder.AddNamedSystem("standup_controller", StandUpController(robot))
    connect_measurements(builder, station, controller, ports)
    connect_commands(builder, controller, station, ports)
    loggers = RunLoggers.add(builder, station, ports, LOG_PERIOD)
    status_logger = LogVectorOutput(controller.GetOutputPort("status"), builder, LOG_PERIOD)
    status_logger.set_name("standup_status_logger")
    diagram = builder.Build()
    diagram.set_name("stand")
    return diagram, robot, loggers


STANDUP_MEASUREMENTS = {
    "joint_position_measured": "joint_position_measured",
    "joint_velocity_measured": "joint_velocity_measured",
    "imu_orientation": "imu_orientation_measured",
    "imu_angular_velocity": "imu_angular_velocity_measured",
}
"""The stand-up controller's measurement inputs and the station outputs they read."""


def connect_measurements(builder, station, standup: StandUpController, ports: StationPorts):
    """The station's joint and IMU measurements to the stand-up controller."""
    for inport, quantity in STANDUP_MEASUREMENTS.items():
        builder.Connect(
            station.GetOutputPort(getattr(ports, quantity)), standup.GetInputPort(inport)
        )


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
    """Simulates the scenario; metrics are over the time after the stand-up reports that
    its stance holds (level and still), or the run's last sample if it never does."""
    replay = MeshcatReplay() if replay_path else None
    diagram, robot, loggers = build_stand_diagram(
        scenario, meshcat=replay.meshcat if replay else None
    )
    simulator = make_simulator(diagram, scenario)
    context = simulator.get_mutable_context()
    station = diagram.GetSubsystemByName("station")
    plant = station.GetSubsystemByName("plant")
    wall = simulate(simulator, scenario.duration, replay, replay_path)
    record = RunRecord.from_loggers(loggers, diagram, context)
    status_log = diagram.GetSubsystemByName("standup_status_logger").FindLog(context)
    times, status = status_log.sample_times(), status_log.data().T
    holding = column(status, StandUpStatus, "holding") > 0.5
    held = bool(np.any(holding))
    held_at = float(times[np.argmax(holding)]) if held else None
    window_start = held_at if held else float(record.time[-1])
    metrics = compute_metrics(robot, plant, record, window_start=window_start, wall_time_s=wall)
    controller = diagram.GetSubsystemByName("standup_controller")
    run = controller.run(controller.GetMyContextFromRoot(context))
    first, last = StandUpStatus(status[0]), StandUpStatus(status[-1])
    nominal = robot.params.standing.body_height
    above = height_above_feet(robot, plant, scenario, record.state[-1])
    end = RunRecord(
        record.time[-1:], record.state[-1:], record.torque[-1:], record.foot_forces[-1:]
    )
    body = body_trajectory(end)
    metrics["standup"] = {
        "start_pose": scenario.initial_pose.kind,
        "plan": PLAN_KINDS[int(first.plan)],
        "duration_s": held_at,
        "completed": held,
        "stages": int(last.stage) + 1,
        "levelling_stages": int(last.levelling_stages),
        "failure": run.failure,
        "stance_height_m": float(last.stance_height),
        "height_above_feet_m": above,
        "height_error_m": above - float(last.stance_height),
        "below_nominal_m": nominal - float(last.stance_height),
        "final_tilt_rad": {"roll": float(body["rpy"][-1, 0]), "pitch": float(body["rpy"][-1, 1])},
        "final_speed": {
            "linear_mps": float(np.linalg.norm(body["linear_velocity"][-1])),
            "angular_radps": float(np.linalg.norm(body["angular_velocity"][-1])),
        },
    }
    duration = held_at if held else scenario.duration
    return StandRun(metrics, record, diagram, duration, (times.copy(), status.copy()))


def height_above_feet(robot: RobotDescription, plant, scenario: Scenario, x: np.ndarray) -> float:
    """The body centre's height above the mean terrain height (ground truth) under the
    six feet [m], for the plant state ``x``: the stance height on any terrain; on flat
    ground, the body centre's height."""
    context = plant.CreateDefaultContext()
    instance = plant.GetModelInstanceByName(robot.name)
    plant.SetPositionsAndVelocities(context, instance, x)
    ground = [
        terrain_height(
            scenario.terrain,
            *plant.GetFrameByName(f"{leg}_foot", instance)
            .CalcPoseInWorld(context)
            .translation()[:2],
        )
        for leg in robot.leg_names
    ]
    return float(x[6] - np.mean(ground))


def run_stand_on_hardware(scenario: Scenario) -> dict:
    """The stand-up controller on the hardware station (the robot or smartgait-bridge) for
    ``scenario.duration`` robot-clock seconds; returns the controller side's logs, as
    name -> (times, samples): the measured joint angles, the station's fault code and
    status (STATION_STATUS_FIELDS); and ``wall_time_s`` and the link's ``fault_log``
    (FaultRecord.as_dict of each)."""
    from smartgait.station.hardware_station import run_realtime

    robot = RobotDescription.load(scenario.robot)
    ports = StationPorts(robot.name)
    builder = DiagramBuilder()
    station = builder.AddNamedSystem("station", MakeStation(scenario, hardware=True))
    controller = builder.AddNamedSystem("standup_controller", StandUpController(robot))
    connect_measurements(builder, station, controller, ports)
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
