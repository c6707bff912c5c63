"""Experiment 4.1: cycloid, symmetric polynomial and optimized swings compared.

Offline: J_sw and the mean |tau| of the leg's motors over the swing, for the same end
conditions, at several speeds. Closed loop: tripod walks at the same gait and speed with
each trajectory; the mean |tau| of the back-right leg's motors while it swings. Both are
normalized to cycloid = 100, as the paper's Table 1.
"""

from __future__ import annotations

import numpy as np

from smartgait.robot.description import RobotDescription
from smartgait.swing.bezier import TwoSegmentBezier
from smartgait.swing.optimization import SwingCost, SwingProblem, baseline_curve, solve_swing

KINDS = ("cycloid", "polynomial", "optimized")


def solve_with_baselines(
    robot: RobotDescription,
    leg: str,
    speed: float,
    swing_time: float,
    stance_time: float,
    step_height: float,
):
    """(cost, optimized solution, kind -> curve(t) in the LCS) for a forward swing."""
    problem = SwingProblem(
        leg=leg,
        velocity=(float(speed), 0.0),
        swing_time=swing_time,
        stance_time=stance_time,
        step_height=step_height,
    )
    cost = SwingCost(robot, problem)
    solution = solve_swing(robot, problem, dynamics=cost.dynamics)
    curves = {kind: baseline_curve(cost, kind) for kind in KINDS[:2]}
    curves["optimized"] = TwoSegmentBezier(solution.nodes, swing_time).evaluate
    return cost, solution, curves


def offline_comparison(
    robot: RobotDescription,
    leg: str,
    speeds,
    swing_time: float,
    stance_time: float,
    step_height: float,
) -> dict:
    """Per speed: J_sw and mean |tau| of each kind, and how far the optimum leaves the
    vertical plane through its end points."""
    rows = {}
    for speed in speeds:
        cost, solution, curves = solve_with_baselines(
            robot, leg, speed, swing_time, stance_time, step_height
        )
        row = {
            "converged": solution.success,
            "status": solution.status,
            "solve_time_s": solution.solve_time_s,
        }
        for kind, curve in curves.items():
            row[kind] = {
                "J_sw": float(cost.evaluate_function(curve)[0]),
                "mean_abs_torque_nm": cost.mean_abs_torque(curve),
            }
        for kind in KINDS:
            row[kind]["relative_pct"] = (
                100.0 * row[kind]["mean_abs_torque_nm"] / row["cycloid"]["mean_abs_torque_nm"]
            )
            row[kind]["J_sw_relative_pct"] = 100.0 * row[kind]["J_sw"] / row["cycloid"]["J_sw"]
        row["out_of_plane_m"] = out_of_plane_distance(curves["optimized"], cost)
        rows[f"{speed:.2f}"] = row
    return rows


def out_of_plane_distance(curve, cost: SwingCost, samples: int = 60) -> float:
    """Largest distance of a swing (in the WCS, body moving at v) from the vertical plane
    through its end points: zero for the geometric baselines."""
    T, v = cost.problem.swing_time, -cost.end_velocity
    points = np.array([curve(t)[0] + v * t for t in np.linspace(0, T, samples)])
    chord = points[-1] - points[0]
    horizontal = np.array([chord[0], chord[1], 0.0])
    if np.linalg.norm(horizontal) < 1e-9:
        return 0.0
    normal = np.cross(horizontal / np.linalg.norm(horizontal), [0.0, 0.0, 1.0])
    return float(np.max(np.abs((points - points[0]) @ normal)))


def curves_for_plot(
    robot: RobotDescription,
    leg: str,
    speed: float,
    swing_time: float,
    stance_time: float,
    step_height: float,
    samples: int = 80,
) -> dict:
    """Sampled WCS foot paths, tip x, joint speeds and torques of each kind."""
    cost, _, curves = solve_with_baselines(robot, leg, speed, swing_time, stance_time, step_height)
    out = {}
    hip = robot.hip_positions[leg]
    v = np.array([speed, 0.0, 0.0])
    for kind, curve in curves.items():
        times = np.linspace(0.0, swing_time, samples)
        path, qdot, tau = [], [], []
        for t in times:
            p, pd, pdd = curve(t)
            state = cost.dynamics.evaluate(p, pd, pdd)
            path.append(hip + p + v * t)
            qdot.append(state.qdot)
            tau.append(state.tau_joint)
        out[kind] = {
            "time": times,
            "path": np.array(path),
            "qdot": np.array(qdot),
            "tau": np.array(tau),
        }
    return out
