"""The standing job: stand the robot up from its start pose, hold it, take what the
scenario throws at it. ``diagrams/stand.py`` is its command line; tests call
:func:`run_stand` directly.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from pydrake.systems.framework import Diagram

from smartgait.control.standup_plan import StandUpPlan
from smartgait.messages import StationPorts
from smartgait.metrics import RunRecord, compute_metrics
from smartgait.metrics.stand import standup_metrics
from smartgait.runs.assembly import build_run_diagram
from smartgait.runs.execution import make_simulator, read_logs, run
from smartgait.scenario import Scenario
from smartgait.visualization.replay import MeshcatReplay


@dataclasses.dataclass
class StandRun:
    metrics: dict
    record: RunRecord
    diagram: Diagram
    standup_duration: float


def run_stand(scenario: Scenario, replay_path: Path | None = None) -> StandRun:
    """Simulates the scenario; metrics are over the time after the stand-up finishes."""
    replay = MeshcatReplay() if replay_path else None
    built = build_run_diagram(scenario, "standup", meshcat=replay.meshcat if replay else None)
    station = built.station
    ports = StationPorts(built.robot.name)
    simulator = make_simulator(built.diagram, scenario)
    # The plan the controller will build at initialization, from the same measurement
    # (the start pose as drawn from the scenario's seed).
    q0 = station.GetOutputPort(ports.joint_position_measured).Eval(
        station.GetMyContextFromRoot(simulator.get_context())
    )
    plan = StandUpPlan(built.robot, q0)
    simulator, wall = run(built, scenario, replay, replay_path, simulator)
    record = RunRecord.from_loggers(built.ground_truth, built.diagram, simulator.get_context())
    plant = station.GetSubsystemByName("plant")
    window_start = min(plan.duration, scenario.duration)
    metrics = compute_metrics(
        built.robot, plant, record, window_start=window_start, wall_time_s=wall
    )
    metrics["standup"] = standup_metrics(built.robot, scenario, plan, metrics)
    return StandRun(metrics, record, built.diagram, plan.duration)


def run_stand_on_hardware(scenario: Scenario) -> dict:
    """The stand-up controller on the hardware station (the robot or smartgait-bridge) for
    ``scenario.duration`` robot-clock seconds; returns the controller side's logs, as
    name -> (times, samples): the measured joint angles, the station's fault code and
    status (STATION_STATUS_FIELDS); and ``wall_time_s`` and the link's ``fault_log``
    (FaultRecord.as_dict of each)."""
    built = build_run_diagram(scenario, "standup", hardware=True)
    simulator, wall = run(built, scenario)
    logs = read_logs(built.loggers, simulator.get_context())
    logs["wall_time_s"] = wall
    logs["fault_log"] = [record.as_dict() for record in built.station.link.fault_log()]
    return logs
