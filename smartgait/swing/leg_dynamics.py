"""Single-leg inverse dynamics along a foot trajectory: paper eqs. (2)-(5).

From a foot position, velocity and acceleration in the LCS: joint angles by closed-form
inverse kinematics (2), joint speeds q_dot = J^-1 p_dot (3), joint accelerations
q_ddot = J^-1 (p_ddot - J_dot q_dot) (4), then inverse dynamics of the floating-base
single-leg MultibodyPlant with its base held at rest (5): the joint torques tau_j and
the generalized force on the base tau_FB, the leg's reaction on the fuselage (the
base is massless, so nothing of the fuselage's own weight is in it). Reflected rotor
inertia is part of the plant. Works in float and in AutoDiffXd (for gradients).
"""

from __future__ import annotations

import dataclasses

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.multibody.tree import JacobianWrtVariable, MultibodyForces_

from smartgait.robot.description import RobotDescription
from smartgait.robot.single_leg import make_single_leg_plant


def solve3(A, b):
    """x with A x = b for a 3x3 A, by Cramer's rule (works for object arrays)."""

    def det(m):
        return (
            m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
            - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
            + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
        )

    d = det(A)
    x = []
    for i in range(3):
        m = [[b[r] if c == i else A[r][c] for c in range(3)] for r in range(3)]
        x.append(det(m) / d)
    return np.array(x)


@dataclasses.dataclass
class LegState:
    q: np.ndarray
    qdot: np.ndarray
    qddot: np.ndarray
    tau_joint: np.ndarray  # 3 joint torques [N m]
    tau_base: np.ndarray  # 6: reaction torque (3) and force (3) on the fuselage, LCS


class SwingLegDynamics:
    """Inverse dynamics of one leg of ``robot`` along LCS foot motions."""

    def __init__(self, robot: RobotDescription, leg: str):
        self.robot = robot
        self.leg = leg
        self.kinematics = robot.legs[leg]
        self.model = make_single_leg_plant(robot, leg)
        self._plants = {float: self.model.plant, AutoDiffXd: self.model.plant.ToAutoDiffXd()}
        self._contexts = {k: p.CreateDefaultContext() for k, p in self._plants.items()}
        self._forces = {k: MultibodyForces_[k](p) for k, p in self._plants.items()}

    def evaluate(self, p, pdot, pddot) -> LegState:
        """The leg's state and torques for foot position/velocity/acceleration (LCS)."""
        kind = AutoDiffXd if np.asarray(p).dtype == object else float
        plant, context = self._plants[kind], self._contexts[kind]
        m = self.model
        zero = kind(0.0)
        q = self.kinematics.inverse_any(p)
        J = self.kinematics.jacobian(q)
        qdot = solve3(J, pdot)
        # Base at rest at the identity (the LCS never moves in itself), joints at q.
        positions = np.array([zero] * plant.num_positions())
        positions[m.q_base_quaternion_w] = kind(1.0)
        positions[m.q_joint_index] = q
        velocities = np.array([zero] * plant.num_velocities())
        velocities[m.v_joint_index] = qdot
        plant.SetPositions(context, positions)
        plant.SetVelocities(context, velocities)
        foot = plant.GetFrameByName(f"{self.leg}_foot")
        world = plant.world_frame()
        bias = plant.CalcBiasTranslationalAcceleration(
            context, JacobianWrtVariable.kV, foot, np.zeros(3), world, world
        ).ravel()
        qddot = solve3(J, np.asarray(pddot) - bias)
        accelerations = np.array([zero] * plant.num_velocities())
        accelerations[m.v_joint_index] = qddot
        # Drake's inverse dynamics counts only the forces it is given: add gravity (and
        # joint damping, which the motors must overcome too) from the force elements.
        forces = self._forces[kind]
        plant.CalcForceElementsContribution(context, forces)
        tau = plant.CalcInverseDynamics(context, accelerations, forces)
        return LegState(q, qdot, qddot, tau[m.v_joint_index], tau[m.v_base_index])
