"""Swing-leg trajectory optimization: paper eqs. (6)-(9), with Drake MathematicalProgram.

The decision variables are the 27 coordinates of the nine Bezier nodes (LCS). The cost is
eq. (7), integrated by Gauss-Legendre quadrature on each half of the swing:

    J_sw = int_0^T_sw  alpha |tau_j|^2 + beta P+(tau_j, q_dot) + gamma |tau_FB|^2  dt

with tau_j the joint torques and tau_FB the leg's reaction on the fuselage from the
single-leg inverse dynamics (SwingLegDynamics). The mechanical power term counts no
regeneration: each motor's power tau_i q_dot_i enters only when positive (energy the
motor must supply; braking is not recovered), through the smooth positive part
P+ = sum_i (P_i + sqrt(P_i^2 + eps^2)) / 2, which keeps the cost differentiable.

Constraints (eq. 8): start and end positions, start and end velocities equal to the
stance foot's LCS velocity -v, the mid-swing height -h_body + h_step, velocity continuity
at the junction (all linear in the nodes), and, at sample times along the whole curve,
the leg's reach, joint limits and joint speed limits (nonlinear, through the inverse
kinematics and the Jacobian).

Eq. (9) places the end points at +-v T_sw / 2, which is only right for duty 0.5: the
foot's stance stroke is v T_c, so here the swing starts at the rear end of the stance
stroke about the leg's nominal foothold, p0 = p_nom - v T_c / 2, and ends at its front
end, p_f = p_nom + v T_c / 2.

Gradients come from AutoDiffXd through the kinematics and the plant (no finite
differences). A solve that does not converge is returned with ``success = False`` and
the solver's status; callers must check it.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np
from pydrake.solvers import (
    IpoptSolver,
    MathematicalProgram,
    SnoptSolver,
    SolverOptions,
)

from smartgait.robot.description import RobotDescription
from smartgait.swing.baseline_curves import swing_reference
from smartgait.swing.bezier import NUM_NODES, weights, weights_at_junction
from smartgait.swing.leg_dynamics import SwingLegDynamics, solve3

SOLVERS = ("snopt", "ipopt")


@dataclasses.dataclass(frozen=True)
class CostWeights:
    """Weights of eq. (7): alpha on |tau_j|^2 [1/(N^2 m^2 s)], beta on positive mechanical
    power [1/J], gamma on |tau_FB|^2. The reaction term also carries the leg's weight,
    which no trajectory can remove, so gamma is kept small next to alpha."""

    alpha: float = 1.0
    beta: float = 1.0
    gamma: float = 0.01
    power_smoothing: float = 0.05  # eps of the smooth positive part [W]


@dataclasses.dataclass(frozen=True)
class SwingProblem:
    """One swing: leg, body velocity in the BCS, swing and stance times, step height."""

    leg: str
    velocity: tuple[float, float]  # body (vx, vy) [m/s]
    swing_time: float  # T_sw [s]
    stance_time: float  # T_c [s], sets the stance stroke v T_c
    step_height: float = 0.06  # [m] above the stance line at mid-swing
    body_height: float | None = None  # default: the robot's nominal height
    weights: CostWeights = CostWeights()
    quadrature_points: int = 6  # Gauss-Legendre points per half swing
    constraint_samples: int = 12  # workspace checks along the curve
    workspace_margin: float = 0.01  # [m] inside the leg's reach

    def validate(self, robot: RobotDescription) -> None:
        robot.leg_index(self.leg)
        if not self.swing_time > 0:
            raise ValueError(f"swing_time = {self.swing_time}: must be > 0")
        if not self.stance_time > 0:
            raise ValueError(f"stance_time = {self.stance_time}: must be > 0")
        if self.step_height < 0:
            raise ValueError(f"step_height = {self.step_height}: must be >= 0")
        if not all(np.isfinite(self.velocity)):
            raise ValueError(f"velocity = {self.velocity}: must be finite")


@dataclasses.dataclass
class SwingSolution:
    problem: SwingProblem
    nodes: np.ndarray  # 9 x 3, LCS
    cost: float
    success: bool
    status: str  # the solver's own result
    solver: str
    solve_time_s: float
    breakdown: dict  # electric, mechanical, reaction parts of the cost


class SwingCost:
    """Eq. (7) for one problem: evaluates curves given by nodes or by any function."""

    def __init__(
        self,
        robot: RobotDescription,
        problem: SwingProblem,
        dynamics: SwingLegDynamics | None = None,
    ):
        problem.validate(robot)
        self.robot = robot
        self.problem = problem
        self.dynamics = dynamics or SwingLegDynamics(robot, problem.leg)
        T = problem.swing_time
        x, w = np.polynomial.legendre.leggauss(problem.quadrature_points)
        half = 0.5 * T
        # Points on [0, T/2] and [T/2, T]; the open intervals keep each on its segment.
        self.times = np.concatenate([half * (x + 1) / 2, half + half * (x + 1) / 2])
        self.quadrature = np.concatenate([w, w]) * half / 2
        self._weights = [
            np.array([weights(t, T, order) for t in self.times]) for order in (0, 1, 2)
        ]
        h = problem.body_height or robot.params.standing.body_height
        nominal = robot.standing_feet_lcs(h)[problem.leg]
        v = np.array([problem.velocity[0], problem.velocity[1], 0.0])
        stroke = v * problem.stance_time
        self.start = nominal - 0.5 * stroke  # lift-off at the rear end of the stance
        self.end = nominal + 0.5 * stroke  # touch-down at its front end
        self.end_velocity = -v  # the stance foot's velocity in the LCS
        self.mid_height = nominal[2] + problem.step_height

    def integrand(self, state) -> tuple:
        weights_ = self.problem.weights
        tau, qdot, base = state.tau_joint, state.qdot, state.tau_base
        electric = tau @ tau
        eps = weights_.power_smoothing
        mechanical = sum(0.5 * (p + (p * p + eps * eps) ** 0.5) for p in tau * qdot)
        reaction = base @ base
        return electric, mechanical, reaction

    def evaluate_nodes(self, nodes) -> tuple:
        """(J_sw, electric, mechanical, reaction) for 9 x 3 nodes (float or AutoDiff)."""
        positions = self._weights[0] @ nodes
        velocities = self._weights[1] @ nodes
        accelerations = self._weights[2] @ nodes
        return self._integrate(zip(positions, velocities, accelerations, strict=True))

    def evaluate_function(self, curve) -> tuple:
        """The same for any curve(t) -> (p, v, a) in the LCS (e.g. the baselines)."""
        return self._integrate(curve(t) for t in self.times)

    def _integrate(self, samples) -> tuple:
        w = self.problem.weights
        totals = [0.0, 0.0, 0.0]
        for weight, (p, pd, pdd) in zip(self.quadrature, samples, strict=True):
            parts = self.integrand(self.dynamics.evaluate(p, pd, pdd))
            for i in range(3):
                totals[i] = totals[i] + weight * parts[i]
        electric, mechanical, reaction = totals
        cost = w.alpha * electric + w.beta * mechanical + w.gamma * reaction
        return cost, electric, mechanical, reaction

    def mean_abs_torque(self, curve) -> float:
        """Mean |tau| of the leg's motors over the swing (quadrature), for a curve(t)."""
        total = 0.0
        for weight, t in zip(self.quadrature, self.times, strict=True):
            state = self.dynamics.evaluate(*curve(t))
            total += weight * float(np.mean(np.abs(state.tau_joint)))
        return total / self.problem.swing_time


def baseline_curve(cost: SwingCost, kind: str):
    """A baseline (cycloid or polynomial) swing with the problem's end conditions, LCS.

    The families are defined at rest at both ends in the WCS (smartgait.swing.baseline_curves); the
    body moves at v, so in the LCS the curve is the WCS one minus the body's travel,
    and its end velocities are -v, as eq. (8) asks."""
    T, v_d = cost.problem.swing_time, cost.end_velocity
    world_end = cost.end - v_d * T  # the LCS end point plus the body's travel

    def curve(t):
        p, v, a = swing_reference(kind, cost.start, world_end, T, t / T, cost.problem.step_height)
        return p + v_d * t, v + v_d, a

    return curve


def initial_nodes(cost: SwingCost) -> np.ndarray:
    """Nodes of a simple curve meeting the linear conditions, to start the solver."""
    T, v = cost.problem.swing_time, cost.end_velocity
    p0, pf = cost.start, cost.end
    nodes = np.array([p0 + (pf - p0) * k / 8.0 for k in range(NUM_NODES)])
    nodes[1] = p0 + v * T / 8.0
    nodes[7] = pf - v * T / 8.0
    for k in (2, 3, 4, 5, 6):
        nodes[k, 2] = cost.mid_height
    return nodes


def _linear_conditions(cost: SwingCost):
    """Rows (A, b) over the flattened nodes for the equality conditions of eq. (8)."""
    T = cost.problem.swing_time
    rows, rhs = [], []

    def add(w, target, axes=(0, 1, 2)):
        for axis in axes:
            row = np.zeros((NUM_NODES, 3))
            row[:, axis] = w
            rows.append(row.ravel())
            rhs.append(target[axis])

    add(weights(0.0, T, 0), cost.start)
    add(weights(T, T, 0), cost.end)
    add(weights(0.0, T, 1), cost.end_velocity)
    add(weights(T, T, 1), cost.end_velocity)
    add(weights_at_junction(T, 0, 1), [0, 0, cost.mid_height], axes=(2,))
    add(weights_at_junction(T, 1, 0) - weights_at_junction(T, 1, 1), np.zeros(3))
    return np.array(rows), np.array(rhs)


def solve_swing(
    robot: RobotDescription,
    problem: SwingProblem,
    *,
    solver: str = "snopt",
    initial_guess: np.ndarray | None = None,
    dynamics: SwingLegDynamics | None = None,
) -> SwingSolution:
    """Optimizes one swing. Check ``success``: a failed solve is returned as such."""
    if solver not in SOLVERS:
        raise ValueError(f"solver {solver!r} is unknown (solvers: {', '.join(SOLVERS)})")
    cost = SwingCost(robot, problem, dynamics)
    kin = robot.legs[problem.leg]
    prog = MathematicalProgram()
    x = prog.NewContinuousVariables(NUM_NODES * 3, "N")
    A, b = _linear_conditions(cost)
    prog.AddLinearEqualityConstraint(A, b, x)

    def total(flat):
        return cost.evaluate_nodes(np.asarray(flat).reshape(NUM_NODES, 3))[0]

    prog.AddCost(total, x)

    samples = np.linspace(0.0, problem.swing_time, problem.constraint_samples + 2)[1:-1]
    sample_weights = np.array([weights(t, problem.swing_time, 0) for t in samples])
    sample_speeds = np.array([weights(t, problem.swing_time, 1) for t in samples])
    speed_limit = robot.velocity_limits[robot.leg_slice(problem.leg)]
    d = abs(kin.lateral_offset)
    margin = problem.workspace_margin

    def workspace(flat):
        nodes = np.asarray(flat).reshape(NUM_NODES, 3)
        out = []
        for p in sample_weights @ nodes:
            yz = p[1] * p[1] + p[2] * p[2]
            out.append(yz)  # outside the hip's lateral offset
            out.append(p[0] * p[0] + yz - d * d)  # squared reach from the thigh joint
        for p, v in zip(sample_weights @ nodes, sample_speeds @ nodes, strict=True):
            q = kin.inverse_any(p)
            out.extend(q)
            out.extend(solve3(kin.jacobian(q), v))  # joint speeds, within the motors' limits
        return np.array(out)

    n = len(samples)
    lower = [((d + margin) ** 2, (kin.reach_min + margin) ** 2)] * n
    upper = [(np.inf, (kin.reach_max - margin) ** 2)] * n
    lower = [v for pair in lower for v in pair] + list(np.tile(np.r_[kin.lower, -speed_limit], n))
    upper = [v for pair in upper for v in pair] + list(np.tile(np.r_[kin.upper, speed_limit], n))
    prog.AddConstraint(workspace, np.array(lower), np.array(upper), x)

    guess = initial_nodes(cost) if initial_guess is None else np.asarray(initial_guess)
    options = SolverOptions()
    if solver == "snopt":
        backend = SnoptSolver()
        options.SetOption(backend.solver_id(), "Major optimality tolerance", 1e-5)
        options.SetOption(backend.solver_id(), "Major feasibility tolerance", 1e-7)
    else:
        backend = IpoptSolver()
        options.SetOption(backend.solver_id(), "tol", 1e-6)
        options.SetOption(backend.solver_id(), "print_level", 0)
    if not backend.available():
        raise RuntimeError(f"{solver} is not available in this Drake build")
    start = time.perf_counter()
    result = backend.Solve(prog, guess.ravel(), options)
    elapsed = time.perf_counter() - start
    nodes = result.GetSolution(x).reshape(NUM_NODES, 3)
    value, electric, mechanical, reaction = cost.evaluate_nodes(nodes)
    details = result.get_solver_details()
    info = getattr(details, "info", None)
    status = f"{result.get_solution_result().name}" + (
        f" (info {info})" if info is not None else ""
    )
    return SwingSolution(
        problem=problem,
        nodes=nodes,
        cost=float(value),
        success=result.is_success(),
        status=status,
        solver=solver,
        solve_time_s=elapsed,
        breakdown={
            "electric": float(electric),
            "mechanical": float(mechanical),
            "reaction": float(reaction),
        },
    )


__all__ = [
    "CostWeights",
    "SwingCost",
    "SwingProblem",
    "SwingSolution",
    "baseline_curve",
    "initial_nodes",
    "solve_swing",
]
