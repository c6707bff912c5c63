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

from smartgait.robot.all_legs import AllLegsKinematics
from smartgait.robot.description import RobotDescription, add_robot_to_plant


def make_control_plant(robot: RobotDescription) -> MultibodyPlant:
    """A continuous MultibodyPlant of the robot alone (no geometry, no world), for
    controllers to evaluate dynamics on."""
    plant = MultibodyPlant(0.0)
    add_robot_to_plant(plant, robot.params)
    plant.Finalize()
    return plant


def vertical_support_forces(
    feet: np.ndarray, com: np.ndarray, weights: np.ndarray, weight: float
) -> np.ndarray:
    """Vertical foot forces that carry ``weight`` [N] with no moment about the CoM.

    ``feet`` (legs, 3) and ``com`` (3,) are positions in a frame whose z axis points up
    (against gravity); only their horizontal coordinates matter. Minimizes
    sum(f_i^2 / w_i) subject to force and moment balance, so a leg with weight w_i = 0
    carries nothing and legs share in proportion to w_i otherwise. Forces that would pull
    (the CoM outside the support) are clipped to zero. Returns (legs,).
    """
    # A leg of weight 0 (or below, or NaN) carries nothing.
    weights = np.asarray(weights, float)
    weights = np.where(weights > 1e-9, weights, 0.0)
    forces = np.zeros(len(weights))
    if weight <= 0 or not np.any(weights > 1e-9):
        return forces
    # f_i = w_i (m0 + m1 x_i + m2 y_i), (x_i, y_i) the lever arms about the CoM, with
    # M m = [weight, 0, 0] for the force and the two moments: M = A W A^T, its entries
    # the weighted sums below. Its inverse's first column by cofactors, on floats (a
    # numpy solve of a 3x3 costs ten times as much); a support on a line (or one foot)
    # makes M singular: least squares then.
    x, y = feet[:, 0] - com[0], feet[:, 1] - com[1]
    wx, wy = weights * x, weights * y
    s0, sx, sy = float(weights.sum()), float(wx.sum()), float(wy.sum())
    sxx, sxy, syy = float(wx @ x), float(wx @ y), float(wy @ y)
    c0, c1, c2 = sxx * syy - sxy * sxy, sxy * sy - sx * syy, sx * sxy - sxx * sy
    det = s0 * c0 + sx * c1 + sy * c2
    scale = max(abs(s0), abs(sx), abs(sy), abs(sxx), abs(sxy), abs(syy))
    if abs(det) > 1e-12 * scale**3:
        m0, m1, m2 = (weight * c / det for c in (c0, c1, c2))
    else:
        M = np.array([[s0, sx, sy], [sx, sxx, sxy], [sy, sxy, syy]])
        m0, m1, m2 = np.linalg.lstsq(M, [weight, 0.0, 0.0], rcond=1e-9)[0]
    return np.maximum(weights * (m0 + m1 * x + m2 * y), 0.0)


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
        self._kinematics = AllLegsKinematics(robot)
        # The einsum in torques writes leg after leg, hip/thigh/shank: the joint order.
        if [robot.leg_slice(leg) for leg in robot.leg_names] != [
            slice(3 * i, 3 * i + 3) for i in range(len(robot.leg_names))
        ]:
            raise ValueError("StaticSupport: the joints are not leg by leg in leg order")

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
            feet = self._kinematics.feet_bcs(q) @ R.T  # world axes about the body
            com = self.plant.CalcCenterOfMassPositionInWorld(plant_context)
            shares = np.array([weights.get(leg, 0.0) for leg in self.robot.leg_names])
            forces = vertical_support_forces(feet, com, shares, load * self._weight)
            # The ground pushes each foot up (world z, R^T e_z in the BCS) with f; the
            # joints hold it: tau = -J^T f, every leg at once.
            up_bcs = R[2, :]
            pushes = forces[:, None] * up_bcs  # (legs, 3)
            tau -= np.einsum("lij,li->lj", self._kinematics.jacobians(q), pushes).ravel()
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
