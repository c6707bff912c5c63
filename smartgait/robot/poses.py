"""Named robot poses (joint angles and body height) built from the parameter file."""

from __future__ import annotations

import dataclasses

import numpy as np

from smartgait.robot.description import RobotDescription


@dataclasses.dataclass(frozen=True)
class RobotPose:
    body_height: float
    """Body centre above the ground [m]."""
    joint_positions: np.ndarray
    """18 joint angles in the description's joint order [rad]."""


def spread_feet_lcs(
    robot: RobotDescription, body_height: float, spread: float, lift: float = 0.0
) -> dict[str, np.ndarray]:
    """The nominal footprint moved ``spread`` outward and placed ``lift`` above the ground
    for a body at ``body_height``, per LCS."""
    feet = robot.standing_feet_lcs(body_height)
    for leg in robot.leg_names:
        feet[leg] = feet[leg] + np.array([0.0, robot.params.side(leg) * spread, lift])
    return feet


def standing_pose(robot: RobotDescription) -> RobotPose:
    return RobotPose(robot.params.standing.body_height, robot.standing_joint_positions())


def lying_pose(robot: RobotDescription) -> RobotPose:
    lying = robot.params.lying
    feet = spread_feet_lcs(robot, lying.body_height, lying.lateral_spread, lying.foot_lift)
    return RobotPose(lying.body_height, robot.feet_to_joints(feet))


def hanging_pose(robot: RobotDescription) -> RobotPose:
    """Legs nearly straight down (shank just off its lower limit), feet clear of ground."""
    q = np.zeros(robot.num_joints)
    lowest = 0.0
    for leg in robot.leg_names:
        kin = robot.legs[leg]
        shank = kin.lower[2] + 0.05
        q_leg = np.array([0.0, -0.5 * shank, shank])
        q[robot.leg_slice(leg)] = q_leg
        lowest = min(lowest, robot.hip_positions[leg][2] + kin.forward(q_leg)[2])
    height = -lowest + robot.params.foot_radius + robot.params.hanging.clearance
    return RobotPose(height, q)


def named_pose(robot: RobotDescription, kind: str) -> RobotPose:
    makers = {"standing": standing_pose, "lying": lying_pose, "hanging": hanging_pose}
    if kind not in makers:
        raise ValueError(f"pose {kind!r} is unknown (poses: {', '.join(makers)})")
    return makers[kind](robot)
