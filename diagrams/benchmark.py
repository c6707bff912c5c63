#!/usr/bin/env python3
"""Speed figures, measured side by side in one run (this machine is noisy: compare the
ratios, not the absolute numbers, across machines).

    python diagrams/benchmark.py --metrics out/benchmark.json

- WBC time per tick (median and 99th percentile) while walking;
- closed-loop real-time factor of a 10 s walk (diagrams/scenarios/walk_forward.yaml);
- plant-only real-time factor of the same 10 s: the station with only the stand-up
  controller holding the stance, i.e. the cost of the physics itself.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from smartgait.messages import WbcStatus
from smartgait.metrics import write_metrics
from smartgait.scenario import load_scenario
from smartgait.standing import run_stand
from smartgait.walking import run_walk

SCENARIOS = Path(__file__).resolve().parent / "scenarios"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=10.0, help="simulated seconds")
    parser.add_argument("--metrics", type=Path, metavar="FILE.json")
    args = parser.parse_args(argv)

    walk_scenario = load_scenario(
        filename=SCENARIOS / "walk_forward.yaml", text=f"duration: {args.duration}"
    )
    walk = run_walk(walk_scenario)
    times, status = walk.logs["wbc_status"]
    walking = times >= walk.walk_start
    # One sample per control tick: the status holds the last tick's solve time.
    period = 1.0 / walk_scenario.controller.rate
    solve_time = WbcStatus.get_fields().index("solve_time_s")
    ticks = status[walking][:: max(1, round(period / (times[1] - times[0]))), solve_time] * 1e3
    plant_only = run_stand(
        load_scenario(text=f"initial_pose: {{kind: standing}}\nduration: {args.duration}")
    )
    figures = {
        "wbc_tick_ms": {
            "median": float(np.median(ticks)),
            "p99": float(np.percentile(ticks, 99)),
            "ticks": int(len(ticks)),
        },
        "realtime_factor": {
            "closed_loop": walk.metrics["realtime_factor"],
            "plant_only": plant_only.metrics["realtime_factor"],
        },
        "sim_time_s": args.duration,
        "walk_failed_solves": walk.metrics["wbc"]["failed_solves"],
    }
    print("| figure | value |\n| --- | --- |")
    print(f"| WBC tick, median | {figures['wbc_tick_ms']['median']:.2f} ms |")
    print(f"| WBC tick, 99th percentile | {figures['wbc_tick_ms']['p99']:.2f} ms |")
    print(
        f"| real-time factor, closed loop ({args.duration:.0f} s walk) | "
        f"{figures['realtime_factor']['closed_loop']:.2f} |"
    )
    print(
        f"| real-time factor, plant only (same {args.duration:.0f} s) | "
        f"{figures['realtime_factor']['plant_only']:.2f} |"
    )
    if args.metrics:
        write_metrics(figures, args.metrics)
        print(f"wrote {args.metrics}")
    else:
        print(json.dumps(figures))
    return 0


if __name__ == "__main__":
    sys.exit(main())
