"""Static feed-forward for a standing robot: leg gravity plus the body weight shared
over the supporting feet, for the body's attitude as the IMU measures it (level, or
tilted on a slope or an obstacle), and the converse: the ground's force on each foot
from the torques the drives apply.

A walking controller uses its own whole-body dynamics instead.
"""

from __future__ import annotations

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import Context

from smartgait.robot.description import RobotDescription, add_robot_to_plant


def make_control_plant(robot: RobotDescription) -> MultibodyPlant:
    """A continuous MultibodyPlant of the robot alone (no geometry, no world), for
    controllers to evaluate dynamics on."""
    plant = MultibodyPlant(0.0)
    add_robot_to_plant(plant, robot.params)
    plant.Finalize()
    return plant


def vertical_support_forces(
    feet: dict[str, np.ndarray],
    com: np.ndarray,
    weights: dict[str, float],
    weight: float,
) -> dict[str, float]:
    """Vertical foot forces that carry ``weight`` [N] with no moment about the CoM.

    ``feet`` and ``com`` are positions in a frame whose z axis points up (against
    gravity); only their horizontal coordinates matter. Minimizes sum(f_i^2 / w_i)
    subject to force and moment balance, so a leg with weight w_i = 0 carries nothing
    and legs share in proportion to w_i otherwise. Forces that would pull (the CoM
    outside the support) are clipped to zero.
    """
    legs = [leg for leg, w in weights.items() if w > 1e-9]
    if weight <= 0 or not legs:
        return {leg: 0.0 for leg in feet}
    A = np.array(
        [
            np.ones(len(legs)),
            [feet[leg][0] - com[0] for leg in legs],
            [feet[leg][1] - com[1] for leg in legs],
        ]
    )
    W = np.diag([weights[leg] for leg in legs])
    b = np.array([weight, 0.0, 0.0])
    # Least squares in the weighted metric; lstsq copes with collinear supports.
    multipliers = np.linalg.lstsq(A @ W @ A.T, b, rcond=1e-9)[0]
    f = np.maximum(W @ A.T @ multipliers, 0.0)
    forces = {leg: 0.0 for leg in feet}
    forces.update(dict(zip(legs, f, strict=True)))
    return forces


LEVEL = np.array([1.0, 0.0, 0.0, 0.0])
"""The level body's orientation, quaternion [w, x, y, z]."""


class StaticSupport:
    """Feed-forward joint torques for a robot standing on some of its feet, its body at
    a given attitude; and the foot forces a set of joint torques holds."""

    def __init__(self, robot: RobotDescription, plant: MultibodyPlant):
        self.robot = robot
        self.plant = plant
        instance = plant.GetModelInstanceByName(robot.name)
        self._body = plant.GetBodyByName("body", instance)
        self._joint_q_index = np.array(
            [plant.GetJointByName(n, instance).position_start() for n in robot.joint_names]
        )
        self._joint_v_index = np.array(
            [plant.GetJointByName(n, instance).velocity_start() for n in robot.joint_names]
        )
        g = float(np.linalg.norm(plant.gravity_field().gravity_vector()))
        self._weight = robot.total_mass * g

    def set_joint_positions(
        self, plant_context: Context, q: np.ndarray, orientation: np.ndarray = LEVEL
    ) -> None:
        """Puts the body at the origin with ``orientation`` (a unit quaternion [w, x, y,
        z], body to world: the IMU's attitude) and the joints at q."""
        positions = self.plant.GetPositions(plant_context)
        positions[:4] = orientation
        positions[4:7] = 0.0
        positions[self._joint_q_index] = q
        self.plant.SetPositions(plant_context, positions)

    def _rotation(self, plant_context: Context) -> np.ndarray:
        return self.plant.EvalBodyPoseInWorld(plant_context, self._body).rotation().matrix()

    def torques(
        self, plant_context: Context, q: np.ndarray, load: float, weights: dict[str, float]
    ) -> np.ndarray:
        """Joint torques holding the legs against gravity and ``load`` x the robot's
        weight on the feet (shared by ``weights``); plant_context must hold q and the
        body's attitude (set_joint_positions). The feet push straight up, against
        gravity, whatever the body's attitude."""
        gravity = self.plant.CalcGravityGeneralizedForces(plant_context)[self._joint_v_index]
        tau = -gravity
        if load > 0:
            R = self._rotation(plant_context)
            feet_bcs = self.robot.feet_bcs(q)
            feet = {leg: R @ p for leg, p in feet_bcs.items()}
            com = self.plant.CalcCenterOfMassPositionInWorld(plant_context)
            forces = vertical_support_forces(feet, com, weights, load * self._weight)
            up_bcs = R.T @ np.array([0.0, 0.0, 1.0])
            for leg in self.robot.leg_names:
                if forces[leg] > 0:
                    i = self.robot.leg_slice(leg)
                    J = self.robot.legs[leg].jacobian(q[i])
                    # The ground pushes the foot up with f; the joints hold it: tau = -J^T f.
                    tau[i] -= J.T @ (forces[leg] * up_bcs)
        return tau

    def foot_forces(
        self, plant_context: Context, q: np.ndarray, tau: np.ndarray
    ) -> dict[str, np.ndarray]:
        """The ground's force on each foot [N], world axes, that joint torques ``tau``
        hold at rest (the converse of ``torques``: tau = -gravity - J^T f per leg).
        Quasi-static: a leg's own acceleration is left out, which is what a slowly
        moving leg allows. plant_context must hold q and the attitude."""
        gravity = self.plant.CalcGravityGeneralizedForces(plant_context)[self._joint_v_index]
        R = self._rotation(plant_context)
        forces = {}
        for leg in self.robot.leg_names:
            i = self.robot.leg_slice(leg)
            J = self.robot.legs[leg].jacobian(q[i])
            f_bcs = -np.linalg.solve(J.T, tau[i] + gravity[i])
            forces[leg] = R @ f_bcs
        return forces
