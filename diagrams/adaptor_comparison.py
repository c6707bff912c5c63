#!/usr/bin/env python3
"""Module C against the periodic gait: the paper's experiments 4.3-4.5, each scenario run
with ``gait.mode`` !Periodic and !Adaptive (one adaptor, one set of weights for all).

    python diagrams/adaptor_comparison.py --metrics out/adaptor.json
    python diagrams/adaptor_comparison.py --quick     # a shorter stroll, fewer kicks and gaps
    python diagrams/adaptor_comparison.py --only drag.60 --replays out/replays

``--only TEXT`` runs only the runs whose name contains TEXT (names as in the metrics,
``<experiment>.<figures...>.<mode>``: ``drag.60.adaptive``, ``kick.stand.0.05.40.periodic``,
``trench.back.0.25.adaptive``, ``stroll.periodic``; a kick ladder or trench ladder cut
short this way reports the largest of the impulses or widths it ran); ``--replays DIR``
writes each run's Meshcat replay to ``DIR/<name>.html`` (about 3-5 MB a run: pick the
runs with ``--only``), ``--gait-plots DIR`` its gait diagram to ``DIR/<name>.png`` (which
legs stand when, from the hand-over on: the paper's Figs. 14, 18 and 19 for the stroll,
the recoveries and the trench).

- ``stroll.<mode>``: 60 s of seeded random commands from lying (diagrams/scenarios/
  stroll.yaml made longer; ``--quick``: as it is, 16 s).
- ``drag.<mode>.<force>``: standing under the walking controller (zero command), the
  front-right foot pulled outward with 30, 60 and 100 N for 0.6 s:
  ``foot_return_error_m`` (the foot's distance from its nominal place under the body at
  the end), ``legs_lifted`` (each leg that lifted after the drag began, with its first
  lift [s]).
- ``kick.<stand|walk>.<duration>.<mode>.max_impulse_ns``: sideways kicks at the centre of
  mass in 5 N s steps, standing (zero command) or walking at 0.3 m/s, lasting 0.05 s or
  0.2 s: the largest impulse of the ladder survived (no fall by the metrics' criteria)
  below the first that felled it; ``first_fall_ns`` that one (None: none did, and the
  largest is only a lower bound).
- ``trench.<forward|back>.<mode>``: a 0.25 m trench known to the controller (0.05 m
  margins), its near edge 0.6 m beyond the feet, crossed forward at 0.4 m/s and backing
  at 0.5 m/s: ``crossed``, ``fell``, ``touchdowns_in_trench`` (inside the virtual
  trench, margins included), ``touchdowns_in_gap``;
  ``trench.widest_gap_m.<forward|back>.<mode>``: the widest gap of a 0.05 m ladder
  crossed cleanly (crossed, no fall, no touch-down in it).
- ``decision_ms`` and ``candidates``: the adaptor's decision time and candidates per
  decision over the adaptive stroll (median, p99 / median, max).

Each run's own figures: ``fell``, ``failed_solves``, ``mean_sq_torque``,
``tracking_error_mps`` (RMS of the velocity less the command), ``lift_offs``,
``max_tilt_rad``. Runs go to a local process pool (``--workers``) or a Dask cluster
(``--dask-scheduler``), with a progress bar.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from build_swing_library import progress  # noqa: E402

from smartgait.metrics.disturbance import dragged_foot_metrics  # noqa: E402
from smartgait.metrics.ground_truth import write_metrics  # noqa: E402
from smartgait.metrics.walk import swing_mask  # noqa: E402
from smartgait.offline.executor import make_executor  # noqa: E402
from smartgait.robot.description import RobotDescription  # noqa: E402
from smartgait.runs import run_walk  # noqa: E402
from smartgait.scenario import load_scenario  # noqa: E402
from smartgait.visualization.gait_plot import plot_gait  # noqa: E402

SCENARIOS = Path(__file__).resolve().parent / "scenarios"
MODES = ("periodic", "adaptive")
STANDING = "initial_pose: {kind: standing}\ncommand: !Constant {velocity: [0.0, 0.0, 0.0]}\n"
WALKING = "initial_pose: {kind: standing}\ncommand: !Constant {velocity: [0.3, 0.0, 0.0]}\n"
DISTURBANCE_AT = 2.5
"""[s] Disturbances come after the stand-up, the hand-over and a settled second."""
KICK_IMPULSES = tuple(float(i) for i in range(5, 85, 5))
"""[N s] The kick ladder (``--quick``: 5, 15, 25). It reaches well past the falls of
both gaits (55-60 N s at most, 2026-12-24): a ladder that ended at 50 N s read 50 for
the 0.2 s pushes that both gaits survived there, and hid that they fall near 55."""
KICK_DURATIONS = (0.05, 0.2)
DRAG_FORCES = (30.0, 60.0, 100.0)
"""[N] outward (to the right of the front-right foot)."""
DRAG_DURATION = 0.6
TRENCH_WIDTHS = (0.15, 0.20, 0.25, 0.30, 0.35, 0.40)
"""[m] The widest-gap ladder (``--quick``: 0.25 only)."""
APPROACH = 0.6
"""[m] The trench's near edge lies this far beyond the leading feet."""
STROLL_DURATION = 60.0


def trench_text(robot: RobotDescription, direction: str, width: float) -> str:
    speed, sign = (0.4, 1.0) if direction == "forward" else (-0.5, -1.0)
    feet = max(abs(x) for x, _ in robot.params.standing.footprint.values())
    centre = sign * (feet + APPROACH + 0.5 * width)
    # The stand-up, hand-over and settle (about 1.6 s), then the walk to the far edge
    # plus a body length, with 30% to spare for the speed ramp and a slower crossing.
    distance = abs(centre) + 0.5 * width + 2 * feet + 0.3
    duration = round(1.6 + 1.3 * distance / abs(speed), 1)
    return (
        f"initial_pose: {{kind: standing}}\nduration: {duration}\n"
        f"command: !Constant {{velocity: [{speed}, 0.0, 0.0]}}\n"
        f"terrain: {{trench: {{center: [{centre:.4f}, 0.0], width: {width}, depth: 0.5}}}}\n"
    )


def tasks(quick: bool) -> list[tuple]:
    """(key, mode, scenario file or None, scenario text) of every run."""
    robot = RobotDescription.load()
    out = []
    stroll = "" if quick else f"duration: {STROLL_DURATION}"
    for mode in MODES:
        out.append((("stroll",), mode, str(SCENARIOS / "stroll.yaml"), stroll))
        for force in DRAG_FORCES:
            drag = (
                f"duration: {DISTURBANCE_AT + DRAG_DURATION + 2.0}\ndisturbances: "
                f"{{foot_drags: [{{leg: FR, start: {DISTURBANCE_AT}, "
                f"end: {DISTURBANCE_AT + DRAG_DURATION}, force: [0.0, {-force}, 0.0]}}]}}"
            )
            out.append((("drag", force), mode, None, STANDING + drag))
        for situation, base in (("stand", STANDING), ("walk", WALKING)):
            for duration in KICK_DURATIONS:
                for impulse in KICK_IMPULSES[:5:2] if quick else KICK_IMPULSES:
                    kick = (
                        f"duration: {DISTURBANCE_AT + 2.0}\ndisturbances: {{body_kicks: [{{"
                        f"time: {DISTURBANCE_AT}, direction: [0.0, 1.0, 0.0], "
                        f"impulse: {impulse}, duration: {duration}}}]}}"
                    )
                    key = ("kick", situation, str(duration), impulse)
                    out.append((key, mode, None, base + kick))
        for direction in ("forward", "back"):
            for width in (0.25,) if quick else TRENCH_WIDTHS:
                text = trench_text(robot, direction, width)
                out.append((("trench", direction, width), mode, None, text))
    return out


def run_trial(task: tuple) -> dict:
    """One run's figures (in a worker process); a run that raises gives ``error`` (and
    counts as a fall), so one bad run never loses the others."""
    try:
        return _run_trial(task)
    except Exception as e:  # noqa: BLE001 - reported in the results, per run
        return {"error": f"{type(e).__name__}: {e}", "fell": True}


def run_name(task: tuple) -> str:
    """The run's name in the metrics and on the command line: its key, then its mode."""
    key, mode = task[0], task[1]
    return ".".join(f"{k:g}" if isinstance(k, float) else str(k) for k in (*key, mode))


def _run_trial(task: tuple) -> dict:
    key, mode, scenario_file, text, *extra = task
    outputs = extra[0] if extra else {}  # "replay", "gait_plot": where to write them
    text = f"{text}\ngait: {{mode: !{mode.capitalize()} {{}}}}"
    scenario = load_scenario(Path(scenario_file) if scenario_file else None, text=text)
    start = time.perf_counter()
    run = run_walk(scenario, replay_path=outputs.get("replay"))
    robot = RobotDescription.load(scenario.robot)
    if outputs.get("gait_plot"):
        times, _ = run.logs["rhythm_vector"]
        mask = swing_mask(run.logs, robot.leg_names)
        plot_gait(
            robot, times, mask, outputs["gait_plot"], title=run_name(task), start=run.walk_start
        )
    m = run.metrics
    figures = {
        "fell": bool(m["fell"]),
        "failed_solves": int(m["wbc"]["failed_solves"]),
        "mean_sq_torque": m["energy"]["mean_sq_torque"],
        "tracking_error_mps": m["walk"]["tracking_rms"]["linear_mps"],
        "lift_offs": m["walk"]["lift_offs"],
        "max_tilt_rad": max(m["max_tilt_rad"].values()),
        "wall_time_s": time.perf_counter() - start,
    }
    if "trench" in m:
        figures.update(m["trench"])
    if "adaptor" in m:
        figures["decision_ms"] = m["adaptor"]["decision_ms"]
        figures["candidates"] = m["adaptor"]["candidates"]
    if key[0] == "drag":
        drag = scenario.disturbances.foot_drags[0]
        figures.update(dragged_foot_metrics(robot, drag, run.record, run.metrics["gait_events"]))
    return figures


def summarize(results: dict) -> dict:
    """The metrics keys of the module docstring from every run's figures."""
    out: dict = {"stroll": {}, "drag": {}, "kick": {}, "trench": {"widest_gap_m": {}}}
    kicks: dict = {}
    for (key, mode), figures in results.items():
        kind = key[0]
        if kind == "stroll":
            out["stroll"][mode] = figures
            if "decision_ms" in figures:
                out["decision_ms"] = figures["decision_ms"]
                out["candidates"] = figures["candidates"]
        elif kind == "drag":
            out["drag"].setdefault(mode, {})[f"{key[1]:g}"] = figures
        elif kind == "kick":
            _, situation, duration, impulse = key
            kicks.setdefault((situation, duration, mode), []).append((impulse, figures["fell"]))
        elif kind == "trench":
            _, direction, width = key
            if width == 0.25:
                out["trench"].setdefault(direction, {})[mode] = figures
    for (situation, duration, mode), ladder in kicks.items():
        # The largest impulse below the first that felled it (a ladder is not always
        # monotone: a lucky survival above a fall does not count).
        largest, first_fall = 0.0, None
        for impulse, fell in sorted(ladder):
            if fell:
                first_fall = impulse
                break
            largest = impulse
        entry = out["kick"].setdefault(situation, {}).setdefault(duration, {})
        # first_fall_ns None: the ladder ended first, and the largest is a lower bound.
        entry[mode] = {"max_impulse_ns": largest, "first_fall_ns": first_fall}
    for direction in ("forward", "back"):
        for mode in MODES:
            ladder = [
                (key, f)
                for (key, m), f in results.items()
                if key[0] == "trench" and key[1] == direction and m == mode
            ]
            if not ladder:  # not run (--only): no figure, rather than a 0 that reads failed
                continue
            clean = [
                key[2]
                for key, f in ladder
                if f["crossed"] and not f["fell"] and f["touchdowns_in_trench"] == 0
            ]
            out["trench"]["widest_gap_m"].setdefault(direction, {})[mode] = max(clean, default=0.0)
    return out


def print_table(summary: dict) -> None:
    def row(name, figures, other=""):
        print(
            f"| {name} | {figures['fell']} | {figures['failed_solves']} | "
            f"{figures['mean_sq_torque']:.0f} | {figures['tracking_error_mps'] or 0:.3f} | "
            f"{figures['lift_offs']} | {figures['max_tilt_rad']:.2f} | {other} |"
        )

    print(
        "| run | fell | failed solves | mean sq torque | tracking error [m/s] | lifts | "
        "max tilt [rad] | other |"
    )
    print("| --- | --- | --- | --- | --- | --- | --- | --- |")
    for mode, figures in summary["stroll"].items():
        row(f"stroll, {mode}", figures)
    for mode, forces in summary["drag"].items():
        for force, figures in forces.items():
            other = f"foot back within {figures['foot_return_error_m']:.3f} m; lifted " + (
                ", ".join(f"{leg} {t:.2f} s" for leg, t in figures["legs_lifted"].items()) or "none"
            )
            row(f"drag {force} N, {mode}", figures, other)
    for direction in ("forward", "back"):
        for mode, figures in summary["trench"].get(direction, {}).items():
            other = (
                f"crossed {figures['crossed']}; touch-downs in the virtual trench "
                f"{figures['touchdowns_in_trench']}, in the gap {figures['touchdowns_in_gap']}"
            )
            row(f"trench 0.25 m {direction}, {mode}", figures, other)
    if summary["kick"]:
        print("\n| largest kick survived [N s] | " + " | ".join(MODES) + " |")
        print("| --- |" + " --- |" * len(MODES))
    for situation, durations in summary["kick"].items():
        for duration, modes in durations.items():
            cells = []
            for m in MODES:
                figures = modes.get(m)
                if figures is None:
                    cells.append("-")
                elif figures["first_fall_ns"] is None:  # survived the whole ladder
                    cells.append(f">= {figures['max_impulse_ns']:g}")
                else:
                    cells.append(
                        f"{figures['max_impulse_ns']:g} (fell at {figures['first_fall_ns']:g})"
                    )
            print(f"| {situation}, {duration} s | " + " | ".join(cells) + " |")
    if summary["trench"]["widest_gap_m"]:
        print(f"\nwidest trench crossed cleanly [m]: {summary['trench']['widest_gap_m']}")
    if "decision_ms" in summary:
        print(
            f"adaptor over the stroll: decision {summary['decision_ms']} ms, "
            f"candidates {summary['candidates']}"
        )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--metrics", type=Path, metavar="FILE.json")
    parser.add_argument("--quick", action="store_true", help="fewer kicks and trench widths")
    parser.add_argument("--workers", type=int, help="local processes (default: all cores)")
    parser.add_argument("--dask-scheduler", help="a Dask scheduler's address instead")
    parser.add_argument("--only", metavar="TEXT", help="only the runs whose name has TEXT")
    parser.add_argument("--replays", type=Path, metavar="DIR", help="a replay per run here")
    parser.add_argument("--gait-plots", type=Path, metavar="DIR", help="a gait diagram per run")
    args = parser.parse_args(argv)
    if args.workers is not None and args.workers < 1:
        parser.error(f"--workers {args.workers}: must be at least 1")
    todo = tasks(args.quick)
    if args.only:
        todo = [task for task in todo if args.only in run_name(task)]
        if not todo:
            parser.error(
                f"--only {args.only!r}: no run's name contains it (names look like "
                "drag.60.adaptive, kick.stand.0.05.40.periodic, trench.back.0.25.adaptive)"
            )
    for directory in (args.replays, args.gait_plots):
        if directory:
            directory.mkdir(parents=True, exist_ok=True)

    def outputs(task):
        name = run_name(task)
        return {
            "replay": args.replays / f"{name}.html" if args.replays else None,
            "gait_plot": args.gait_plots / f"{name}.png" if args.gait_plots else None,
        }

    todo = [(*task, outputs(task)) for task in todo]
    executor = make_executor(args.dask_scheduler, args.workers)
    results = {}
    stream = progress(executor.map_unordered(run_trial, todo), len(todo), "runs")
    for task, figures in stream:
        results[(task[0], task[1])] = figures
    if hasattr(executor, "close"):
        executor.close()
    errors = {run_name((k, m)): f["error"] for (k, m), f in results.items() if "error" in f}
    # A failed run stays in a kick ladder as a fall; elsewhere it has no figures to show.
    for key, mode in [k for k, f in results.items() if "error" in f and k[0][0] != "kick"]:
        del results[(key, mode)]
    summary = summarize(results)
    summary["errors"] = errors
    if args.metrics:  # written first: a table that fails to print loses nothing
        write_metrics(summary, args.metrics)
        print(f"wrote {args.metrics}")
    print_table(summary)
    for name, error in errors.items():
        print(f"run {name} failed: {error}", file=sys.stderr)
    return 1 if errors else 0


if __name__ == "__main__":
    sys.exit(main())
