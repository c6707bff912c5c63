#!/usr/bin/env python3
"""Stand up, then walk the scenario's velocity command (constant, profile or stroll).

    python diagrams/walk.py --scenario diagrams/scenarios/walk_forward.yaml \
        --replay out/walk.html --metrics out/walk.json --gait-plot out/gait.png
    python diagrams/walk.py --scenario diagrams/scenarios/stroll.yaml --replay out/stroll.html

Prints the headline figures; --metrics writes all of them (README, "Metrics").
"""

from __future__ import annotations

import sys
from pathlib import Path

from smartgait.cli import make_argument_parser, scenario_from_args, write_outputs
from smartgait.robot.description import RobotDescription
from smartgait.visualization.gait_plot import plot_gait
from smartgait.walking import run_walk

SCENARIOS = Path(__file__).resolve().parent / "scenarios"


def main(argv: list[str] | None = None) -> int:
    parser = make_argument_parser(__doc__.splitlines()[0], SCENARIOS / "walk_forward.yaml")
    parser.add_argument(
        "--gait-plot",
        type=Path,
        metavar="FILE.png",
        help="write the gait diagram (legs against time, swing and stance) here",
    )
    args = parser.parse_args(argv)
    scenario = scenario_from_args(args)
    run = run_walk(scenario, replay_path=args.replay)
    m = run.metrics
    v, c = m["mean_velocity_mps"], m["command"]
    print(
        f"walked {m['walk']['gait']} (T = {m['walk']['period_s']['mean']:.3f} s, duty "
        f"{m['walk']['duty']['mean']:.3f}, period & duty {m['walk']['period_duty']}, "
        f"{m['walk']['swing_trajectory']} swings); fell: {m['fell']}\n"
        f"mean velocity [vx, vy, wz] = [{v[0]:.3f}, {v[1]:.3f}, {v[2]:.3f}] for command "
        f"[{c[0]:.3f}, {c[1]:.3f}, {c[2]:.3f}] (from {m['window_start_s']:.1f} s)\n"
        f"max slip {m['slip']['max_m'] * 1e3:.1f} mm; estimator velocity error "
        f"{m['estimator']['velocity_rms_mps']:.3f} m/s RMS; mean squared torque "
        f"{m['energy']['mean_sq_torque']:.0f} N^2m^2; "
        f"failed QP solves {m['wbc']['failed_solves']}; "
        f"real-time factor {m['realtime_factor']:.2f}"
    )
    if args.gait_plot:
        robot = RobotDescription.load(scenario.robot)
        times, rhythm = run.logs["rhythm"]
        plot_gait(
            robot,
            times,
            rhythm[:, : len(robot.leg_names)] > 0.5,
            args.gait_plot,
            title=f"{m['walk']['gait']} gait",
            start=run.timing.walk_start,
        )
        print(f"wrote gait diagram {args.gait_plot}")
    write_outputs(args, m)
    return 1 if m["fell"] else 0


if __name__ == "__main__":
    sys.exit(main())
