#!/usr/bin/env python3
"""Speed figures, measured side by side in one run (this machine is noisy: compare the
ratios inside a run, not the absolute numbers across machines).

    python diagrams/benchmark.py --metrics out/benchmark.json

- ``tick_ms.<system>.median|p99``: each controller system's own compute time per
  control tick while walking (its periodic events and output calculations, timed by
  smartgait.timing, minus the time of other timed systems inside them), and
  ``tick_ms.controller``: all of them together, per tick; from a walk of
  diagrams/scenarios/walk_forward.yaml. ``tick_ms.station.<system>``: the simulated
  station's own timed systems (drives, link faults, the sim-only contact forces), not
  part of the controller.
- ``realtime_factor.closed_loop``: the same walk without timers;
  ``realtime_factor.closed_loop_parallel``: the same walk co-simulated (the robot in a
  child process, the controller in this one, in parallel: smartgait.runs.cosimulation);
  ``realtime_factor.plant_only``: the station with only the stand-up controller
  holding the stance; ``realtime_factor.physics_only``: the station with constant joint
  torques and nothing else (the physics' own cost). All over the same duration.
- ``cosimulation``: where the co-simulated walk's wall time went, per tick
  (CosimulationTiming.summary: the controller side's wait for each state, the robot
  side's advance and its wait for each command), ``wall_ms_per_tick``, and
  ``round_trip_us``: one exchange with an idle child (the transport's own cost).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from smartgait.control.standup import StandUpController
from smartgait.metrics import write_metrics
from smartgait.robot.description import RobotDescription
from smartgait.runs import run_stand, run_walk
from smartgait.runs.execution import make_simulator
from smartgait.runs.lockstep import round_trip_time
from smartgait.scenario import Scenario, load_scenario
from smartgait.station import MakeStation, StationPorts
from smartgait.timing import SystemTimers

SCENARIOS = Path(__file__).resolve().parent / "scenarios"
STATION_SYSTEMS = {"foot_contact_forces", "joint_drives", "link_faults"}
"""Timed systems that belong to the simulated station, not the controller."""


def physics_only_realtime_factor(scenario: Scenario) -> float:
    """The station alone under constant joint torques (the stand-up's hold torques at
    the standing pose), for ``scenario.duration``."""
    robot = RobotDescription.load(scenario.robot)
    standup = StandUpController(robot)
    context = standup.CreateDefaultContext()
    standup.GetInputPort("joint_position_measured").FixValue(
        context, robot.standing_joint_positions()
    )
    standup.GetInputPort("joint_velocity_measured").FixValue(context, np.zeros(robot.num_joints))
    standup.GetInputPort("imu_orientation").FixValue(context, [1.0, 0.0, 0.0, 0.0])  # level
    standup.GetInputPort("imu_angular_velocity").FixValue(context, np.zeros(3))
    state = context.Clone()
    standup.ExecuteInitializationEvents(state)
    hold = standup.GetOutputPort("joint_torque_commanded").Eval(state).copy()
    builder = DiagramBuilder()
    station = builder.AddNamedSystem("station", MakeStation(scenario))
    torques = builder.AddSystem(ConstantVectorSource(hold))
    builder.Connect(
        torques.get_output_port(),
        station.GetInputPort(StationPorts(robot.name).joint_torque_commanded),
    )
    simulator = make_simulator(builder.Build(), scenario)
    simulator.Initialize()
    start = time.perf_counter()
    simulator.AdvanceTo(scenario.duration)
    return scenario.duration / (time.perf_counter() - start)


def percentiles_ms(seconds: np.ndarray) -> dict:
    ms = np.asarray(seconds) * 1e3
    return {"median": float(np.median(ms)), "p99": float(np.percentile(ms, 99))}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=10.0, help="simulated seconds")
    parser.add_argument("--metrics", type=Path, metavar="FILE.json")
    args = parser.parse_args(argv)

    text = f"duration: {args.duration}"
    walk_scenario = load_scenario(filename=SCENARIOS / "walk_forward.yaml", text=text)
    period = 1.0 / walk_scenario.controller.rate
    with SystemTimers(period) as timers:
        timed_walk = run_walk(walk_scenario)
    per_tick = timers.per_tick(start_time=timed_walk.walk_start)
    station = {name: per_tick.pop(name) for name in STATION_SYSTEMS & set(per_tick)}
    per_tick.pop("controller")
    per_tick["controller"] = np.sum(list(per_tick.values()), axis=0)
    walk = run_walk(walk_scenario)
    parallel = run_walk(walk_scenario, parallel=True)
    standing = load_scenario(text=f"initial_pose: {{kind: standing}}\n{text}")
    figures = {
        "tick_ms": {name: percentiles_ms(times) for name, times in per_tick.items()},
        "realtime_factor": {
            "closed_loop": walk.metrics["realtime_factor"],
            "closed_loop_parallel": parallel.metrics["realtime_factor"],
            "plant_only": run_stand(standing).metrics["realtime_factor"],
            "physics_only": physics_only_realtime_factor(standing),
        },
        "cosimulation": {
            **parallel.metrics["cosimulation"],
            "wall_ms_per_tick": 1e3
            * parallel.metrics["wall_time_s"]
            / parallel.metrics["cosimulation"]["ticks"],
            "round_trip_us": 1e6 * round_trip_time(),
        },
        "ticks": int(len(per_tick["controller"])),
        "sim_time_s": args.duration,
        "walk_failed_solves": walk.metrics["wbc"]["failed_solves"],
        "parallel_walk_failed_solves": parallel.metrics["wbc"]["failed_solves"],
    }
    figures["tick_ms"].update(
        {f"station.{name}": percentiles_ms(times) for name, times in station.items()}
    )
    print("| system | median [ms] | p99 [ms] |\n| --- | --- | --- |")
    for name, value in sorted(figures["tick_ms"].items(), key=lambda kv: -kv[1]["median"]):
        print(f"| {name} | {value['median']:.3f} | {value['p99']:.3f} |")
    rtf = figures["realtime_factor"]
    physics = rtf["physics_only"]
    print(
        f"\nreal-time factor ({args.duration:.0f} s): closed loop {rtf['closed_loop']:.2f}, "
        f"co-simulated {rtf['closed_loop_parallel']:.2f}, plant only {rtf['plant_only']:.2f}, "
        f"physics only {physics:.2f} (/ physics only: closed loop "
        f"{rtf['closed_loop'] / physics:.2f}, co-simulated "
        f"{rtf['closed_loop_parallel'] / physics:.2f})"
    )
    cosim = figures["cosimulation"]
    print(
        f"co-simulated, per tick (median): {cosim['wall_ms_per_tick']:.3f} ms of wall; the "
        f"robot process advanced {cosim['robot_step']['median_ms']:.3f} ms and waited "
        f"{cosim['robot_wait']['median_ms']:.3f} ms for the command, the controller side "
        f"waited {cosim['controller_wait']['median_ms']:.3f} ms for the state; round trip "
        f"{cosim['round_trip_us']:.0f} us"
    )
    if args.metrics:
        write_metrics(figures, args.metrics)
        print(f"wrote {args.metrics}")
    else:
        print(json.dumps(figures))
    return 0


if __name__ == "__main__":
    sys.exit(main())
