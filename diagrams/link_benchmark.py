#!/usr/bin/env python3
"""Loop latency and jitter of the two-process robot link on this machine.

    python diagrams/link_benchmark.py --metrics out/link.json

Starts smartgait-bridge (the simulated robot) in a second process and runs, over
loopback: (1) the stand-up controller at real time, 6 s; (2) the same with the state
stream frozen for 0.2 s at 4 s (the watchdog's damping latency); (3) the walking
controller at 0.2x real time (hardware_walk.yaml), as it is not real-time here.
Loop latency: wall time from a state message leaving the bridge to the arrival of the
first command that answers it (`state_seq`), so it includes the controller's tick and
the bridge's 2 ms (robot-clock) polling. Jitter: |interval between commands - nominal|.
The last column says whether the simulated robot kept its clock (on a 2-core machine it
may not at 1x with a controller beside it). Prints a Markdown table (README, "The real
robot").
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

from smartgait.runs import run_stand_on_hardware, run_walk_on_hardware
from smartgait.scenario import load_scenario
from smartgait.testing.bridge_process import bridge_command
from smartgait.testing.endpoints import loopback_hardware_text

SCENARIOS = Path(__file__).resolve().parent / "scenarios"
STAND = "initial_pose: {kind: standing}\nduration: 6.0\n"


def run_case(name: str, scenario_file: Path | None, text: str, job, bridge_args=()) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "bridge.json"
        command = bridge_command(out, text, scenario_file, *bridge_args)
        bridge = subprocess.Popen(command, stdout=subprocess.DEVNULL)
        try:
            scenario = load_scenario(scenario_file, text=text)
            controller = job(scenario)
            if bridge.wait(timeout=300) != 0:
                raise RuntimeError(f"{name}: the bridge failed")
        finally:
            if bridge.poll() is None:
                bridge.kill()
        robot = json.loads(out.read_text())
    return {"name": name, "robot": robot, "controller": controller}


def _fmt(value) -> str:
    return "-" if value is None else f"{value:.2f}"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--metrics", type=Path, help="write the figures here (JSON)")
    args = parser.parse_args(argv)

    def stand(scenario):
        logs = run_stand_on_hardware(scenario)
        return {"wall_time_s": logs["wall_time_s"]}

    def walk(scenario):
        return run_walk_on_hardware(scenario).metrics

    cases = [
        run_case("stand-up controller, 1x", None, STAND + loopback_hardware_text(), stand),
        run_case(
            "stand-up controller, 1x, 0.2 s freeze",
            None,
            STAND + loopback_hardware_text(),
            stand,
            ("--freeze-at", "4.0", "--freeze-duration", "0.2"),
        ),
        run_case(
            "walking controller, 0.2x",
            SCENARIOS / "hardware_walk.yaml",
            loopback_hardware_text(),
            walk,
        ),
    ]
    print(
        "| run | loop latency median / p99 [ms] | command jitter median / p99 [ms] | "
        "commands | damping after freeze [ms] | robot's real-time factor |"
    )
    print("| --- | --- | --- | --- | --- | --- |")
    for case in cases:
        link = case["robot"]["link"]
        latency, jitter = link["loop_latency_ms"], link["command_jitter_ms"]
        print(
            f"| {case['name']} | {_fmt(latency['median'])} / {_fmt(latency['p99'])} | "
            f"{_fmt(jitter['median'])} / {_fmt(jitter['p99'])} | "
            f"{sum(link['commands_by_mode'].values())} | "
            f"{_fmt(link['damping_after_freeze_wall_ms'])} | "
            f"{case['robot']['realtime_factor']:.2f} of {link['real_time_rate']} |"
        )
    if args.metrics:
        args.metrics.parent.mkdir(parents=True, exist_ok=True)
        args.metrics.write_text(json.dumps(cases, indent=2) + "\n")
        print(f"wrote metrics {args.metrics}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
