"""Running a run's diagram: one simulator set-up for every job, on the simulation's clock
or the robot's, and the logs read out afterwards."""

from __future__ import annotations

import contextlib
import time
from pathlib import Path

from pydrake.common import RandomGenerator
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator
from pydrake.systems.framework import Diagram

from smartgait.hardware.remote_command import RemoteCommandReceiver
from smartgait.runs.assembly import RunDiagram
from smartgait.scenario import Scenario
from smartgait.station.hardware_station import run_realtime
from smartgait.visualization.replay import MeshcatReplay


def make_simulator(diagram: Diagram, scenario: Scenario) -> Simulator:
    """A simulator per the scenario's config, its context drawn from the scenario's seed
    (defaults where nothing is random, e.g. without initial_pose.joint_noise)."""
    simulator = Simulator(diagram)
    ApplySimulatorConfig(scenario.simulator_config, simulator)
    diagram.SetRandomContext(simulator.get_mutable_context(), RandomGenerator(scenario.random_seed))
    return simulator


def simulate(
    simulator: Simulator,
    duration: float,
    replay: MeshcatReplay | None = None,
    replay_path: Path | None = None,
) -> float:
    """Runs to ``duration`` (recording the replay if given) and returns the wall time."""
    if replay:
        replay.start()
    start = time.perf_counter()
    simulator.Initialize()
    simulator.AdvanceTo(duration)
    wall = time.perf_counter() - start
    if replay:
        replay.write(replay_path)
    return wall


@contextlib.contextmanager
def remote_commands(controller):
    """Opens the walking controller's remote command socket (``command: !Remote {}``)
    before a run, so a bad endpoint fails before the robot moves, and closes it after."""
    source = (
        controller.GetSubsystemByName("command_source")
        if isinstance(controller, Diagram) and controller.HasSubsystemNamed("command_source")
        else None
    )
    if not isinstance(source, RemoteCommandReceiver):
        yield
        return
    source.open()
    try:
        yield
    finally:
        source.close()


def run(
    run_diagram: RunDiagram,
    scenario: Scenario,
    replay: MeshcatReplay | None = None,
    replay_path: Path | None = None,
    simulator: Simulator | None = None,
) -> tuple[Simulator, float]:
    """Runs ``run_diagram`` for ``scenario.duration``: as fast as it goes in simulation
    (recording the replay if given), on the robot's clock on hardware (run_realtime).
    ``simulator``: one made for it by make_simulator (default: a new one). Returns the
    simulator (its context holds the logs) and the wall time [s]."""
    if simulator is None:
        simulator = make_simulator(run_diagram.diagram, scenario)
    with remote_commands(run_diagram.controller):
        if run_diagram.hardware:
            wall = run_realtime(simulator, run_diagram.station, scenario.duration)
        else:
            wall = simulate(simulator, scenario.duration, replay, replay_path)
    return simulator, wall


def read_logs(loggers: dict, context) -> dict:
    """name -> (times, samples) of each logger, copied out of the root ``context``."""
    logs = {}
    for name, logger in loggers.items():
        log = logger.FindLog(context)
        logs[name] = (log.sample_times().copy(), log.data().T.copy())
    return logs
