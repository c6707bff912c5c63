#!/usr/bin/env python3
"""Module C against the periodic gait: the paper's experiments 4.3-4.5, each scenario run
with ``gait.mode`` !Periodic and !Adaptive (one adaptor, one set of weights for all).

    python diagrams/adaptor_comparison.py --metrics out/adaptor.json
    python diagrams/adaptor_comparison.py --quick          # fewer kicks and trench widths

- ``stroll.<mode>``: diagrams/scenarios/stroll.yaml (seeded random commands, from lying).
- ``drag.<mode>``: standing under the walking controller (zero command), the front-right
  foot pulled outward with 40 N for 0.5 s.
- ``kick.<stand|walk>.<duration>.<mode>.max_impulse_ns``: sideways kicks of rising
  impulse on the body, standing (zero command) or walking at 0.3 m/s, lasting 0.05 s or
  0.2 s: the largest impulse of the ladder the robot took without falling.
- ``trench.<forward|back>.<mode>``: a 0.25 m trench known to the controller, crossed
  forward at 0.4 m/s and backing at 0.5 m/s: ``crossed``, ``fell``,
  ``touchdowns_in_trench``; ``trench.widest_gap_m.<mode>``: the widest of a ladder of
  widths crossed forward cleanly (crossed, no fall, no touch-down in it).
- ``decision_ms``: the adaptor's decision time over the stroll (median, p99).

Each run's own figures: ``fell``, ``failed_solves``, ``mean_sq_torque``,
``tracking_rms_mps``, ``lift_offs``, ``max_tilt_rad``. Runs go to a local process pool
(``--workers``) or a Dask cluster (``--dask-scheduler``), with a progress bar.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from build_swing_library import progress  # noqa: E402

from smartgait.control.static_support import make_control_plant  # noqa: E402
from smartgait.metrics.ground_truth import write_metrics  # noqa: E402
from smartgait.metrics.terrain import feet_positions  # noqa: E402
from smartgait.offline.executor import make_executor  # noqa: E402
from smartgait.robot.description import RobotDescription  # noqa: E402
from smartgait.runs import run_walk  # noqa: E402
from smartgait.scenario import load_scenario  # noqa: E402

SCENARIOS = Path(__file__).resolve().parent / "scenarios"
MODES = ("periodic", "adaptive")
STANDING = "initial_pose: {kind: standing}\ncommand: !Constant {velocity: [0.0, 0.0, 0.0]}\n"
WALKING = "initial_pose: {kind: standing}\ncommand: !Constant {velocity: [0.3, 0.0, 0.0]}\n"
DISTURBANCE_AT = 2.5
"""[s] Disturbances come after the stand-up, the hand-over and a settled second."""
KICK_IMPULSES = (6.0, 10.0, 14.0, 18.0, 22.0)
"""[N s] The kick ladder (``--quick``: the first three)."""
KICK_DURATIONS = (0.05, 0.2)
TRENCH_WIDTHS = (0.15, 0.20, 0.25, 0.30)
"""[m] The widest-gap ladder (``--quick``: 0.25 only)."""
TRENCH = "terrain: {{trench: {{center: [{x}, 0.0], width: {w}, depth: 0.5}}}}\n"


def trench_text(direction: str, width: float) -> str:
    speed, x = (0.4, 1.0) if direction == "forward" else (-0.5, -1.0)
    return (
        "initial_pose: {kind: standing}\nduration: 9.1\n"
        f"command: !Constant {{velocity: [{speed}, 0.0, 0.0]}}\n" + TRENCH.format(x=x, w=width)
    )


def tasks(quick: bool) -> list[tuple]:
    """(key, mode, scenario file or None, scenario text) of every run."""
    out = []
    for mode in MODES:
        out.append((("stroll",), mode, str(SCENARIOS / "stroll.yaml"), ""))
        drag = (
            f"duration: {DISTURBANCE_AT + 2.5}\ndisturbances: {{foot_drags: [{{leg: FR, "
            f"start: {DISTURBANCE_AT}, end: {DISTURBANCE_AT + 0.5}, force: [0.0, -40.0, 0.0]}}]}}"
        )
        out.append((("drag",), mode, None, STANDING + drag))
        for situation, base in (("stand", STANDING), ("walk", WALKING)):
            for duration in KICK_DURATIONS:
                for impulse in KICK_IMPULSES[: 3 if quick else None]:
                    kick = (
                        f"duration: {DISTURBANCE_AT + 2.0}\ndisturbances: {{body_kicks: [{{"
                        f"time: {DISTURBANCE_AT}, direction: [0.0, 1.0, 0.0], "
                        f"impulse: {impulse}, duration: {duration}}}]}}"
                    )
                    key = ("kick", situation, str(duration), impulse)
                    out.append((key, mode, None, base + kick))
        for direction in ("forward", "back"):
            out.append((("trench", direction), mode, None, trench_text(direction, 0.25)))
        for width in (0.25,) if quick else TRENCH_WIDTHS:
            if width != 0.25:
                out.append((("gap", width), mode, None, trench_text("forward", width)))
    return out


def run_trial(task: tuple) -> dict:
    """One run's figures (in a worker process)."""
    key, mode, scenario_file, text = task
    text = f"{text}\ngait: {{mode: !{mode.capitalize()} {{}}}}"
    scenario = load_scenario(Path(scenario_file) if scenario_file else None, text=text)
    start = time.perf_counter()
    run = run_walk(scenario)
    m = run.metrics
    figures = {
        "fell": bool(m["fell"]),
        "failed_solves": int(m["wbc"]["failed_solves"]),
        "mean_sq_torque": m["energy"]["mean_sq_torque"],
        "tracking_rms_mps": m["walk"]["tracking_rms"]["linear_mps"],
        "lift_offs": m["walk"]["lift_offs"],
        "max_tilt_rad": max(m["max_tilt_rad"].values()),
        "wall_time_s": time.perf_counter() - start,
    }
    if "trench" in m:
        figures.update(m["trench"])
    if "adaptor" in m:
        figures["decision_ms"] = m["adaptor"]["decision_ms"]
    if key[0] == "drag":
        figures.update(dragged_foot(scenario, run))
    return figures


def dragged_foot(scenario, run) -> dict:
    """How far the dragged foot ended from its nominal place under the body (body frame,
    horizontal) [m], and whether the leg stepped after the drag began."""
    robot = RobotDescription.load(scenario.robot)
    drag = scenario.disturbances.foot_drags[0]
    i = robot.leg_index(drag.leg)
    record = run.record
    feet = feet_positions(make_control_plant(robot), robot, record)
    body = record.state[-1]
    w, x, y, z = body[:4]
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    offset = feet[-1, i, :2] - body[4:6]
    c, s = math.cos(yaw), math.sin(yaw)
    local = np.array([c * offset[0] + s * offset[1], -s * offset[0] + c * offset[1]])
    nominal = np.asarray(robot.params.standing.footprint[drag.leg], float)
    lifts = [t for t in run.metrics["gait_events"][drag.leg]["lift_off_s"] if t >= drag.start]
    return {
        "dragged_foot_offset_m": float(np.linalg.norm(local - nominal)),
        "dragged_leg_stepped": bool(lifts),
    }


def summarize(results: dict) -> dict:
    """The metrics keys of the module docstring from every run's figures."""
    out: dict = {}
    kicks: dict = {}
    for (key, mode), figures in results.items():
        kind = key[0]
        if kind == "stroll":
            out.setdefault("stroll", {})[mode] = figures
            if "decision_ms" in figures:
                out["decision_ms"] = figures["decision_ms"]
        elif kind == "drag":
            out.setdefault("drag", {})[mode] = figures
        elif kind == "kick":
            _, situation, duration, impulse = key
            kicks.setdefault((situation, duration, mode), []).append((impulse, figures["fell"]))
        elif kind == "trench":
            out.setdefault("trench", {}).setdefault(key[1], {})[mode] = figures
    for (situation, duration, mode), ladder in kicks.items():
        survived = [impulse for impulse, fell in sorted(ladder) if not fell]
        entry = out.setdefault("kick", {}).setdefault(situation, {}).setdefault(duration, {})
        entry[mode] = {"max_impulse_ns": max(survived) if survived else 0.0}
    for mode in MODES:
        clean = [
            key[1] if key[0] == "gap" else 0.25
            for (key, m), f in results.items()
            if m == mode
            and (key[0] == "gap" or key == ("trench", "forward"))
            and f["crossed"]
            and not f["fell"]
            and f["touchdowns_in_trench"] == 0
        ]
        out.setdefault("trench", {}).setdefault("widest_gap_m", {})[mode] = max(clean, default=0.0)
    return out


def print_table(summary: dict) -> None:
    def row(name, figures):
        print(
            f"| {name} | {figures['fell']} | {figures['failed_solves']} | "
            f"{figures['mean_sq_torque']:.0f} | {figures['tracking_rms_mps'] or 0:.3f} | "
            f"{figures['lift_offs']} | {figures['max_tilt_rad']:.2f} |"
        )

    print("| run | fell | failed solves | mean sq torque | tracking RMS [m/s] | lifts | max tilt |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for group in ("stroll", "drag"):
        for mode, figures in summary.get(group, {}).items():
            row(f"{group}, {mode}", figures)
    for direction in ("forward", "back"):
        for mode, figures in summary["trench"].get(direction, {}).items():
            row(f"trench {direction}, {mode}", figures)
            print(
                f"|   crossed {figures['crossed']}, touch-downs in the trench "
                f"{figures['touchdowns_in_trench']} | | | | | | |"
            )
    print("\n| kick | " + " | ".join(MODES) + " |\n| --- |" + " --- |" * len(MODES))
    for situation, durations in summary.get("kick", {}).items():
        for duration, modes in durations.items():
            print(
                f"| {situation}, {duration} s: largest impulse survived [N s] | "
                + " | ".join(f"{modes.get(m, {}).get('max_impulse_ns', '-')}" for m in MODES)
                + " |"
            )
    print(f"\nwidest trench crossed cleanly [m]: {summary['trench']['widest_gap_m']}")
    if "decision_ms" in summary:
        print(f"adaptor decision time over the stroll [ms]: {summary['decision_ms']}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--metrics", type=Path, metavar="FILE.json")
    parser.add_argument("--quick", action="store_true", help="fewer kicks and trench widths")
    parser.add_argument("--workers", type=int, help="local processes (default: all cores)")
    parser.add_argument("--dask-scheduler", help="a Dask scheduler's address instead")
    args = parser.parse_args(argv)
    if args.workers is not None and args.workers < 1:
        parser.error(f"--workers {args.workers}: must be at least 1")
    todo = tasks(args.quick)
    executor = make_executor(args.dask_scheduler, args.workers)
    results = {}
    stream = progress(executor.map_unordered(run_trial, todo), len(todo), "runs")
    for task, figures in stream:
        results[(task[0], task[1])] = figures
    if hasattr(executor, "close"):
        executor.close()
    summary = summarize(results)
    print_table(summary)
    if args.metrics:
        write_metrics(summary, args.metrics)
        print(f"wrote {args.metrics}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
