#!/usr/bin/env python3
"""Experiment 4.1: cycloid vs symmetric polynomial vs optimized swing trajectories.

    python diagrams/swing_comparison.py --metrics out/swing.json --plots out/swing

Offline (same end conditions, the back-right leg): J_sw and mean |tau| over the swing at
several speeds. Closed loop: tripod walks at 0.3 m/s (T = 0.7 s, duty 0.55) with each
trajectory; mean |tau| of the back-right leg's motors during its swings. Both normalized
to cycloid = 100 (the paper's Table 1: 100 / 86.33 / 81.96). Plots: the three paths in
the WCS (Fig. 4 style) and joint speeds and torques against tip position (Fig. 11 style).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from smartgait.metrics import write_metrics  # noqa: E402
from smartgait.robot.description import RobotDescription  # noqa: E402
from smartgait.runs import run_walk  # noqa: E402
from smartgait.scenario import load_scenario  # noqa: E402
from smartgait.swing.comparison import KINDS, curves_for_plot, offline_comparison  # noqa: E402

SCENARIOS = Path(__file__).resolve().parent / "scenarios"
LEG = "BR"
SPEED = 0.3


def plot(robot, scenario, directory: Path) -> list[Path]:
    gait = scenario.gait
    period, duty = gait.period_duty.period, gait.period_duty.duty  # a !Fixed pair
    swing_time = (1 - duty) * period
    data = curves_for_plot(robot, LEG, SPEED, swing_time, duty * period, gait.step_height)
    directory.mkdir(parents=True, exist_ok=True)
    fig = plt.figure(figsize=(7, 5))
    ax = fig.add_subplot(projection="3d")
    for kind in KINDS:
        path = data[kind]["path"]
        ax.plot(path[:, 0], path[:, 1], path[:, 2], label=kind)
    # Equal scales: the lateral axis would otherwise zoom a sub-millimetre wobble up.
    middle = data["cycloid"]["path"].mean(axis=0)
    ax.set_ylim(middle[1] - 0.1, middle[1] + 0.1)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.set_title(f"{LEG} swing at {SPEED} m/s, body frame moving with the robot")
    ax.legend()
    paths = [directory / "swing_paths.png"]
    fig.savefig(paths[0], dpi=110)
    plt.close(fig)
    fig, axes = plt.subplots(2, 3, figsize=(12, 6), sharex=True)
    for kind in KINDS:
        tip = data[kind]["path"][:, 0]
        for j, joint in enumerate(("hip", "thigh", "shank")):
            axes[0, j].plot(tip, data[kind]["qdot"][:, j], label=kind)
            axes[1, j].plot(tip, data[kind]["tau"][:, j], label=kind)
            axes[0, j].set_title(f"{LEG}_{joint}")
    axes[0, 0].set_ylabel("joint speed [rad/s]")
    axes[1, 0].set_ylabel("joint torque [N m]")
    for ax in axes[1]:
        ax.set_xlabel("tip x [m]")
    axes[0, 0].legend()
    fig.tight_layout()
    paths.append(directory / "swing_joints.png")
    fig.savefig(paths[1], dpi=110)
    plt.close(fig)
    return paths


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--metrics", type=Path, metavar="FILE.json")
    parser.add_argument("--plots", type=Path, metavar="DIR", help="write the figures here")
    parser.add_argument("--speeds", type=float, nargs="+", default=[0.1, 0.2, 0.3, 0.4])
    parser.add_argument("--duration", type=float, default=7.1, help="each walk [s]")
    parser.add_argument("--skip-closed-loop", action="store_true")
    args = parser.parse_args(argv)

    base = load_scenario(
        filename=SCENARIOS / "walk_forward.yaml", text=f"duration: {args.duration}"
    )
    robot = RobotDescription.load(base.robot)
    gait = base.gait
    period, duty = gait.period_duty.period, gait.period_duty.duty  # a !Fixed pair
    swing_time, stance_time = (1 - duty) * period, duty * period
    offline = offline_comparison(robot, LEG, args.speeds, swing_time, stance_time, gait.step_height)
    figures = {
        "offline_by_speed": offline,
        "offline": {k: {"relative_pct": offline[f"{SPEED:.2f}"][k]["relative_pct"]} for k in KINDS},
    }
    print(
        f"offline, {LEG}, T_sw = {swing_time:.3f} s, T_c = {stance_time:.3f} s "
        "(mean |tau| over the swing, cycloid = 100; J_sw relative in brackets):"
    )
    for speed, row in offline.items():
        cells = "  ".join(
            f"{k} {row[k]['relative_pct']:6.2f} ({row[k]['J_sw_relative_pct']:.1f})" for k in KINDS
        )
        print(
            f"  {speed} m/s: {cells}  out of plane {row['out_of_plane_m'] * 1e3:.1f} mm  "
            f"solve {row['solve_time_s']:.2f} s"
        )
    if not args.skip_closed_loop:
        closed = {}
        for kind in KINDS:
            scenario = load_scenario(
                filename=SCENARIOS / "walk_forward.yaml",
                text=f"duration: {args.duration}\ngait: {{swing_trajectory: !{kind.title()} {{}}}}",
            )
            run = run_walk(scenario)
            m = run.metrics
            closed[kind] = {
                "mean_abs_torque_swing_nm": m["energy"]["mean_abs_torque_swing_per_leg"][LEG],
                "mean_velocity_mps": m["mean_velocity_mps"],
                "fell": m["fell"],
                "mean_sq_torque": m["energy"]["mean_sq_torque"],
                "library_fallback_share": m["walk"]["library_fallback_share"],
            }
        reference = closed["cycloid"]["mean_abs_torque_swing_nm"]
        for kind in KINDS:
            closed[kind]["relative_pct"] = (
                100 * closed[kind]["mean_abs_torque_swing_nm"] / reference
            )
        figures["closed_loop"] = closed
        print(f"closed loop, tripod at {SPEED} m/s, {LEG} motors during swing (cycloid = 100):")
        for kind in KINDS:
            c = closed[kind]
            print(
                f"  {kind:10s} {c['relative_pct']:6.2f}  ({c['mean_abs_torque_swing_nm']:.3f} N m,"
                f" vx {c['mean_velocity_mps'][0]:.3f} m/s, fell {c['fell']})"
            )
    if args.plots:
        for path in plot(robot, base, args.plots):
            print(f"wrote {path}")
    if args.metrics:
        write_metrics(figures, args.metrics)
        print(f"wrote {args.metrics}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
