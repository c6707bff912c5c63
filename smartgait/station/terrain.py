"""Ground and terrain geometry registered on the world body of a MultibodyPlant, and the
terrain's height where the station and the metrics need it (ground truth, never the
controller's)."""

from __future__ import annotations

import math

import numpy as np
from pydrake.common.eigen_geometry import AngleAxis
from pydrake.geometry import Box
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.multibody.plant import CoulombFriction, MultibodyPlant

from smartgait.scenario import Slope, Terrain

GROUND_COLOR = np.array([0.55, 0.60, 0.55, 1.0])
PLATFORM_COLOR = np.array([0.60, 0.55, 0.45, 1.0])
BOX_COLOR = np.array([0.50, 0.45, 0.40, 1.0])


# A thick slab rather than a HalfSpace: it works with every contact model (Drake warns
# that half spaces are unsupported for deformable contact) and is as flat where it matters.
GROUND_SIZE = 200.0
GROUND_THICKNESS = 1.0


def _ground(top_z: float) -> tuple[RigidTransform, Box]:
    X_WG = RigidTransform(np.array([0.0, 0.0, top_z - 0.5 * GROUND_THICKNESS]))
    return X_WG, Box(GROUND_SIZE, GROUND_SIZE, GROUND_THICKNESS)


def slope_rotation(slope: Slope) -> RotationMatrix:
    """The rotation taking the world's z axis to the slope's upward normal: a tilt by
    ``angle`` about the horizontal axis across the downhill direction."""
    h = slope.downhill_heading
    axis = np.array([-math.sin(h), math.cos(h), 0.0])  # z x downhill
    return RotationMatrix(AngleAxis(slope.angle, axis))


def ground_plane(terrain: Terrain) -> tuple[np.ndarray, np.ndarray]:
    """(a point, the unit upward normal) of the ground's plane, boxes aside: the slope's,
    or z = 0 (the flat ground, or a trench's platforms)."""
    if terrain.slope is None:
        return np.zeros(3), np.array([0.0, 0.0, 1.0])
    origin = np.array([*terrain.slope.origin, 0.0])
    return origin, slope_rotation(terrain.slope).matrix()[:, 2]


def _box_top(box, x: float, y: float) -> float | None:
    """The box's top height if (x, y) is over it, else None."""
    c, s = math.cos(box.yaw), math.sin(box.yaw)
    dx, dy = x - box.center[0], y - box.center[1]
    u, v = c * dx + s * dy, -s * dx + c * dy
    if abs(u) <= 0.5 * box.size[0] and abs(v) <= 0.5 * box.size[1]:
        return box.center[2] + 0.5 * box.size[2]
    return None


def terrain_height(terrain: Terrain, x: float, y: float) -> float:
    """Height [m] of the highest terrain surface at (x, y), WCS: the ground (flat, the
    slope, or a trench's platforms and floor) and the tops of the boxes over it."""
    trench = terrain.trench
    if terrain.slope is not None:
        point, normal = ground_plane(terrain)
        height = point[2] - (normal[0] * (x - point[0]) + normal[1] * (y - point[1])) / normal[2]
    elif trench is not None:
        c, s = math.cos(trench.heading), math.sin(trench.heading)
        dx, dy = x - trench.center[0], y - trench.center[1]
        across, along = abs(c * dx + s * dy), abs(-s * dx + c * dy)
        on_platform = (
            0.5 * trench.width <= across <= 0.5 * trench.width + trench.extent
            and along <= 0.5 * trench.extent
        )
        height = 0.0 if on_platform else -trench.depth
    else:
        height = 0.0
    for box in terrain.boxes:
        top = _box_top(box, x, y)
        if top is not None:
            height = max(height, top)
    return float(height)


def _register(plant: MultibodyPlant, name: str, X_WG, shape, friction, color) -> None:
    world = plant.world_body()
    plant.RegisterCollisionGeometry(world, X_WG, shape, name, friction)
    plant.RegisterVisualGeometry(world, X_WG, shape, name, color)


def add_terrain(plant: MultibodyPlant, terrain: Terrain) -> None:
    """Adds the scenario's ground (flat, a slope, or two platforms around a trench) and
    boxes."""
    friction = CoulombFriction(terrain.friction, terrain.friction)
    trench = terrain.trench
    if terrain.slope is not None:
        # The slab's top face is the slope's plane: its centre half a thickness below
        # the origin point, along the normal.
        point, normal = ground_plane(terrain)
        X_WG = RigidTransform(
            slope_rotation(terrain.slope), point - 0.5 * GROUND_THICKNESS * normal
        )
        shape = Box(GROUND_SIZE, GROUND_SIZE, GROUND_THICKNESS)
        _register(plant, "ground", X_WG, shape, friction, GROUND_COLOR)
    elif trench is None:
        _register(plant, "ground", *_ground(0.0), friction, GROUND_COLOR)
    else:
        heading = np.array([np.cos(trench.heading), np.sin(trench.heading), 0.0])
        center = np.array([trench.center[0], trench.center[1], -0.5 * trench.depth])
        half_extent = 0.5 * trench.extent
        shape = Box(trench.extent, trench.extent, trench.depth)
        rotation = RollPitchYaw(0.0, 0.0, trench.heading)
        for name, sign in (("platform_near", -1.0), ("platform_far", 1.0)):
            offset = sign * (0.5 * trench.width + half_extent) * heading
            X_WG = RigidTransform(rotation, center + offset)
            _register(plant, name, X_WG, shape, friction, PLATFORM_COLOR)
        _register(plant, "trench_floor", *_ground(-trench.depth), friction, GROUND_COLOR)
    for i, box in enumerate(terrain.boxes):
        X_WG = RigidTransform(RollPitchYaw(0.0, 0.0, box.yaw), np.asarray(box.center))
        _register(plant, f"box_{i}", X_WG, Box(*box.size), friction, BOX_COLOR)


BOX_GEOMETRY_PREFIX = "box_"
"""Names of the box geometries add_terrain registers (``box_0``, ...)."""
