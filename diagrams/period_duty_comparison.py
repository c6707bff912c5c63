#!/usr/bin/env python3
"""Experiment 4.2: a varying-velocity walk with a fixed period & duty vs the module B table.

    python diagrams/period_duty_comparison.py --metrics out/period_duty.json --plots out/pd

The profile (diagrams/scenarios/period_duty_profile.yaml) is walked twice with the same
swing library: fixed T = 0.7 s, duty 0.52 (the paper's control group), and the optimized
table. Mean squared joint torque over the walk and its reduction in percent; plots in the
style of Fig. 13 (velocity, period and duty, gait cycle, torque squared against time).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from smartgait.messages import (
    ANGULAR_VELOCITY,
    LINEAR_VELOCITY,
    rhythm_vector_view,  # noqa: E402
)
from smartgait.messages import column as logged  # noqa: E402
from smartgait.metrics import write_metrics  # noqa: E402
from smartgait.metrics.walk import swing_mask  # noqa: E402
from smartgait.robot.description import RobotDescription  # noqa: E402
from smartgait.runs import run_walk  # noqa: E402
from smartgait.scenario import load_scenario  # noqa: E402
from smartgait.visualization.gait_plot import stance_intervals  # noqa: E402

SCENARIOS = Path(__file__).resolve().parent / "scenarios"
FIXED = "gait: {period_duty: !Fixed {period: 0.7, duty: 0.52}}"


def walk_metrics(run) -> dict:
    walking = run.record.time >= run.walk_start
    torque_sq = np.sum(run.record.torque[walking] ** 2, axis=1)
    return {
        "mean_sq_torque": float(torque_sq.mean()),
        "fell": run.metrics["fell"],
        "period_s": run.metrics["walk"]["period_s"],
        "duty": run.metrics["walk"]["duty"],
        "failed_solves": run.metrics["wbc"]["failed_solves"],
    }


def plot(robot, runs: dict, path: Path) -> Path:
    fig, axes = plt.subplots(4, 2, figsize=(13, 10), sharex=True)
    for column, (name, run) in enumerate(runs.items()):
        t0 = run.walk_start
        times, estimate = run.logs["body_state_estimate"]
        keep = times >= t0
        ax = axes[0, column]
        velocity = estimate[keep][:, LINEAR_VELOCITY]
        ax.plot(times[keep], velocity[:, 0], label="vx")
        ax.plot(times[keep], velocity[:, 1], label="vy")
        ax.plot(times[keep], estimate[keep][:, ANGULAR_VELOCITY][:, 2], label="yaw rate")
        ax.set_title(f"{name}: estimated velocity [m/s, rad/s]")
        ax.legend(loc="upper right")
        rt, rhythm = run.logs["rhythm_vector"]
        view = rhythm_vector_view(robot.leg_names)
        swinging = swing_mask(run.logs, robot.leg_names)
        n = len(robot.leg_names)
        ax = axes[1, column]
        ax.plot(rt[rt >= t0], logged(rhythm, view, "period")[rt >= t0], label="period [s]")
        ax.plot(rt[rt >= t0], logged(rhythm, view, "duty")[rt >= t0], label="duty")
        ax.set_title("period & duty")
        ax.legend(loc="upper right")
        ax = axes[2, column]
        for row, leg in enumerate(robot.leg_names):
            color = robot.params.tripod_colors.get(robot.params.tripod_of(leg), [0.5] * 4)
            bars = stance_intervals(rt[rt >= t0], swinging[rt >= t0, row])
            ax.broken_barh(bars, (row - 0.4, 0.8), facecolors=color[:3])
        ax.set_yticks(range(n), robot.leg_names)
        ax.invert_yaxis()
        ax.set_title("gait cycle (coloured: stance)")
        ax = axes[3, column]
        walking = run.record.time >= t0
        sq = np.sum(run.record.torque[walking] ** 2, axis=1)
        ax.plot(run.record.time[walking], sq, linewidth=0.5, label="sum of tau^2")
        ax.plot(
            run.record.time[walking],
            np.cumsum(sq) / np.arange(1, len(sq) + 1),
            label="running mean",
        )
        ax.set_title("torque squared [N^2 m^2]")
        ax.set_xlabel("time [s]")
        ax.legend(loc="upper right")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--metrics", type=Path, metavar="FILE.json")
    parser.add_argument("--plots", type=Path, metavar="DIR")
    parser.add_argument("--scenario", type=Path, default=SCENARIOS / "period_duty_profile.yaml")
    args = parser.parse_args(argv)
    runs = {
        "fixed": run_walk(load_scenario(filename=args.scenario, text=FIXED)),
        "optimized": run_walk(load_scenario(filename=args.scenario)),
    }
    figures = {name: walk_metrics(run) for name, run in runs.items()}
    fixed, optimized = figures["fixed"]["mean_sq_torque"], figures["optimized"]["mean_sq_torque"]
    figures["reduction_pct"] = 100.0 * (fixed - optimized) / fixed
    for name in runs:
        f = figures[name]
        print(
            f"{name:9s} mean squared torque {f['mean_sq_torque']:8.1f} N^2m^2; period "
            f"{f['period_s']['min']:.2f}-{f['period_s']['max']:.2f} s, duty "
            f"{f['duty']['min']:.3f}-{f['duty']['max']:.3f}; fell {f['fell']}"
        )
    print(f"reduction {figures['reduction_pct']:.1f}% (the paper: 15.9%)")
    if args.plots:
        robot = RobotDescription.load(load_scenario(filename=args.scenario).robot)
        print(f"wrote {plot(robot, runs, args.plots / 'period_duty_comparison.png')}")
    if args.metrics:
        write_metrics(figures, args.metrics)
        print(f"wrote {args.metrics}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
