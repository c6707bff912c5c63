#!/usr/bin/env python3
"""Speed figures, measured side by side in one run (this machine is noisy: compare the
ratios inside a run, not the absolute numbers across machines).

    python diagrams/benchmark.py --metrics out/benchmark.json

- ``tick_ms.<system>.median|p99``: each controller system's own compute time per
  control tick while walking (its periodic events and output calculations, timed by
  smartgait.timing, minus the time of other timed systems inside them), and
  ``tick_ms.controller``: all of them together, per tick; from a walk of
  diagrams/scenarios/walk_forward.yaml in each round, the medians over the rounds
  (``tick_ms_rounds``: every round's). ``tick_ms.station.<system>``: the simulated
  station's own timed systems (drives, link faults, sensor models, the sim-only contact
  forces), not part of the controller.
- ``realtime_factor.closed_loop``: the same walk without timers;
  ``realtime_factor.closed_loop_parallel``: the same walk co-simulated (the robot in a
  child process, the controller in this one, in parallel: smartgait.runs.cosimulation);
  ``realtime_factor.plant_only``: the station with only the stand-up controller
  holding the stance; ``realtime_factor.physics_only``: the station with constant joint
  torques and nothing else (the physics' own cost). All over the same duration, in
  ``--rounds`` rounds (default 3) of the four back to back: the medians over the rounds,
  ``ratio_to_physics.<kind>`` the median of each round's ratio to its physics-only
  factor (the figure to compare: the machine's speed drifts within minutes), and
  ``realtime_factor_rounds`` every round's four.
- ``adaptive``: the same walk with ``gait.mode: !Adaptive``: the Gait Adaptor's
  ``decision_ms`` (median, p99 over its decisions, from its status: a decision's compute
  summed over the ticks it is spread over), ``decision_ticks`` (sample to publication,
  median and max), ``candidates`` per decision (median, max), ``tick_ms.gait_adaptor``
  (its own time per tick) and the whole controller's ``tick_ms.controller`` with it,
  ``controller_p99_to_periodic`` (that p99 over the same round's periodic walk's, the
  figure to compare across hours), and its failed solves: the medians over the rounds
  (``adaptive_rounds``: every round's).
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


def station_systems(scenario: Scenario) -> set[str]:
    """The names of the simulated station's systems (its drives, contact forces, sensor
    models and link faults): timed, but not the controller's. Read off the station the
    scenario builds, so a sensor model added to it is never counted as the controller
    (the IMU's and encoders' error models were, from 2026-12-23 to 2026-12-24)."""
    return {system.get_name() for system in MakeStation(scenario).GetSystems()}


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


def timed_walk(scenario: Scenario, station_names: set[str]) -> tuple:
    """The walk under SystemTimers: (the run, each controller system's time per tick from
    walking on, with ``controller`` their sum; the simulated station's timed systems,
    those of ``station_names``)."""
    with SystemTimers(1.0 / scenario.controller.rate) as timers:
        run = run_walk(scenario)
    per_tick = timers.per_tick(start_time=run.walk_start)
    per_tick.pop("controller")  # the station's systems are not the controller's
    station = {name: per_tick.pop(name) for name in station_names & set(per_tick)}
    per_tick["controller"] = np.sum(list(per_tick.values()), axis=0)
    return run, per_tick, station


def median_over_rounds(figures: list[dict]) -> dict:
    """The median over the rounds of every number in the rounds' (nested) figures."""
    first = figures[0]
    if isinstance(first, dict):
        return {key: median_over_rounds([f[key] for f in figures]) for key in first}
    return float(np.median(figures))


def percentiles_ms(seconds: np.ndarray) -> dict:
    ms = np.asarray(seconds) * 1e3
    return {"median": float(np.median(ms)), "p99": float(np.percentile(ms, 99))}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=10.0, help="simulated seconds")
    parser.add_argument("--metrics", type=Path, metavar="FILE.json")
    parser.add_argument(
        "--rounds",
        type=int,
        default=3,
        help="rounds of the timed walks and the four real-time factors, each back to back "
        "(medians reported)",
    )
    args = parser.parse_args(argv)
    if args.rounds < 1:
        parser.error(f"--rounds {args.rounds}: must be at least 1")

    text = f"duration: {args.duration}"
    walk_scenario = load_scenario(filename=SCENARIOS / "walk_forward.yaml", text=text)
    # The same walk with the Gait Adaptor timing the lifts: its decisions (every
    # DECISION_PERIOD, from its status) and the whole controller's tick with it.
    adaptive_scenario = load_scenario(
        filename=SCENARIOS / "walk_forward.yaml", text=f"{text}\ngait: {{mode: !Adaptive {{}}}}"
    )
    standing = load_scenario(text=f"initial_pose: {{kind: standing}}\n{text}")
    station_names = station_systems(walk_scenario)  # the adaptive walk's station too
    # The machine's speed drifts within minutes (a shared host): each round measures the
    # timed walks (periodic and adaptive) and all four factors back to back, the ratios
    # are taken within a round and the figures are the medians over the rounds.
    rounds, timed, failed_solves = [], [], 0
    for _ in range(args.rounds):
        _, per_tick, station = timed_walk(walk_scenario, station_names)
        adaptive_walk, adaptive_tick, _ = timed_walk(adaptive_scenario, station_names)
        timed.append(
            {
                "tick_ms": {name: percentiles_ms(times) for name, times in per_tick.items()}
                | {f"station.{name}": percentiles_ms(times) for name, times in station.items()},
                "ticks": int(len(per_tick["controller"])),
                "adaptive": {
                    "decision_ms": adaptive_walk.metrics["adaptor"]["decision_ms"],
                    "decision_ticks": adaptive_walk.metrics["adaptor"]["decision_ticks"],
                    "candidates": adaptive_walk.metrics["adaptor"]["candidates"],
                    "tick_ms": {
                        "controller": percentiles_ms(adaptive_tick["controller"]),
                        "gait_adaptor": percentiles_ms(adaptive_tick["gait_adaptor"]),
                    },
                    "controller_p99_to_periodic": float(
                        np.percentile(adaptive_tick["controller"], 99)
                        / np.percentile(per_tick["controller"], 99)
                    ),
                    "failed_solves": adaptive_walk.metrics["wbc"]["failed_solves"],
                },
            }
        )
        physics = physics_only_realtime_factor(standing)
        walk = run_walk(walk_scenario)
        parallel = run_walk(walk_scenario, parallel=True)
        plant = run_stand(standing).metrics["realtime_factor"]
        rounds.append(
            {
                "closed_loop": walk.metrics["realtime_factor"],
                "closed_loop_parallel": parallel.metrics["realtime_factor"],
                "plant_only": plant,
                "physics_only": physics,
            }
        )
        failed_solves = max(
            failed_solves,
            walk.metrics["wbc"]["failed_solves"],
            parallel.metrics["wbc"]["failed_solves"],
        )
    adaptive_rounds = [t["adaptive"] for t in timed]
    figures = {
        "tick_ms": median_over_rounds([t["tick_ms"] for t in timed]),
        "tick_ms_rounds": [t["tick_ms"] for t in timed],
        "realtime_factor": {
            kind: float(np.median([r[kind] for r in rounds])) for kind in rounds[0]
        },
        "ratio_to_physics": {
            kind: float(np.median([r[kind] / r["physics_only"] for r in rounds]))
            for kind in ("closed_loop", "closed_loop_parallel", "plant_only")
        },
        "realtime_factor_rounds": rounds,
        "cosimulation": {
            **parallel.metrics["cosimulation"],
            "wall_ms_per_tick": 1e3
            * parallel.metrics["wall_time_s"]
            / parallel.metrics["cosimulation"]["ticks"],
            "round_trip_us": 1e6 * round_trip_time(),
        },
        "ticks": timed[-1]["ticks"],
        "sim_time_s": args.duration,
        "failed_solves": failed_solves,
        "adaptive": median_over_rounds(adaptive_rounds)
        | {"failed_solves": max(a["failed_solves"] for a in adaptive_rounds)},
        "adaptive_rounds": adaptive_rounds,
    }
    print("| system | median [ms] | p99 [ms] |\n| --- | --- | --- |")
    for name, value in sorted(figures["tick_ms"].items(), key=lambda kv: -kv[1]["median"]):
        print(f"| {name} | {value['median']:.3f} | {value['p99']:.3f} |")
    print(
        f"\n| real-time factor ({args.duration:g} s) | "
        + " | ".join(f"round {i + 1}" for i in range(len(rounds)))
        + " | median | median / physics only |"
    )
    print("| --- |" + " --- |" * (len(rounds) + 2))
    for kind in ("closed_loop", "closed_loop_parallel", "plant_only", "physics_only"):
        ratio = figures["ratio_to_physics"].get(kind)
        print(
            f"| {kind} | "
            + " | ".join(f"{r[kind]:.2f}" for r in rounds)
            + f" | {figures['realtime_factor'][kind]:.2f} | "
            + (f"{ratio:.2f} |" if ratio is not None else "1 |")
        )
    print(f"failed QP solves, every walk: {failed_solves}")
    print(
        "adaptive walk, each round: decision median / p99 [ms], the whole controller's "
        "p99 over the periodic walk's: "
        + "; ".join(
            f"{a['decision_ms']['median']:.3f} / {a['decision_ms']['p99']:.3f}, "
            f"{a['controller_p99_to_periodic']:.2f}x"
            for a in adaptive_rounds
        )
    )
    adaptive = figures["adaptive"]
    print(
        "adaptive walk, medians over the rounds: the Gait Adaptor's decision "
        f"{adaptive['decision_ms']['median']:.3f} / "
        f"{adaptive['decision_ms']['p99']:.3f} ms median / p99 (every 10 ms, over "
        f"{adaptive['decision_ticks']['median']:.0f} ticks median, "
        f"{adaptive['decision_ticks']['max']:.0f} at most; candidates "
        f"{adaptive['candidates']['median']:.0f} median, {adaptive['candidates']['max']:.0f} max); "
        f"the adaptor {adaptive['tick_ms']['gait_adaptor']['median']:.3f} / "
        f"{adaptive['tick_ms']['gait_adaptor']['p99']:.3f} ms per tick, the whole controller "
        f"{adaptive['tick_ms']['controller']['median']:.3f} / "
        f"{adaptive['tick_ms']['controller']['p99']:.3f} ms per tick "
        f"({adaptive['controller_p99_to_periodic']:.2f}x the periodic walk's p99); failed "
        f"solves {adaptive['failed_solves']}"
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
