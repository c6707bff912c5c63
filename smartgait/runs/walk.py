"""The walking job: stand up, then walk the scenario's velocity command, in simulation
(:func:`run_walk`) or on the robot (:func:`run_walk_on_hardware`). ``diagrams/walk.py``
is the command line.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from smartgait.metrics import RunRecord
from smartgait.metrics.walk import Phases, controller_side_metrics, simulated_walk_metrics
from smartgait.runs.assembly import build_run_diagram
from smartgait.runs.cosimulation import CosimulationTiming, cosimulate_walk
from smartgait.runs.execution import read_logs, run
from smartgait.scenario import Scenario
from smartgait.visualization.replay import MeshcatReplay


@dataclasses.dataclass
class WalkRun:
    """A simulated walk."""

    metrics: dict
    record: RunRecord
    """The ground truth, sampled."""
    phases: Phases
    logs: dict
    """name -> (times, samples) of the controller's logged outputs (CONTROLLER_LOGS)."""
    cosimulation: CosimulationTiming | None = None
    """A co-simulated walk's wall time per tick in each process (None in one process)."""

    @property
    def walk_start(self) -> float:
        """When walking began (simulation time, s)."""
        if self.phases.walk_start is None:
            raise RuntimeError("the robot never started walking: " + str(self.metrics["safety"]))
        return self.phases.walk_start


@dataclasses.dataclass
class HardwareWalkRun:
    """A walk on the robot (or smartgait-bridge)."""

    metrics: dict
    """The controller side's figures: safety mode, link, estimated velocity, QP failures."""
    logs: dict
    """name -> (times, samples): CONTROLLER_LOGS, station_fault, station_status."""
    phases: Phases


def run_walk(
    scenario: Scenario,
    replay_path: Path | None = None,
    settle_time: float | None = None,
    parallel: bool = False,
) -> WalkRun:
    """Simulates the walk; metrics cover the time from ``settle_time`` after walking
    starts (default: once the command has had time to reach its first target).

    ``parallel``: co-simulated, the robot in a child process and the controller in this
    one, in parallel, each command applied a control tick after the state it answers
    (smartgait.runs.cosimulation); the duration must be a whole number of control
    periods; the metrics get ``cosimulation`` (CosimulationTiming.summary). Default: one
    diagram in this process. Both are deterministic."""
    timing = None
    if parallel:
        cosimulation = cosimulate_walk(scenario, replay_path)
        built, record, logs = cosimulation.built, cosimulation.record, cosimulation.logs
        wall, plant, timing = cosimulation.wall_time_s, cosimulation.plant, cosimulation.timing
    else:
        replay = MeshcatReplay() if replay_path else None
        built = build_run_diagram(scenario, "walking", meshcat=replay.meshcat if replay else None)
        simulator, wall = run(built, scenario, replay, replay_path)
        context = simulator.get_context()
        record = RunRecord.from_loggers(built.ground_truth, built.diagram, context)
        logs = read_logs(built.loggers, context)
        plant = built.station.GetSubsystemByName("plant")
    metrics, phases = simulated_walk_metrics(
        built.robot, plant, record, logs, scenario, wall, settle_time
    )
    if timing is not None:
        metrics["cosimulation"] = timing.summary()
    return WalkRun(metrics, record, phases, logs, timing)


def run_walk_on_hardware(scenario: Scenario) -> HardwareWalkRun:
    """Runs the walk against the robot at ``scenario.hardware`` for ``scenario.duration``
    (robot-clock seconds)."""
    built = build_run_diagram(scenario, "walking", hardware=True)
    simulator, wall = run(built, scenario)
    logs = read_logs(built.loggers, simulator.get_context())
    link = built.station.link
    fault_log = [record.as_dict() for record in link.fault_log()]
    metrics, phases = controller_side_metrics(
        logs, scenario, built.robot.leg_names, wall, fault_log, link.response_times()
    )
    # CPU per control tick of the controller process's two Python threads: at 1x each
    # must stay well inside the period (and, sharing the interpreter lock, their sum).
    ticks = max(round(scenario.duration * scenario.controller.rate), 1)
    metrics["station"]["cpu_ms_per_tick"] = {
        "diagram_thread": 1e3 * built.station.diagram_cpu_s / ticks,
        "link_thread": 1e3 * link.thread_cpu_s / ticks,
    }
    # The guard process's own damping (the controller process silent for
    # controller_timeout: before its first command, or held).
    metrics["station"]["guard_damping_sent"] = link.guard_damping_sent
    return HardwareWalkRun(metrics, logs, phases)
