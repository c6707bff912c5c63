"""Static feed-forward for a standing robot: leg gravity plus the body weight shared
over the supporting feet.

Assumes a level body (BCS axes parallel to the WCS), which holds for the stand-up and
the hold; a walking controller uses its own whole-body dynamics instead.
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
    feet_bcs: dict[str, np.ndarray],
    com_bcs: np.ndarray,
    weights: dict[str, float],
    weight: float,
) -> dict[str, float]:
    """Vertical foot forces that carry ``weight`` [N] with no moment about the CoM.

    Minimizes sum(f_i^2 / w_i) subject to force and moment balance, so a leg with
    weight w_i = 0 carries nothing and legs share in proportion to w_i otherwise. Forces
    that would pull (the CoM outside the support) are clipped to zero.
    """
    legs = [leg for leg, w in weights.items() if w > 1e-9]
    if weight <= 0 or not legs:
        return {leg: 0.0 for leg in feet_bcs}
    A = np.array(
        [
            np.ones(len(legs)),
            [feet_bcs[leg][0] - com_bcs[0] for leg in legs],
            [feet_bcs[leg][1] - com_bcs[1] for leg in legs],
        ]
    )
    W = np.diag([weights[leg] for leg in legs])
    b = np.array([weight, 0.0, 0.0])
    # Least squares in the weighted metric; lstsq copes with collinear supports.
    multipliers = np.linalg.lstsq(A @ W @ A.T, b, rcond=1e-9)[0]
    f = np.maximum(W @ A.T @ multipliers, 0.0)
    forces = {leg: 0.0 for leg in feet_bcs}
    forces.update(dict(zip(legs, f, strict=True)))
    return forces


class StaticSupport:
    """Feed-forward joint torques for a level robot standing on some of its feet."""

    def __init__(self, robot: RobotDescription, plant: MultibodyPlant):
        self.robot = robot
        self.plant = plant
        instance = plant.GetModelInstanceByName(robot.name)
        self._joint_q_index = np.array(
            [plant.GetJointByName(n, instance).position_start() for n in robot.joint_names]
        )
        self._joint_v_index = np.array(
            [plant.GetJointByName(n, instance).velocity_start() for n in robot.joint_names]
        )
        g = float(np.linalg.norm(plant.gravity_field().gravity_vector()))
        self._weight = robot.total_mass * g

    def set_joint_positions(self, plant_context: Context, q: np.ndarray) -> None:
        """Puts the body at the origin, level, and the joints at q."""
        positions = self.plant.GetPositions(plant_context)
        positions[:4] = [1.0, 0.0, 0.0, 0.0]
        positions[4:7] = 0.0
        positions[self._joint_q_index] = q
        self.plant.SetPositions(plant_context, positions)

    def torques(
        self, plant_context: Context, q: np.ndarray, load: float, weights: dict[str, float]
    ) -> np.ndarray:
        """Joint torques holding the legs against gravity and ``load`` x the robot's
        weight on the feet (shared by ``weights``); plant_context must hold q."""
        gravity = self.plant.CalcGravityGeneralizedForces(plant_context)[self._joint_v_index]
        tau = -gravity
        if load > 0:
            feet = self.robot.feet_bcs(q)
            com = self.plant.CalcCenterOfMassPositionInWorld(plant_context)
            forces = vertical_support_forces(feet, com, weights, load * self._weight)
            for leg in self.robot.leg_names:
                if forces[leg] > 0:
                    i = self.robot.leg_slice(leg)
                    J = self.robot.legs[leg].jacobian(q[i])
                    # The ground pushes the foot up with f; the joints hold it: tau = -J^T f.
                    tau[i] -= J.T @ np.array([0.0, 0.0, forces[leg]])
        return tau
