#!/usr/bin/env python3
"""Build the swing library (module A) for a robot: one swing optimization per leg and
grid cell, on a local process pool or a Dask cluster.

    python diagrams/build_swing_library.py                      # the stored library
    python diagrams/build_swing_library.py --workers 2 --output /tmp/lib.npz
    python diagrams/build_swing_library.py --dask-scheduler tcp://10.0.0.5:8786
    python diagrams/build_swing_library.py --vx 0 0.3 --vy -0.25 0.25 --swing-time 0.3 0.4 \\
        --duty 0.5 0.6 --output /tmp/small.npz                # a small grid

Writes models/<robot>/swing_library.npz by default, with the metadata that lets a stale
library be refused. Prints the time per solve and for the whole build.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from smartgait.offline.executor import make_executor
from smartgait.robot.description import DEFAULT_ROBOT, RobotDescription
from smartgait.swing.library import (
    LibraryGrid,
    LibrarySettings,
    SwingLibrary,
    assemble,
    cell_tasks,
    save_library,
    solve_cell,
)


def progress(iterable, total: int, description: str):
    """tqdm's bar when it is installed, a plain counter otherwise."""
    try:
        from tqdm import tqdm

        yield from tqdm(iterable, total=total, desc=description, unit="cell")
    except ImportError:
        for i, item in enumerate(iterable, 1):
            print(f"\r{description}: {i}/{total}", end="", file=sys.stderr)
            yield item
        print(file=sys.stderr)


def build(
    robot_location: str,
    grid: LibraryGrid,
    settings: LibrarySettings,
    *,
    legs=None,
    workers=None,
    dask_scheduler=None,
    show_progress=True,
) -> dict:
    """Solves every cell and returns the library's arrays and metadata."""
    grid.validate()
    robot = RobotDescription.load(robot_location)
    tasks = cell_tasks(robot_location, robot, grid, settings, legs)
    executor = make_executor(dask_scheduler, workers)
    start = time.perf_counter()
    results = []
    stream = executor.map_unordered(solve_cell, tasks)
    if show_progress:
        stream = progress(stream, len(tasks), f"swing library ({executor.description})")
    for _, result in stream:
        results.append(result)
    if hasattr(executor, "close"):
        executor.close()
    wall = time.perf_counter() - start
    solves = [r["solve_time_s"] for r in results if r["feasible"]]
    info = {
        "build_wall_time_s": wall,
        "executor": executor.description,
        "cells": len(results),
        "feasible_cells": len(solves),
        "converged_cells": int(sum(r["success"] for r in results)),
        "solve_time_s": {
            "median": float(np.median(solves)) if solves else None,
            "max": float(np.max(solves)) if solves else None,
            "total": float(np.sum(solves)),
        },
    }
    return assemble(robot, grid, settings, results, info)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robot", default=DEFAULT_ROBOT, help="robot model directory")
    parser.add_argument("--output", type=Path, help="library file (default: the robot's)")
    parser.add_argument("--workers", type=int, help="local processes (default: all cores)")
    parser.add_argument(
        "--dask-scheduler",
        metavar="ADDRESS",
        help="run the cells on this Dask distributed scheduler instead",
    )
    parser.add_argument("--solver", choices=("snopt", "ipopt"), default="snopt")
    parser.add_argument(
        "--legs", nargs="+", help="solve only these legs (default: all, mirrored legs once)"
    )
    default = LibraryGrid()
    for name in ("vx", "vy", "swing_time", "duty"):
        parser.add_argument(
            f"--{name.replace('_', '-')}",
            type=float,
            nargs="+",
            default=list(getattr(default, name)),
            help=f"grid values (default: {list(getattr(default, name))})",
        )
    args = parser.parse_args(argv)
    grid = LibraryGrid(
        vx=tuple(args.vx),
        vy=tuple(args.vy),
        swing_time=tuple(args.swing_time),
        duty=tuple(args.duty),
    )
    settings = LibrarySettings(solver=args.solver)
    try:
        data = build(
            args.robot,
            grid,
            settings,
            legs=args.legs,
            workers=args.workers,
            dask_scheduler=args.dask_scheduler,
        )
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    robot = RobotDescription.load(args.robot)
    output = args.output or SwingLibrary.default_path(robot)
    save_library(output, data)
    m = data["metadata"]
    print(
        f"wrote {output}: {m['cells']} cells, {m['feasible_cells']} with the stroke in the "
        f"workspace, {m['converged_cells']} converged; solve time median "
        f"{m['solve_time_s']['median']:.2f} s, max {m['solve_time_s']['max']:.2f} s; "
        f"build {m['build_wall_time_s']:.0f} s on {m['executor']}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
