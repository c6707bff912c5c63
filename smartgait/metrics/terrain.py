"""Ground-truth figures of a walk over a trench: did the robot cross it, and did a foot
come down in it."""

from __future__ import annotations

import math

import numpy as np
from pydrake.multibody.plant import MultibodyPlant

from smartgait.metrics.ground_truth import CONTACT_FORCE, RunRecord
from smartgait.robot.description import RobotDescription
from smartgait.scenario import Trench

TOUCH_DOWN_GAP = 0.05
"""[s] A contact counts as a touch-down when the foot was off the ground at least this
long before (a swing), not when a foot scraping an edge flickers in and out of contact."""


def feet_positions(
    plant: MultibodyPlant, robot: RobotDescription, states: np.ndarray
) -> np.ndarray:
    """(samples, legs, 3) foot centres, WCS, from plant states (samples, nq + nv) such
    as a RunRecord's."""
    instance = plant.GetModelInstanceByName(robot.name)
    context = plant.CreateDefaultContext()
    frames = [plant.GetFrameByName(f"{leg}_foot", instance) for leg in robot.leg_names]
    feet = np.empty((len(states), len(frames), 3))
    for k, x in enumerate(states):
        plant.SetPositionsAndVelocities(context, instance, x)
        for i, frame in enumerate(frames):
            feet[k, i] = frame.CalcPoseInWorld(context).translation()
    return feet


def trench_metrics(
    plant: MultibodyPlant,
    robot: RobotDescription,
    record: RunRecord,
    trench: Trench,
    margin: float = 0.0,
) -> dict:
    """``crossed``: every foot ended on the other platform from the one it started on;
    ``touchdowns_in_trench``: touch-downs (contacts that began after at least
    TOUCH_DOWN_GAP out of contact: a swing's landing, not a scraping foot's flicker) with
    the foot's centre inside the virtual trench, the gap widened by ``margin`` on each
    side (the controller's foothold margin); ``touchdowns_in_gap``: those inside the gap
    itself; ``deepest_foot_m``: how far a foot's lowest
    point went below the platform tops (0 if none did)."""
    feet = feet_positions(plant, robot, record.state)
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
    in_trench = in_gap = 0
    for leg in range(in_contact.shape[1]):
        last_contact = -math.inf
        for k in np.flatnonzero(in_contact[:, leg]):
            t = record.time[k]
            if t - last_contact > TOUCH_DOWN_GAP:
                in_trench += int(abs(across[k, leg]) < half_gap + margin)
                in_gap += int(abs(across[k, leg]) < half_gap)
            last_contact = t
    drop = robot.params.foot_radius - feet[..., 2]
    return {
        "crossed": crossed,
        "touchdowns_in_trench": in_trench,
        "touchdowns_in_gap": in_gap,
        "deepest_foot_m": float(max(np.max(drop), 0.0)),
    }
