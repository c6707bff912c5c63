"""The standing job: stand the robot up from its start pose, hold it, take what the
scenario throws at it. ``diagrams/stand.py`` is its command line; tests call
:func:`run_stand` directly.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
from pydrake.systems.framework import Diagram

from smartgait.metrics import RunRecord, compute_metrics
from smartgait.metrics.stand import held_at, standup_metrics
from smartgait.runs.assembly import build_run_diagram
from smartgait.runs.execution import read_logs, run
from smartgait.scenario import Scenario
from smartgait.visualization.replay import MeshcatReplay


@dataclasses.dataclass
class StandRun:
    metrics: dict
    record: RunRecord
    diagram: Diagram
    standup_duration: float
    """When the stand-up first reported its stance held [s] (the run's duration if never)."""
    standup_status: tuple[np.ndarray, np.ndarray]
    """The stand-up controller's logged status: (times, StandUpStatus samples)."""


def run_stand(scenario: Scenario, replay_path: Path | None = None) -> StandRun:
    """Simulates the scenario; metrics are over the time after the stand-up reports that
    its stance holds (level and still), or the run's last sample if it never does."""
    replay = MeshcatReplay() if replay_path else None
    built = build_run_diagram(scenario, "standup", meshcat=replay.meshcat if replay else None)
    simulator, wall = run(built, scenario, replay, replay_path)
    context = simulator.get_context()
    record = RunRecord.from_loggers(built.ground_truth, built.diagram, context)
    status = read_logs(built.loggers, context)["standup_status"]
    held = held_at(status)
    window_start = held if held is not None else float(record.time[-1])
    plant = built.station.GetSubsystemByName("plant")
    metrics = compute_metrics(
        built.robot, plant, record, window_start=window_start, wall_time_s=wall
    )
    controller = built.controller
    failure = controller.run(controller.GetMyContextFromRoot(context)).failure
    metrics["standup"] = standup_metrics(built.robot, scenario, plant, record, status, failure)
    duration = held if held is not None else scenario.duration
    return StandRun(metrics, record, built.diagram, duration, status)


def run_stand_on_hardware(scenario: Scenario) -> dict:
    """The stand-up controller on the hardware station (the robot or smartgait-bridge) for
    ``scenario.duration`` robot-clock seconds; returns the controller side's logs, as
    name -> (times, samples): the measured joint angles, the stand-up's status, the
    station's fault code and status (STATION_STATUS_FIELDS); and ``wall_time_s`` and the
    link's ``fault_log`` (FaultRecord.as_dict of each)."""
    built = build_run_diagram(scenario, "standup", hardware=True)
    simulator, wall = run(built, scenario)
    logs = read_logs(built.loggers, simulator.get_context())
    logs["wall_time_s"] = wall
    logs["fault_log"] = [record.as_dict() for record in built.station.link.fault_log()]
    return logs
