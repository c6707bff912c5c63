"""Running a scenario's diagram: one simulator set-up for every job."""

from __future__ import annotations

import time
from pathlib import Path

from pydrake.common import RandomGenerator
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator
from pydrake.systems.framework import Diagram

from smartgait.scenario import Scenario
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
