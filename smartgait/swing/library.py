"""The swing library: optimized swing curves over a grid of commands, stored per robot.

A cell is one swing problem: body velocity (vx, vy), swing time T_sw and duty (the duty
sets the stance time T_c = T_sw duty / (1 - duty), and with it the stance stroke v T_c
that fixes the swing's end points; the paper's library has no duty axis because its
eq. (9) ties the stroke to T_sw). Legs that mirror another leg of the model (same
geometry and limits reflected in the sagittal plane) are stored once and mirrored.

The file (``models/<robot>/swing_library.npz``) keeps the nodes, costs and solver
results with metadata: the grid, the problem settings, the solver, Drake's version and a
hash of each leg's model. Loading checks the hashes: a library built for other
parameters is refused with a message saying how to rebuild it. Online, ``lookup``
interpolates the nodes multilinearly over the cells with solutions, so the curve is
continuous in the command wherever at least half the interpolation weight has them.
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
from functools import lru_cache
from pathlib import Path

import numpy as np

from smartgait.robot.description import RobotDescription
from smartgait.robot.single_leg import make_single_leg_plant
from smartgait.swing.bezier import NUM_NODES, TwoSegmentBezier
from smartgait.swing.optimization import CostWeights, SwingCost, SwingProblem, solve_swing

LIBRARY_FILE = "swing_library.npz"
FORMAT_VERSION = 1
BUILD_COMMAND = "python diagrams/build_swing_library.py"
MIN_COVERED_WEIGHT = 0.5
"""A lookup needs this share of its interpolation weight on cells with solutions."""


class MissingLibraryError(FileNotFoundError):
    """An offline library (or table) is not where the scenario says: build it."""


class StaleLibraryError(RuntimeError):
    """The stored library was built for another robot model or settings."""


@dataclasses.dataclass(frozen=True)
class LibraryGrid:
    vx: tuple[float, ...] = tuple(np.round(np.linspace(-1.0, 1.0, 9), 6))
    vy: tuple[float, ...] = tuple(np.round(np.linspace(-0.5, 0.5, 5), 6))
    swing_time: tuple[float, ...] = (0.1, 0.15, 0.2, 0.3, 0.4, 0.55)
    duty: tuple[float, ...] = (0.5, 0.6, 0.7, 0.8, 0.9)

    def axes(self) -> list[np.ndarray]:
        return [np.asarray(a, float) for a in (self.vx, self.vy, self.swing_time, self.duty)]

    def shape(self) -> tuple[int, ...]:
        return tuple(len(a) for a in self.axes())

    def validate(self) -> None:
        for name, axis in zip(("vx", "vy", "swing_time", "duty"), self.axes(), strict=True):
            if len(axis) < 2 or np.any(np.diff(axis) <= 0):
                raise ValueError(f"grid {name} = {axis.tolist()}: needs >= 2 increasing values")
        if np.any(np.asarray(self.swing_time) <= 0):
            raise ValueError(f"grid swing_time = {self.swing_time}: must be > 0")
        if np.any((np.asarray(self.duty) <= 0) | (np.asarray(self.duty) >= 1)):
            raise ValueError(f"grid duty = {self.duty}: must be in (0, 1)")
        if not np.allclose(self.vy, -np.asarray(self.vy)[::-1]):
            raise ValueError(f"grid vy = {self.vy}: must be symmetric about 0 (mirroring)")


@dataclasses.dataclass(frozen=True)
class LibrarySettings:
    """What every cell's problem shares."""

    step_height: float = 0.06
    weights: CostWeights = CostWeights()
    solver: str = "snopt"
    quadrature_points: int = 6
    constraint_samples: int = 12

    def problem(self, leg: str, vx: float, vy: float, swing_time: float, duty: float):
        return SwingProblem(
            leg=leg,
            velocity=(float(vx), float(vy)),
            swing_time=float(swing_time),
            stance_time=float(swing_time) * duty / (1.0 - duty),
            step_height=self.step_height,
            weights=self.weights,
            quadrature_points=self.quadrature_points,
            constraint_samples=self.constraint_samples,
        )


def mirror_partner(robot: RobotDescription, leg: str) -> str | None:
    """The leg that ``leg`` mirrors in the sagittal plane, if the model has one."""
    hip = robot.hip_positions[leg]
    kin = robot.legs[leg]
    for other in robot.leg_names:
        if other == leg:
            continue
        o_hip, o_kin = robot.hip_positions[other], robot.legs[other]
        if (
            np.allclose(o_hip, hip * [1, -1, 1], atol=1e-12)
            and np.isclose(o_kin.lateral_offset, -kin.lateral_offset)
            and np.isclose(o_kin.thigh_length, kin.thigh_length)
            and np.isclose(o_kin.shank_length, kin.shank_length)
            and np.allclose(o_kin.lower[1:], kin.lower[1:])
            and np.allclose(o_kin.upper[1:], kin.upper[1:])
            and np.isclose(o_kin.lower[0], -kin.upper[0])
            and np.isclose(o_kin.upper[0], -kin.lower[0])
            and np.allclose(
                robot.params.standing.footprint[other],
                robot.params.standing.footprint[leg] * [1, -1],
            )
        ):
            return other
    return None


def solved_legs(robot: RobotDescription) -> dict[str, str]:
    """leg -> the leg whose solution it uses (itself, or its mirror image)."""
    source = {}
    for leg in robot.leg_names:
        partner = mirror_partner(robot, leg)
        if robot.params.side(leg) > 0 and partner is not None:
            source[leg] = partner  # left legs mirror the right ones
        else:
            source[leg] = leg
    return source


def leg_model_hash(robot: RobotDescription, leg: str) -> str:
    """A hash of everything in the model that a leg's swing cost depends on."""
    model = make_single_leg_plant(robot, leg)
    plant = model.plant
    numbers = []
    for body_index in plant.GetBodyIndices(plant.GetModelInstanceByName(f"{robot.name}_{leg}_leg")):
        inertia = plant.get_body(body_index).default_spatial_inertia()
        numbers += [
            inertia.get_mass(),
            *inertia.get_com(),
            *inertia.CalcRotationalInertia().get_moments(),
            *inertia.CalcRotationalInertia().get_products(),
        ]
    for name in model.joint_names:
        joint = plant.GetJointByName(name)
        actuator = plant.GetJointActuatorByName(name)
        numbers += [
            *joint.frame_on_parent().GetFixedPoseInBodyFrame().GetAsMatrix34().ravel(),
            *joint.revolute_axis(),
            *joint.position_lower_limits(),
            *joint.position_upper_limits(),
            joint.default_damping(),
            actuator.default_gear_ratio(),
            actuator.default_rotor_inertia(),
        ]
    numbers += [*robot.standing_feet_lcs()[leg], robot.params.standing.body_height]
    text = ",".join(f"{x:.10g}" for x in numbers)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


# -- building ---------------------------------------------------------------------------


@lru_cache(maxsize=4)
def _robot(robot_location: str) -> RobotDescription:
    return RobotDescription.load(robot_location)


def cell_tasks(
    robot_location: str,
    robot: RobotDescription,
    grid: LibraryGrid,
    settings: LibrarySettings,
    legs=None,
) -> list[tuple]:
    """One task per (solved leg, grid cell)."""
    legs = legs or sorted(set(solved_legs(robot).values()), key=robot.leg_names.index)
    tasks = []
    for leg in legs:
        for index in itertools.product(*(range(n) for n in grid.shape())):
            values = [float(axis[i]) for axis, i in zip(grid.axes(), index, strict=True)]
            tasks.append((robot_location, leg, index, values, settings))
    return tasks


def solve_cell(task: tuple) -> dict:
    """Solves one library cell (module-level, so process pools and Dask can ship it)."""
    robot_location, leg, index, (vx, vy, swing_time, duty), settings = task
    robot = _robot(robot_location)
    problem = settings.problem(leg, vx, vy, swing_time, duty)
    cost = SwingCost(robot, problem)
    kin = robot.legs[leg]
    margin = problem.workspace_margin
    if not (kin.in_workspace(cost.start, margin) and kin.in_workspace(cost.end, margin)):
        return {
            "leg": leg,
            "index": index,
            "feasible": False,
            "success": False,
            "status": "stance stroke leaves the workspace",
            "cost": np.nan,
            "nodes": np.full((NUM_NODES, 3), np.nan),
            "solve_time_s": 0.0,
            "mean_abs_torque": np.nan,
        }
    solution = solve_swing(robot, problem, solver=settings.solver, dynamics=cost.dynamics)
    curve = TwoSegmentBezier(solution.nodes, swing_time)
    return {
        "leg": leg,
        "index": index,
        "feasible": True,
        "success": solution.success,
        "status": solution.status,
        "cost": solution.cost,
        "nodes": solution.nodes,
        "solve_time_s": solution.solve_time_s,
        "mean_abs_torque": cost.mean_abs_torque(curve.evaluate),
    }


def assemble(
    robot: RobotDescription,
    grid: LibraryGrid,
    settings: LibrarySettings,
    results: list[dict],
    build_info: dict,
) -> dict:
    """The arrays and metadata of a library from solved cells."""
    legs = sorted({r["leg"] for r in results}, key=robot.leg_names.index)
    shape = (len(legs), *grid.shape())
    nodes = np.full((*shape, NUM_NODES, 3), np.nan)
    cost = np.full(shape, np.nan)
    success = np.zeros(shape, bool)
    feasible = np.zeros(shape, bool)
    torque = np.full(shape, np.nan)
    status = {}
    for r in results:
        key = (legs.index(r["leg"]), *r["index"])
        nodes[key], cost[key], success[key] = r["nodes"], r["cost"], r["success"]
        feasible[key], torque[key] = r["feasible"], r["mean_abs_torque"]
        if r["feasible"] and not r["success"]:
            status[f"{r['leg']}{list(r['index'])}"] = r["status"]
    import pydrake

    metadata = {
        "format_version": FORMAT_VERSION,
        "robot": robot.name,
        "grid": {k: list(v) for k, v in dataclasses.asdict(grid).items()},
        "settings": dataclasses.asdict(settings),
        "solved_legs": legs,
        "leg_source": solved_legs(robot),
        "leg_hashes": {leg: leg_model_hash(robot, leg) for leg in robot.leg_names},
        "drake_version": getattr(pydrake, "__version__", "unknown"),
        "failed_cells": status,
        **build_info,
    }
    return {
        "nodes": nodes,
        "cost": cost,
        "success": success,
        "feasible": feasible,
        "mean_abs_torque": torque,
        "metadata": metadata,
    }


def save_library(path: Path, data: dict) -> Path:
    path = Path(path)
    arrays = {k: v for k, v in data.items() if k != "metadata"}
    np.savez_compressed(path, metadata=json.dumps(data["metadata"], indent=1), **arrays)
    return path


# -- using ------------------------------------------------------------------------------


class SwingLibrary:
    """A loaded, checked library."""

    def __init__(self, robot: RobotDescription, data: dict, path: Path | None = None):
        self.robot = robot
        self.path = path
        self.metadata = data["metadata"]
        grid = self.metadata["grid"]
        self.axes = [np.asarray(grid[k], float) for k in ("vx", "vy", "swing_time", "duty")]
        self.grid = LibraryGrid(**{k: tuple(v) for k, v in grid.items()})
        self.nodes = data["nodes"]
        self.cost = data["cost"]
        self.success = data["success"]
        self.feasible = data["feasible"]
        self.mean_abs_torque = data["mean_abs_torque"]
        self._solved = list(self.metadata["solved_legs"])
        self._source = dict(self.metadata["leg_source"])

    @staticmethod
    def default_path(robot: RobotDescription) -> Path:
        return robot.params.directory / LIBRARY_FILE

    @staticmethod
    def load(robot: RobotDescription, path: str | Path | None = None) -> SwingLibrary:
        """Reads the library and refuses it if it was built for another model."""
        path = Path(path) if path else SwingLibrary.default_path(robot)
        if not path.exists():
            raise MissingLibraryError(f"no swing library at {path}: build it with {BUILD_COMMAND}")
        with np.load(path, allow_pickle=False) as stored:
            data = {k: stored[k] for k in stored.files}
        data["metadata"] = json.loads(str(data["metadata"]))
        metadata = data["metadata"]
        if metadata.get("format_version") != FORMAT_VERSION:
            raise StaleLibraryError(
                f"{path}: format {metadata.get('format_version')}, this smartgait reads "
                f"{FORMAT_VERSION}; rebuild it with {BUILD_COMMAND}"
            )
        for leg in robot.leg_names:
            stored_hash = metadata["leg_hashes"].get(leg)
            current = leg_model_hash(robot, leg)
            if stored_hash != current:
                raise StaleLibraryError(
                    f"{path} was built for another model of leg {leg} (model hash "
                    f"{stored_hash}, the robot now has {current}): the robot's parameters "
                    f"changed since; rebuild it with {BUILD_COMMAND}"
                )
        return SwingLibrary(robot, data, path)

    def _interpolate(self, leg: str, vx, vy, swing_time, duty, values):
        """(value, None) of the per-cell ``values`` at the query, or (None, why)."""
        source = self._source[leg]
        mirrored = source != leg
        query = [vx, -vy if mirrored else vy, swing_time, duty]
        for name, value, axis in zip(
            ("vx", "vy", "swing_time", "duty"), query, self.axes, strict=True
        ):
            if not np.isfinite(value) or value < axis[0] - 1e-9 or value > axis[-1] + 1e-9:
                return None, f"{name} = {value:.3f} outside the library's [{axis[0]}, {axis[-1]}]"
        corners, fractions = [], []
        for value, axis in zip(query, self.axes, strict=True):
            i = int(np.clip(np.searchsorted(axis, value) - 1, 0, len(axis) - 2))
            corners.append(i)
            fractions.append((value - axis[i]) / (axis[i + 1] - axis[i]))
        leg_index = self._solved.index(source)
        total, covered = 0.0, 0.0
        for offsets in itertools.product((0, 1), repeat=4):
            weight = np.prod([f if o else 1 - f for f, o in zip(fractions, offsets, strict=True)])
            key = (leg_index, *(c + o for c, o in zip(corners, offsets, strict=True)))
            if weight < 1e-12 or not self.success[key]:
                continue
            total = total + weight * values[key]
            covered += weight
        # Near the workspace boundary some corners have no solution (their stroke does not
        # fit): interpolate over the others, renormalized. On a face between two cells
        # only that face's corners weigh, so this stays continuous across cells.
        if covered < MIN_COVERED_WEIGHT:
            return None, (
                f"only {covered:.0%} of the neighbouring library cells have solutions "
                "(the stance stroke nears the leg's workspace)"
            )
        value = total / covered
        if mirrored and np.ndim(value) == 2:
            value = value * np.array([1.0, -1.0, 1.0])
        return value, None

    def lookup(self, leg: str, vx: float, vy: float, swing_time: float, duty: float):
        """(nodes 9x3 in the leg's LCS, None) interpolated at the query, or (None, why)."""
        return self._interpolate(leg, vx, vy, swing_time, duty, self.nodes)

    def swing_cost(self, leg: str, vx: float, vy: float, swing_time: float, duty: float):
        """(J_sw, None) interpolated at the query, or (None, why)."""
        return self._interpolate(leg, vx, vy, swing_time, duty, self.cost)

    def identity(self) -> str:
        """A hash of the library's contents (for tables built on it)."""
        digest = hashlib.sha256()
        for array in (self.nodes, self.cost, self.success):
            digest.update(np.ascontiguousarray(array).tobytes())
        return digest.hexdigest()[:16]
