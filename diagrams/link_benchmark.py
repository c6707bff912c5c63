#!/usr/bin/env python3
"""Loop latency and jitter of the two-process robot link on this machine.

    python diagrams/link_benchmark.py --metrics out/link.json

Starts smartgait-bridge (the simulated robot) in a second process and runs, over
loopback: (1) the stand-up controller, 6 s at real time (``real_time_rate: 1``); (2) the
same with the state stream frozen for 0.2 s at 4 s (the watchdog's damping latency);
(3) the CPU budget: the walking controller walking hardware_walk.yaml for 6 s on a robot
clock at BUDGET_RATE (slow enough to keep on any machine), with the CPU time per control
tick of the controller's two Python threads (the diagram's and the link's; they share
one interpreter lock, so at 1x their sum must fit in a control period) and the cores the
simulated robot takes at 1x; (4) the walking controller at 1x, a 10 s walk at 0.3 m/s;
(5) the same walk beside a CPU-bound process (on two cores, three processes that each
want a core: the reason tests/test_hardware.py runs on a slowed clock); (6) the 1x walk
over CurveZMQ (hardware.keys, certificates made for the run); (7) the guard at 1x: a
controller whose diagram holds the interpreter lock for 1 s (the damping's latency and
its largest gap at the robot, the guard's, with no other thread of the controller
running); (8) a stranger's twenty 100 MB messages and 100,000-message flood at a
receiving socket (the remote command receiver, ticked every 2 ms): its update times
before and during the attack and its memory growth.
Loop latency: wall time from a state message leaving the bridge to the arrival of the
first command that answers it (`state_seq`), so it includes the controller's tick and
the bridge's 2 ms (robot-clock) polling. Jitter: |interval between commands - nominal|.
Response: the controller's own time from reading a state to sending its command
(RobotLink.response_times); a deadline miss is a response longer than the 2 ms control
period. The walk's faults and safety events say whether the controller kept the robot's
clock (CLOCK_LAG otherwise), and its tracking whether it walked. Prints a Markdown table
(README, "The real robot").
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from smartgait.hardware.protocol import DAMPING
from smartgait.hardware.security import generate_keys
from smartgait.runs import run_stand_on_hardware, run_walk_on_hardware
from smartgait.scenario import load_scenario
from smartgait.testing.bridge_process import bridge_command
from smartgait.testing.endpoints import loopback_hardware_text
from smartgait.testing.message_attack import attack_receiver
from smartgait.testing.stalling_controller import stall_the_controller

SCENARIOS = Path(__file__).resolve().parent / "scenarios"
BUDGET_RATE = 0.4
"""The CPU-budget walk runs on a robot clock this slow, so it keeps the clock on any
machine and its CPU figures are those of a healthy run."""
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

    def walk_beside_a_busy_process(scenario):
        busy = subprocess.Popen([sys.executable, "-c", "while True: pass"])
        try:
            return walk(scenario)
        finally:
            busy.kill()
            busy.wait()

    # 10 s of walking after the 0.6 s stand-up and the hand-over (walking from 1.3 s).
    def walk_text(extra=""):  # fresh endpoints for each run
        rate = "real_time_rate: 1.0" + (f", {extra}" if extra else "")
        return loopback_hardware_text(rate) + "\nduration: 11.3"

    keys_directory = tempfile.TemporaryDirectory(prefix="smartgait-keys-")
    keys = Path(keys_directory.name)
    generate_keys(keys)
    keyed = (
        f"keys: {{robot: '{keys}/robot.key_secret', controller: '{keys}/controller.key_secret'}}"
    )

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
            f"walking controller, {BUDGET_RATE}x, CPU budget",
            SCENARIOS / "hardware_walk.yaml",
            loopback_hardware_text(f"real_time_rate: {BUDGET_RATE}") + "\nduration: 6.0",
            walk,
            ("--window-start", "2.3"),
        ),
        run_case(
            "walking controller, 1x, 10 s at 0.3 m/s",
            SCENARIOS / "hardware_walk.yaml",
            walk_text(),
            walk,
            ("--window-start", "2.3"),
        ),
        run_case(
            "walking controller, 1x, 10 s at 0.3 m/s, beside a CPU-bound process",
            SCENARIOS / "hardware_walk.yaml",
            walk_text(),
            walk_beside_a_busy_process,
            ("--window-start", "2.3"),
        ),
        run_case(
            "walking controller, 1x, 10 s at 0.3 m/s, over CurveZMQ",
            SCENARIOS / "hardware_walk.yaml",
            walk_text(keyed),
            walk,
            ("--window-start", "2.3"),
        ),
    ]
    keys_directory.cleanup()
    stall = stall_the_controller(guard=True, stall=1.0, rate=1.0)
    attack = attack_receiver()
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
    budget = cases[2]
    cpu = budget["controller"]["station"]["cpu_ms_per_tick"]
    period_ms = 1e3 / load_scenario(SCENARIOS / "hardware_walk.yaml").controller.rate
    # The diagram's work is per tick (it scales with the robot's clock), and so is the
    # link's watchdog thread's (it wakes every WATCHDOG_PERIOD of the robot's clock).
    diagram_cores = cpu["diagram_thread"] / period_ms
    link_cores = cpu["link_thread"] / period_ms
    print(
        f"\n| CPU budget (walking at {BUDGET_RATE}x) | controller's diagram thread [ms per "
        f"{period_ms:.0f} ms tick] | controller's link thread [cores at 1x, at most] | cores "
        "needed at 1x: controller (one interpreter lock, at most 1) | cores needed at 1x: "
        "simulated robot |"
    )
    print("| --- | --- | --- | --- | --- |")
    print(
        f"| {budget['name']} | {cpu['diagram_thread']:.2f} | {link_cores:.2f} | "
        f"{diagram_cores + link_cores:.2f} | {budget['robot']['cpu_per_robot_second']:.2f} |"
    )
    print(
        "\n| walk at 1x | response median / p99 / max [ms] | deadline misses (of ticks) | "
        "faults | safety events | failed solves | mean velocity [m/s] | fell |"
    )
    print("| --- | --- | --- | --- | --- | --- | --- | --- |")
    for walked in cases[3:]:
        station, robot = walked["controller"]["station"], walked["robot"]
        response = station["response_ms"]
        faults = sorted({r["code"] for r in station["fault_log"]})
        print(
            f"| {walked['name']} | {_fmt(response['median'])} / {_fmt(response['p99'])} / "
            f"{_fmt(response['max'])} | {int(station['deadline_misses'])} "
            f"(of {response['count']}) | "
            f"{', '.join(faults) or 'none'} | "
            f"{walked['controller']['safety']['events']} | "
            f"{walked['controller']['wbc']['failed_solves']} | "
            f"{robot['mean_velocity_mps'][0]:.3f} | {robot['fell']} |"
        )
    damping = np.array(
        [t for t, mode, _ in stall.received if mode == DAMPING and stall.start < t < stall.end]
    )
    guard = {
        "first_damping_ms": 1e3 * (damping[0] - stall.start) if damping.size else None,
        "largest_gap_ms": 1e3 * float(np.diff(np.r_[damping, stall.end]).max())
        if damping.size
        else None,
        "damping_in_stall": int(damping.size),
        "guard_damping_sent": stall.report["guard_damping_sent"],
    }
    print(
        "\n| guard, 1 s stall holding the interpreter lock, 1x | first damping after the "
        "stall [ms] | largest gap between damping commands [ms] | damping commands in it |"
    )
    print("| --- | --- | --- | --- |")
    print(
        f"| the guard process | {_fmt(guard['first_damping_ms'])} | "
        f"{_fmt(guard['largest_gap_ms'])} | {guard['damping_in_stall']} |"
    )
    print(
        "\n| 20 x 100 MB + 100,000-message flood | update median / max before [ms] | "
        "update median / max during [ms] | memory growth [MB] | messages taken | "
        "teleop's commands after (of 100) |"
    )
    print("| --- | --- | --- | --- | --- | --- |")
    print(
        f"| remote command receiver | {attack['update_ms_normal_median']:.2f} / "
        f"{attack['update_ms_normal_max']:.2f} | {attack['update_ms_attacked_median']:.2f} / "
        f"{attack['update_ms_attacked_max']:.2f} | {attack['memory_growth_mb']:.1f} | "
        f"{attack['attack_messages_taken']} | {attack['legitimate_commands_after']} |"
    )
    if args.metrics:
        args.metrics.parent.mkdir(parents=True, exist_ok=True)
        figures = {"cases": cases, "guard": guard, "attack": attack}
        args.metrics.write_text(json.dumps(figures, indent=2) + "\n")
        print(f"wrote metrics {args.metrics}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
