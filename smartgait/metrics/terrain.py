"""Ground-truth figures of a walk over a trench: did the robot cross it, and did a foot
come down in it."""

from __future__ import annotations

import math

import numpy as np
from pydrake.multibody.plant import MultibodyPlant

from smartgait.metrics.ground_truth import CONTACT_FORCE, RunRecord
from smartgait.robot.description import RobotDescription
from smartgait.scenario import Trench


def feet_positions(plant: MultibodyPlant, robot: RobotDescription, record: RunRecord) -> np.ndarray:
    """(samples, legs, 3) foot centres, WCS, from the recorded plant states."""
    instance = plant.GetModelInstanceByName(robot.name)
    context = plant.CreateDefaultContext()
    frames = [plant.GetFrameByName(f"{leg}_foot", instance) for leg in robot.leg_names]
    feet = np.empty((len(record.time), len(frames), 3))
    for k, x in enumerate(record.state):
        plant.SetPositionsAndVelocities(context, instance, x)
        for i, frame in enumerate(frames):
            feet[k, i] = frame.CalcPoseInWorld(context).translation()
    return feet


def trench_metrics(
    plant: MultibodyPlant, robot: RobotDescription, record: RunRecord, trench: Trench
) -> dict:
    """``crossed``: every foot ended on the other platform from the one it started on;
    ``touchdowns_in_trench``: foot contacts that began with the foot's centre over the
    gap (on the trench's floor or walls); ``deepest_foot_m``: the lowest a foot's centre
    went below the platform tops, less the foot radius (0 if none went below)."""
    feet = feet_positions(plant, robot, record)
    c, s = math.cos(trench.heading), math.sin(trench.heading)
    across = c * (feet[..., 0] - trench.center[0]) + s * (feet[..., 1] - trench.center[1])
    half_gap = 0.5 * trench.width
    start_side, end_side = np.sign(across[0]), np.sign(across[-1])
    crossed = bool(
        np.all(np.abs(across[0]) >= half_gap)
        and np.all(np.abs(across[-1]) >= half_gap)
        and np.all(start_side == -end_side)
    )
    forces = record.foot_forces.reshape(len(record.time), -1, 3)
    in_contact = np.linalg.norm(forces, axis=2) > CONTACT_FORCE
    onsets = in_contact & ~np.vstack([in_contact[:1], in_contact[:-1]])
    over_gap = np.abs(across) < half_gap
    drop = robot.params.foot_radius - feet[..., 2]
    return {
        "crossed": crossed,
        "touchdowns_in_trench": int(np.sum(onsets & over_gap)),
        "deepest_foot_m": float(max(np.max(drop), 0.0)),
    }
