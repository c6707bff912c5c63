#!/usr/bin/env python3
"""Build module B's period & duty table: the walking cost over a (T, duty) grid per speed,
the refined optimum and its 1% region, stored beside the robot model.

    python diagrams/build_period_duty_table.py --plots out/cycle
    python diagrams/build_period_duty_table.py --speeds 0.3 --output /tmp/t.json
    python diagrams/build_period_duty_table.py --dask-scheduler tcp://10.0.0.5:8786

Needs the robot's swing library (diagrams/build_swing_library.py). Prints the optimum per
speed and the build time; --plots writes the cost maps (Fig. 7) and the optimum against
speed (Fig. 8).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from build_swing_library import progress  # noqa: E402

from smartgait.cycle.plots import plot_cost_maps, plot_optimum_vs_speed  # noqa: E402
from smartgait.cycle.table import (  # noqa: E402
    PeriodDutyGrid,
    PeriodDutyTable,
    _walking_cost,
    cell_tasks,
    evaluate_cell,
    save_table,
    summarize,
)
from smartgait.offline.executor import make_executor  # noqa: E402
from smartgait.robot.description import DEFAULT_ROBOT, RobotDescription  # noqa: E402


def build(
    robot_location: str,
    grid: PeriodDutyGrid,
    *,
    workers=None,
    dask_scheduler=None,
    show_progress=True,
) -> dict:
    tasks = cell_tasks(robot_location, grid)
    executor = make_executor(dask_scheduler, workers)
    start = time.perf_counter()
    stream = executor.map_unordered(evaluate_cell, tasks)
    if show_progress:
        stream = progress(stream, len(tasks), f"period & duty maps ({executor.description})")
    cells = [result for _, result in stream]
    if hasattr(executor, "close"):
        executor.close()
    maps_time = time.perf_counter() - start
    robot = RobotDescription.load(robot_location)
    table = summarize(
        robot,
        grid,
        cells,
        _walking_cost(robot_location),
        {"maps_wall_time_s": maps_time, "executor": executor.description, "cells": len(cells)},
    )
    table["metadata"]["build_wall_time_s"] = time.perf_counter() - start
    return table


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robot", default=DEFAULT_ROBOT)
    parser.add_argument("--output", type=Path, help="table file (default: the robot's)")
    parser.add_argument("--plots", type=Path, metavar="DIR")
    parser.add_argument("--workers", type=int)
    parser.add_argument("--dask-scheduler", metavar="ADDRESS")
    default = PeriodDutyGrid()
    parser.add_argument("--speeds", type=float, nargs="+", default=list(default.speeds))
    parser.add_argument(
        "--lateral-speeds", type=float, nargs="+", default=list(default.lateral_speeds)
    )
    parser.add_argument("--periods", type=float, nargs="+", default=list(default.periods))
    parser.add_argument("--duties", type=float, nargs="+", default=list(default.duties))
    args = parser.parse_args(argv)
    grid = PeriodDutyGrid(
        tuple(args.speeds), tuple(args.lateral_speeds), tuple(args.periods), tuple(args.duties)
    )
    table = build(args.robot, grid, workers=args.workers, dask_scheduler=args.dask_scheduler)
    robot = RobotDescription.load(args.robot)
    output = args.output or PeriodDutyTable.default_path(robot)
    save_table(output, table)
    for key, title in (("speeds", "forward"), ("lateral", "sideways")):
        print(f"{title}: speed  period  duty   cost rate   1% region: period, duty")
        for row in table[key]:
            if "optimum" not in row:
                print(f"  {row['speed']:.2f}   infeasible ({', '.join(row['infeasible_reasons'])})")
                continue
            o = row["optimum"]
            print(
                f"  {row['speed']:.2f}   {o['period']:.3f}   {o['duty']:.3f}  {o['cost_rate']:9.2f}"
                f"   [{o['region']['period'][0]:.2f}, {o['region']['period'][1]:.2f}], "
                f"[{o['region']['duty'][0]:.3f}, {o['region']['duty'][1]:.3f}]"
            )
    m = table["metadata"]
    print(
        f"wrote {output}: {m['cells']} cells; maps {m['maps_wall_time_s']:.0f} s, "
        f"all {m['build_wall_time_s']:.0f} s on {m['executor']}. Duties below 0.5 (flight "
        "phases) are outside the grid: a second minimum there is not explored."
    )
    if args.plots:
        print(f"wrote {plot_cost_maps(table, args.plots / 'cost_maps.png')}")
        print(f"wrote {plot_cost_maps(table, args.plots / 'cost_maps_lateral.png', 'lateral')}")
        print(f"wrote {plot_optimum_vs_speed(table, args.plots / 'optimum_vs_speed.png')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
