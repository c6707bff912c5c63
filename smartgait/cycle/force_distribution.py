"""Support torques of the contact legs: the force-distribution QP of eqs. (11)-(13).

With the body level and still, the feet must carry the robot's weight with no moment
about its centre of mass. A stance leg's joint torques tau_i hold its foot force f_i (the
ground's push on the foot) when tau_i = -J_i^T f_i (J_i the foot Jacobian in the LCS), so
f_i = -J_i^-T tau_i and eq. (12) reads A tau = b with b = [m g; 0]. Eq. (13):

    minimize  |A tau - b|_W^2 + |tau|^2
    s.t.      friction pyramid on each f_i (normal force >= 0), |tau| <= tau_max,
              f_i = 0 for a leg in swing,

solved with Drake's MathematicalProgram and OSQP. The program is built once per robot
and updated in place (ForceDistribution.solve), since module B solves it thousands of
times. W weighs balance far above the torques, so balance holds to well under 0.1% of
the weight wherever it is feasible.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from pydrake.solvers import MathematicalProgram, OsqpSolver, SolverOptions

from smartgait.geometry import STANDARD_GRAVITY
from smartgait.robot.description import RobotDescription

BALANCE_WEIGHT = 1e6
"""W of eq. (13): weight of the balance residual against the torque norm."""


@dataclasses.dataclass
class SupportSolution:
    success: bool
    torques: dict[str, np.ndarray]  # leg -> 3 joint torques (zero for swing legs)
    forces: dict[str, np.ndarray]  # leg -> foot force (ground on foot), BCS
    residual: np.ndarray  # A tau - b: net force (3) and moment (3) error


class ForceDistribution:
    """The QP of eq. (13) for one robot, built once."""

    def __init__(
        self,
        robot: RobotDescription,
        friction: float | None = None,
        gravity: float = STANDARD_GRAVITY,
    ):
        self.robot = robot
        self.legs = robot.leg_names
        self.mu = robot.params.friction if friction is None else friction
        self.weight = robot.total_mass * gravity
        n = 3 * len(self.legs)
        self._n = n
        self.prog = MathematicalProgram()
        self._tau = self.prog.NewContinuousVariables(n, "tau")
        self._cost = self.prog.AddQuadraticCost(np.eye(n), np.zeros(n), self._tau, is_convex=True)
        # Friction pyramid and unilateral normal force, per leg, on f = -J^-T tau: rows are
        # updated with each leg's Jacobian. Five rows per leg.
        self._friction = self.prog.AddLinearConstraint(
            np.zeros((5 * len(self.legs), n)),
            np.full(5 * len(self.legs), -np.inf),
            np.zeros(5 * len(self.legs)),
            self._tau,
        )
        self._bounds = self.prog.AddBoundingBoxConstraint(
            -np.tile(robot.effort_limits[:3], len(self.legs)),
            np.tile(robot.effort_limits[:3], len(self.legs)),
            self._tau,
        )
        self._limits = np.concatenate(
            [robot.effort_limits[robot.leg_slice(leg)] for leg in self.legs]
        )
        self._solver = OsqpSolver()
        self._options = SolverOptions()
        for name, value in (
            ("eps_abs", 1e-7),
            ("eps_rel", 1e-7),
            ("max_iter", 20000),
            ("polishing", 0),
            ("verbose", 0),
        ):
            self._options.SetOption(self._solver.solver_id(), name, value)
        pyramid = np.array(
            [[1, 0, -self.mu], [-1, 0, -self.mu], [0, 1, -self.mu], [0, -1, -self.mu], [0, 0, -1.0]]
        )
        self._pyramid = pyramid

    def balance_matrix(self, feet_bcs: dict, q: np.ndarray, com: np.ndarray):
        """A and b of eq. (12), and each leg's force map f_i = G_i tau_i."""
        n = self._n
        A = np.zeros((6, n))
        maps = {}
        for i, leg in enumerate(self.legs):
            J = self.robot.legs[leg].jacobian(q[self.robot.leg_slice(leg)])
            G = -np.linalg.inv(J.T)  # f_i = G tau_i
            maps[leg] = G
            lever = feet_bcs[leg] - com
            cross = np.array(
                [[0, -lever[2], lever[1]], [lever[2], 0, -lever[0]], [-lever[1], lever[0], 0]]
            )
            A[:3, 3 * i : 3 * i + 3] = G
            A[3:, 3 * i : 3 * i + 3] = cross @ G
        b = np.array([0.0, 0.0, self.weight, 0.0, 0.0, 0.0])
        return A, b, maps

    def solve(
        self,
        q: np.ndarray,
        stance: dict[str, bool],
        com: np.ndarray | None = None,
        guess: np.ndarray | None = None,
    ) -> SupportSolution:
        """Support torques for joint angles q (the robot's 18) with the legs in ``stance``.

        ``com`` is the centre of mass in the BCS (default: the body centre)."""
        com = np.zeros(3) if com is None else np.asarray(com, float)
        feet = self.robot.feet_bcs(q)
        A, b, maps = self.balance_matrix(feet, q, com)
        n = self._n
        Q = 2.0 * (BALANCE_WEIGHT * A.T @ A + np.eye(n))
        c = -2.0 * BALANCE_WEIGHT * A.T @ b
        self._cost.evaluator().UpdateCoefficients(Q, c, 0.0, is_convex=True)
        rows = np.zeros((5 * len(self.legs), n))
        lower = -self._limits.copy()
        upper = self._limits.copy()
        for i, leg in enumerate(self.legs):
            rows[5 * i : 5 * i + 5, 3 * i : 3 * i + 3] = self._pyramid @ maps[leg]
            if not stance[leg]:
                lower[3 * i : 3 * i + 3] = upper[3 * i : 3 * i + 3] = 0.0  # no force in swing
        self._friction.evaluator().UpdateCoefficients(
            rows, np.full(len(rows), -np.inf), np.zeros(len(rows))
        )
        self._bounds.evaluator().UpdateLowerBound(lower)
        self._bounds.evaluator().UpdateUpperBound(upper)
        result = self._solver.Solve(self.prog, guess, self._options)
        tau = result.GetSolution(self._tau) if result.is_success() else np.zeros(n)
        # Swing legs are bounded to zero; drop the solver's tolerance-level residue there.
        torques = {
            leg: tau[3 * i : 3 * i + 3] if stance[leg] else np.zeros(3)
            for i, leg in enumerate(self.legs)
        }
        tau = np.concatenate([torques[leg] for leg in self.legs])
        forces = {leg: maps[leg] @ torques[leg] for leg in self.legs}
        return SupportSolution(result.is_success(), torques, forces, A @ tau - b)
