"""Module B's product: the cost maps over (period, duty), the optimum per speed and the
period & duty table the Gait Scheduler reads online.

For each speed the walking cost rate (walking_cost) is evaluated on a (T, duty) grid;
the best feasible cell is then refined over continuous (T, duty) by a Drake
MathematicalProgram (SNOPT, IPOPT as fallback) on a quadratic model fitted to the cell's
neighbourhood, the refined point's true cost is evaluated, and the better of the two is
the optimum. The region within 1% of the optimum (the paper's adjustment region, Fig. 8)
is read off the grid. The table is stored as JSON beside the robot model with the same
kind of metadata and staleness check as the swing library, plus the identity of the
swing library it was built on.
"""

from __future__ import annotations

import dataclasses
import json
from functools import lru_cache
from pathlib import Path

import numpy as np
from pydrake.solvers import IpoptSolver, MathematicalProgram, SnoptSolver

from smartgait.cycle.walking_cost import WalkingCost
from smartgait.robot.description import RobotDescription
from smartgait.swing.library import MissingLibraryError, SwingLibrary, leg_model_hash

TABLE_FILE = "period_duty_table.json"
FORMAT_VERSION = 2
BUILD_COMMAND = "python diagrams/build_period_duty_table.py"
REGION_TOLERANCE = 0.01  # the adjustment region: within 1% of the optimum


class StaleTableError(RuntimeError):
    """The stored table was built for another robot model or swing library."""


@dataclasses.dataclass(frozen=True)
class PeriodDutyGrid:
    speeds: tuple[float, ...] = tuple(np.round(np.arange(0.1, 1.01, 0.1), 6))
    lateral_speeds: tuple[float, ...] = tuple(np.round(np.arange(0.1, 0.501, 0.1), 6))
    periods: tuple[float, ...] = tuple(np.round(np.arange(0.3, 1.201, 0.05), 6))
    duties: tuple[float, ...] = tuple(np.round(np.arange(0.5, 0.901, 0.025), 6))


@lru_cache(maxsize=2)
def _walking_cost(robot_location: str) -> WalkingCost:
    robot = RobotDescription.load(robot_location)
    return WalkingCost(robot, SwingLibrary.load(robot))


DIRECTIONS = {"forward": (1.0, 0.0), "lateral": (0.0, 1.0)}


def cell_tasks(robot_location: str, grid: PeriodDutyGrid) -> list[tuple]:
    """Every (direction, speed, period, duty) of the maps."""
    tasks = []
    for direction, speeds in (("forward", grid.speeds), ("lateral", grid.lateral_speeds)):
        for speed in speeds:
            for period in grid.periods:
                for duty in grid.duties:
                    tasks.append((robot_location, direction, speed, period, duty))
    return tasks


def evaluate_cell(task: tuple) -> dict:
    """One map cell (module-level, for process pools and Dask)."""
    robot_location, direction, speed, period, duty = task
    ux, uy = DIRECTIONS[direction]
    cost = _walking_cost(robot_location).evaluate((speed * ux, speed * uy), period, duty)
    return {
        "direction": direction,
        "speed": speed,
        "period": period,
        "duty": duty,
        "feasible": cost.feasible,
        "reason": cost.reason,
        "cost_rate": cost.cost_rate,
        "mean_sq_torque": cost.mean_sq_torque,
    }


def refine(
    walking: WalkingCost, velocity: tuple[float, float], periods, duties, costs: np.ndarray
) -> dict:
    """The optimum over continuous (T, duty) near the best grid cell."""
    i, j = np.unravel_index(np.nanargmin(np.where(np.isfinite(costs), costs, np.nan)), costs.shape)
    best = {
        "period": float(periods[i]),
        "duty": float(duties[j]),
        "cost_rate": float(costs[i, j]),
        "refined": False,
    }
    rows = range(max(i - 1, 0), min(i + 2, len(periods)))
    cols = range(max(j - 1, 0), min(j + 2, len(duties)))
    points = [
        (periods[a], duties[b], costs[a, b]) for a in rows for b in cols if np.isfinite(costs[a, b])
    ]
    if len(points) < 6:
        return best
    # Quadratic model c(T, d) = [1, T, d, T^2, T d, d^2] . w, in scaled coordinates.
    t0, d0 = periods[i], duties[j]
    ts = max(np.ptp([p[0] for p in points]), 1e-9)
    ds = max(np.ptp([p[1] for p in points]), 1e-9)
    X = np.array(
        [
            [
                1,
                (t - t0) / ts,
                (d - d0) / ds,
                ((t - t0) / ts) ** 2,
                (t - t0) * (d - d0) / (ts * ds),
                ((d - d0) / ds) ** 2,
            ]
            for t, d, _ in points
        ]
    )
    w = np.linalg.lstsq(X, np.array([p[2] for p in points]), rcond=None)[0]
    prog = MathematicalProgram()
    x = prog.NewContinuousVariables(2, "td")
    prog.AddCost(
        lambda z: (
            w[0]
            + w[1] * z[0]
            + w[2] * z[1]
            + w[3] * z[0] ** 2
            + w[4] * z[0] * z[1]
            + w[5] * z[1] ** 2
        ),
        x,
    )
    lo = [(periods[rows[0]] - t0) / ts, (duties[cols[0]] - d0) / ds]
    hi = [(periods[rows[-1]] - t0) / ts, (duties[cols[-1]] - d0) / ds]
    prog.AddBoundingBoxConstraint(lo, hi, x)
    solver = SnoptSolver() if SnoptSolver().available() else IpoptSolver()
    result = solver.Solve(prog, np.zeros(2))
    if not result.is_success():
        best["refine_status"] = result.get_solution_result().name
        return best
    z = result.GetSolution(x)
    period, duty = float(t0 + z[0] * ts), float(d0 + z[1] * ds)
    refined = walking.evaluate(velocity, period, duty)
    best["refine_status"] = result.get_solution_result().name
    if refined.feasible and refined.cost_rate < best["cost_rate"]:
        best.update(period=period, duty=duty, cost_rate=float(refined.cost_rate), refined=True)
    return best


def _optimum_at(
    walking: WalkingCost, direction: str, speed: float, periods, duties, cells: list[dict]
) -> dict:
    """The map, refined optimum and 1% region of one direction and speed."""
    costs = np.full((len(periods), len(duties)), np.inf)
    reasons = set()
    for c in cells:
        if c["direction"] == direction and abs(c["speed"] - speed) < 1e-9:
            a = int(np.argmin(np.abs(periods - c["period"])))
            b = int(np.argmin(np.abs(duties - c["duty"])))
            costs[a, b] = c["cost_rate"] if c["feasible"] else np.inf
            if not c["feasible"]:
                reasons.add(c["reason"].split(":")[-1].strip())
    entry = {
        "speed": float(speed),
        "costs": np.where(np.isfinite(costs), costs, None).tolist(),
        "infeasible_reasons": sorted(reasons),
    }
    if np.any(np.isfinite(costs)):
        ux, uy = DIRECTIONS[direction]
        optimum = refine(walking, (speed * ux, speed * uy), periods, duties, costs)
        near = np.isfinite(costs) & (costs <= (1 + REGION_TOLERANCE) * optimum["cost_rate"])
        a, b = np.nonzero(near)
        optimum["region"] = {
            "period": [float(periods[a].min()), float(periods[a].max())],
            "duty": [float(duties[b].min()), float(duties[b].max())],
        }
        entry["optimum"] = optimum
    return entry


def summarize(
    robot: RobotDescription,
    grid: PeriodDutyGrid,
    cells: list[dict],
    walking: WalkingCost,
    build_info: dict,
) -> dict:
    """Maps, optima, adjustment regions and metadata from evaluated cells, forward
    (``speeds``) and sideways (``lateral``)."""
    periods, duties = np.asarray(grid.periods), np.asarray(grid.duties)
    forward = [_optimum_at(walking, "forward", v, periods, duties, cells) for v in grid.speeds]
    lateral = [
        _optimum_at(walking, "lateral", v, periods, duties, cells) for v in grid.lateral_speeds
    ]
    metadata = {
        "format_version": FORMAT_VERSION,
        "robot": robot.name,
        "gait": "tripod",
        "grid": {k: list(v) for k, v in dataclasses.asdict(grid).items()},
        "leg_hashes": {leg: leg_model_hash(robot, leg) for leg in robot.leg_names},
        "swing_library": walking.library.identity(),
        "compared": "cost rate J_st / T at a fixed speed",
        **build_info,
    }
    return {"metadata": metadata, "speeds": forward, "lateral": lateral}


def save_table(path: Path, data: dict) -> Path:
    Path(path).write_text(json.dumps(data, indent=1) + "\n")
    return Path(path)


class PeriodDutyTable:
    """The optimum period and duty against speed, forward and sideways, checked against
    the robot."""

    def __init__(self, data: dict):
        self.data = data
        self._curves = {}
        for key in ("speeds", "lateral"):
            rows = [s for s in data.get(key, []) if "optimum" in s]
            if not rows:
                raise ValueError(f"the period & duty table has no feasible {key} entry")
            self._curves[key] = tuple(
                np.array([row["optimum"][k] if k != "speed" else row[k] for row in rows])
                for k in ("speed", "period", "duty")
            )
        self.speeds, self.periods, self.duties = self._curves["speeds"]

    @staticmethod
    def default_path(robot: RobotDescription) -> Path:
        return robot.params.directory / TABLE_FILE

    @staticmethod
    def load(
        robot: RobotDescription, path: str | Path | None = None, library: SwingLibrary | None = None
    ) -> PeriodDutyTable:
        path = Path(path) if path else PeriodDutyTable.default_path(robot)
        if not path.exists():
            raise MissingLibraryError(
                f"no period & duty table at {path}: build it with {BUILD_COMMAND}"
            )
        data = json.loads(path.read_text())
        metadata = data["metadata"]
        if metadata.get("format_version") != FORMAT_VERSION:
            raise StaleTableError(
                f"{path}: format {metadata.get('format_version')}; rebuild it with {BUILD_COMMAND}"
            )
        for leg in robot.leg_names:
            if metadata["leg_hashes"].get(leg) != leg_model_hash(robot, leg):
                raise StaleTableError(
                    f"{path} was built for another model of leg {leg}: rebuild it with "
                    f"{BUILD_COMMAND}"
                )
        library = library or SwingLibrary.load(robot)
        if metadata["swing_library"] != library.identity():
            raise StaleTableError(
                f"{path} was built on another swing library ({metadata['swing_library']}, "
                f"now {library.identity()}): rebuild it with {BUILD_COMMAND}"
            )
        return PeriodDutyTable(data)

    def _at(self, key: str, speed: float) -> tuple[float, float, bool]:
        speeds, periods, duties = self._curves[key]
        clamped = bool(speed < speeds[0] or speed > speeds[-1])
        return (
            float(np.interp(speed, speeds, periods)),
            float(np.interp(speed, speeds, duties)),
            clamped,
        )

    def at_speed(self, speed: float) -> tuple[float, float, bool]:
        """(period, duty, clamped) walking forward at a speed; outside the table's speeds
        the nearest end's values are used and ``clamped`` says so."""
        return self._at("speeds", speed)

    def at(self, speed: float, lateral_share: float) -> tuple[float, float, bool]:
        """(period, duty, clamped) at a speed whose share ``lateral_share`` in [0, 1] is
        sideways: the forward and sideways pairs blended by that share."""
        w = float(np.clip(lateral_share, 0.0, 1.0))
        t_f, d_f, c_f = self._at("speeds", speed)
        if w == 0.0:
            return t_f, d_f, c_f
        t_l, d_l, c_l = self._at("lateral", speed)
        return (1 - w) * t_f + w * t_l, (1 - w) * d_f + w * d_l, c_f or c_l
