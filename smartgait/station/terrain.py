"""Ground and terrain geometry registered on the world body of a MultibodyPlant."""

from __future__ import annotations

import numpy as np
from pydrake.geometry import Box
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.plant import CoulombFriction, MultibodyPlant

from smartgait.scenario import Terrain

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


def _register(plant: MultibodyPlant, name: str, X_WG, shape, friction, color) -> None:
    world = plant.world_body()
    plant.RegisterCollisionGeometry(world, X_WG, shape, name, friction)
    plant.RegisterVisualGeometry(world, X_WG, shape, name, color)


def add_terrain(plant: MultibodyPlant, terrain: Terrain) -> None:
    """Adds the scenario's ground (flat, or two platforms around a trench) and boxes."""
    friction = CoulombFriction(terrain.friction, terrain.friction)
    trench = terrain.trench
    if trench is None:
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
