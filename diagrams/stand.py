#!/usr/bin/env python3
"""Stand the robot up, hold the stance, optionally take a kick.

    python diagrams/stand.py --replay out/stand.html --metrics out/stand.json
    python diagrams/stand.py --scenario diagrams/scenarios/stand_kick.yaml
    python diagrams/stand.py --kick 8 --scenario-text "initial_pose: {kind: hanging}"

Prints the headline figures; --metrics writes all of them (README, "Metrics").
"""

from __future__ import annotations

import sys
from pathlib import Path

from smartgait.control.standup_plan import planned_standup_duration
from smartgait.robot.description import RobotDescription
from smartgait.runs import run_stand
from smartgait.runs.cli import (
    make_argument_parser,
    reports_user_errors,
    scenario_from_args,
    write_outputs,
)
from smartgait.scenario import BodyKick

SCENARIOS = Path(__file__).resolve().parent / "scenarios"
KICK_DELAY = 1.0
"""A --kick lands this long after the stand-up has finished (on flat ground) [s]."""


@reports_user_errors
def main(argv: list[str] | None = None) -> int:
    parser = make_argument_parser(__doc__.splitlines()[0], SCENARIOS / "stand.yaml")
    parser.add_argument(
        "--kick",
        type=float,
        metavar="N_S",
        help="add a sideways (+y) kick of this impulse [N s], 1 s after standing up "
        "(the run is lengthened to show the recovery)",
    )
    args = parser.parse_args(argv)
    scenario = scenario_from_args(args)
    if args.kick is not None:
        robot = RobotDescription.load(scenario.robot)
        kick_time = planned_standup_duration(robot, scenario.initial_pose.kind) + KICK_DELAY
        scenario.disturbances.body_kicks.append(
            BodyKick(time=kick_time, direction=[0.0, 1.0, 0.0], impulse=args.kick)
        )
        scenario.duration = max(scenario.duration, kick_time + 2.0)
    run = run_stand(scenario, replay_path=args.replay)
    m = run.metrics
    standup = m["standup"]
    if standup["completed"]:
        outcome = f"stood up level ({standup['plan']} plan) in {standup['duration_s']:.2f} s"
    elif standup["failure"]:
        outcome = f"could not stand up level ({standup['plan']} plan): {standup['failure']}"
    else:
        outcome = f"still standing up ({standup['plan']} plan) at the end of the run"
    tilt = standup["final_tilt_rad"]
    print(
        f"{outcome}; fell: {m['fell']}; height above the feet "
        f"{standup['height_above_feet_m']:.3f} m (stance {standup['stance_height_m']:.3f}, "
        f"nominal {m['body_height']['nominal_m']:.3f}); roll {tilt['roll']:.4f}, pitch "
        f"{tilt['pitch']:.4f} rad; max slip {m['slip']['max_m'] * 1e3:.1f} mm; "
        f"real-time factor {m['realtime_factor']:.2f}"
    )
    write_outputs(args, m)
    return 1 if m["fell"] or standup["failure"] else 0


if __name__ == "__main__":
    sys.exit(main())
