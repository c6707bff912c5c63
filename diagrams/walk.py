#!/usr/bin/env python3
"""Stand up, then walk the scenario's velocity command (constant, profile or stroll).

    python diagrams/walk.py --scenario diagrams/scenarios/walk_forward.yaml \
        --replay out/walk.html --metrics out/walk.json --gait-plot out/gait.png
    python diagrams/walk.py --scenario diagrams/scenarios/stroll.yaml --replay out/stroll.html
    python diagrams/walk.py --hardware --scenario diagrams/scenarios/hardware_walk.yaml
    python diagrams/walk.py --parallel --replay out/walk.html

Prints the headline figures; --metrics writes all of them (README, "Metrics"). With
--parallel the robot is simulated in a child process while this one runs the controller,
on two cores, each command applied a control tick after the state it answers
(smartgait.runs.cosimulation); the replay is then the child's. With
--hardware the controller drives the robot at ``hardware.*`` (the real one, or
smartgait-bridge started first) and reports what the controller side knows; the robot's
ground truth and replay are then the bridge's (its own --metrics and --replay).
"""

from __future__ import annotations

import sys
from pathlib import Path

from smartgait.hardware.link import LinkFailure
from smartgait.metrics.walk import swing_mask
from smartgait.robot.description import RobotDescription
from smartgait.runs import run_walk, run_walk_on_hardware
from smartgait.runs.cli import (
    make_argument_parser,
    reports_user_errors,
    scenario_from_args,
    write_outputs,
)
from smartgait.runs.lockstep import CosimulationError
from smartgait.scenario import ScenarioError
from smartgait.visualization.gait_plot import plot_gait

SCENARIOS = Path(__file__).resolve().parent / "scenarios"


def _fmt(value, spec: str) -> str:
    return "-" if value is None else format(value, spec)


@reports_user_errors
def main(argv: list[str] | None = None) -> int:
    parser = make_argument_parser(__doc__.splitlines()[0], SCENARIOS / "walk_forward.yaml")
    parser.add_argument(
        "--gait-plot",
        type=Path,
        metavar="FILE.png",
        help="write the gait diagram (legs against time, swing and stance) here",
    )
    parser.add_argument(
        "--hardware",
        action="store_true",
        help="drive the robot over the link (MakeStation(hardware=True)) instead of the sim",
    )
    parser.add_argument(
        "--parallel",
        action="store_true",
        help="co-simulate: the robot in a child process, the controller in this one, in "
        "parallel, each command a control tick after its state",
    )
    args = parser.parse_args(argv)
    scenario = scenario_from_args(args)
    if args.hardware:
        if args.parallel:
            print("error: --parallel is a way to simulate; --hardware drives the robot")
            return 2
        return walk_on_hardware(args, scenario)
    try:
        run = run_walk(scenario, replay_path=args.replay, parallel=args.parallel)
    except ScenarioError as e:
        print(f"error: bad scenario: {e}", file=sys.stderr)
        return 2
    except CosimulationError as e:
        print(f"error: {e}", file=sys.stderr)
        return 3
    m = run.metrics
    v, c = m["mean_velocity_mps"], m["command"]
    period, duty = m["walk"]["period_s"]["mean"], m["walk"]["duty"]["mean"]
    if m["walk"]["walk_start_s"] is None:
        print("never walked: the stand-up did not hand over within the run", file=sys.stderr)
    print(
        f"walked {m['walk']['gait']} (T = {_fmt(period, '.3f')} s, duty "
        f"{_fmt(duty, '.3f')}, period & duty {m['walk']['period_duty']}, "
        f"{m['walk']['swing_trajectory']} swings); fell: {m['fell']}\n"
        f"mean velocity [vx, vy, wz] = [{v[0]:.3f}, {v[1]:.3f}, {v[2]:.3f}] for command "
        f"[{c[0]:.3f}, {c[1]:.3f}, {c[2]:.3f}] (from {m['window_start_s']:.1f} s)\n"
        f"max slip {m['slip']['max_m'] * 1e3:.1f} mm; estimator velocity error "
        f"{m['estimator']['velocity_rms_mps']:.3f} m/s RMS; mean squared torque "
        f"{m['energy']['mean_sq_torque']:.0f} N^2m^2; "
        f"failed QP solves {m['wbc']['failed_solves']}; "
        f"real-time factor {m['realtime_factor']:.2f}"
        + (" (co-simulated)" if args.parallel else "")
    )
    if args.gait_plot:
        robot = RobotDescription.load(scenario.robot)
        times, _ = run.logs["rhythm_vector"]
        plot_gait(
            robot,
            times,
            swing_mask(run.logs, robot.leg_names),
            args.gait_plot,
            title=f"{m['walk']['gait']} gait",
            start=run.walk_start,
        )
        print(f"wrote gait diagram {args.gait_plot}")
    write_outputs(args, m)
    return 1 if m["fell"] else 0


def walk_on_hardware(args, scenario) -> int:
    if args.replay or args.gait_plot:
        print("error: --replay and --gait-plot need the simulation (the bridge has --replay)")
        return 2
    try:
        m = run_walk_on_hardware(scenario).metrics
    except ScenarioError as e:  # a key file that does not fit this side, say
        print(f"error: bad scenario: {e}", file=sys.stderr)
        return 2
    except (ConnectionError, LinkFailure) as e:
        print(f"error: {e}", file=sys.stderr)
        return 3
    v, c, s = m["estimated_velocity_mps"], m["command"], m["station"]
    print(
        f"walked on the robot for {m['sim_time_s']:.2f} s of its clock "
        f"({m['wall_time_s']:.1f} s wall); estimated velocity [{v[0]:.3f}, {v[1]:.3f}, "
        f"{v[2]:.3f}] for command [{c[0]:.3f}, {c[1]:.3f}, {c[2]:.3f}]\n"
        f"safety events {m['safety']['events']} (final mode {m['safety']['final_mode']}); "
        f"states received {s['states_received']:.0f}, malformed {s['states_malformed']:.0f}, "
        f"missed {s['states_missed']:.0f}; commands rejected {s['commands_rejected']:.0f}; "
        f"damping sent {s['damping_sent']:.0f}; largest clock lag "
        f"{1e3 * s['max_clock_lag_s']:.1f} ms"
    )
    write_outputs(args, m)
    return 0 if m["safety"]["final_mode"] == "NORMAL" else 1


if __name__ == "__main__":
    sys.exit(main())
