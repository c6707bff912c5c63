"""Module A: the Bezier curve, the single-leg dynamics and the swing optimization."""

import numpy as np
import pytest
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import MultibodyForces

from smartgait.robot.description import add_robot_to_plant
from smartgait.swing.bezier import TwoSegmentBezier, weights
from smartgait.swing.leg_dynamics import SwingLegDynamics
from smartgait.swing.optimization import (
    SwingCost,
    SwingProblem,
    baseline_curve,
    solve_swing,
)

FORWARD = SwingProblem(leg="BR", velocity=(0.3, 0.0), swing_time=0.315, stance_time=0.385)


@pytest.fixture(scope="module")
def forward_solution(robot):
    return solve_swing(robot, FORWARD)


def test_bezier_derivatives_are_consistent():
    rng = np.random.default_rng(0)
    curve = TwoSegmentBezier(rng.normal(size=(9, 3)), 0.4)
    for t in (0.05, 0.13, 0.31):
        h = 1e-5  # central differences
        _, v, a = curve.evaluate(t)
        dp = (curve.position(t + h) - curve.position(t - h)) / (2 * h)
        dv = (curve.velocity(t + h) - curve.velocity(t - h)) / (2 * h)
        np.testing.assert_allclose(dp, v, rtol=1e-6, atol=1e-6)
        np.testing.assert_allclose(dv, a, rtol=1e-6, atol=1e-5)
    # Partition of unity: the weights of a position sum to one.
    assert weights(0.27, 0.4, 0).sum() == pytest.approx(1.0)
    # evaluate() (the planner's one-product path) is the node weights' answer.
    for t in (0.0, 0.05, 0.2, 0.31, 0.4):
        p, v, a = curve.evaluate(t)
        np.testing.assert_allclose(p, weights(t, 0.4, 0) @ curve.nodes, atol=1e-12)
        np.testing.assert_allclose(v, weights(t, 0.4, 1) @ curve.nodes, atol=1e-10)
        np.testing.assert_allclose(a, weights(t, 0.4, 2) @ curve.nodes, atol=1e-8)


def test_optimized_curve_meets_the_boundary_and_continuity_conditions(forward_solution, robot):
    assert forward_solution.success, forward_solution.status
    cost = SwingCost(robot, FORWARD)
    T = FORWARD.swing_time
    curve = TwoSegmentBezier(forward_solution.nodes, T)
    np.testing.assert_allclose(curve.position(0.0), cost.start, atol=1e-9)
    np.testing.assert_allclose(curve.position(T), cost.end, atol=1e-9)
    np.testing.assert_allclose(curve.velocity(0.0), cost.end_velocity, atol=1e-9)
    np.testing.assert_allclose(curve.velocity(T), cost.end_velocity, atol=1e-9)
    assert curve.position(T / 2)[2] == pytest.approx(cost.mid_height, abs=1e-9)
    nodes = forward_solution.nodes
    # Velocity continuity at the junction: 4 (N5 - N4) = 4 (N6 - N5) on both sides.
    np.testing.assert_allclose(nodes[4] - nodes[3], nodes[5] - nodes[4], atol=1e-9)
    # And along the whole curve the leg stays inside its joint limits.
    kin = robot.legs["BR"]
    for t in np.linspace(0, T, 40):
        kin.check_joint_limits(kin.inverse(curve.position(t)))


def test_single_leg_dynamics_matches_the_full_robot(robot):
    dynamics = SwingLegDynamics(robot, "FL")
    p = robot.standing_feet_lcs()["FL"] + np.array([0.03, 0.01, 0.05])
    state = dynamics.evaluate(p, np.array([0.6, 0.1, 0.3]), np.array([2.0, -1.0, -4.0]))
    full = MultibodyPlant(0.0)
    add_robot_to_plant(full, robot.params)
    full.Finalize()
    context = full.CreateDefaultContext()
    joints = [full.GetJointByName(f"FL_{k}") for k in ("hip", "thigh", "shank")]
    q = full.GetPositions(context)
    v = np.zeros(full.num_velocities())
    a = np.zeros_like(v)
    for joint, qi, vi, ai in zip(joints, state.q, state.qdot, state.qddot, strict=True):
        q[joint.position_start()] = qi
        v[joint.velocity_start()] = vi
        a[joint.velocity_start()] = ai
    full.SetPositions(context, q)
    full.SetVelocities(context, v)
    # The foot moves as asked: forward kinematics and the foot velocity agree.
    foot = full.GetFrameByName("FL_foot")
    body = full.GetBodyByName("body").body_frame()
    np.testing.assert_allclose(
        foot.CalcPose(context, body).translation(), robot.hip_positions["FL"] + p, atol=1e-10
    )
    forces = MultibodyForces(full)
    full.CalcForceElementsContribution(context, forces)
    tau = full.CalcInverseDynamics(context, a, forces)
    np.testing.assert_allclose(
        state.tau_joint, tau[[j.velocity_start() for j in joints]], atol=1e-9
    )


def test_optimization_converges_and_beats_both_baselines(forward_solution, robot):
    assert forward_solution.success, forward_solution.status
    cost = SwingCost(robot, FORWARD)
    cycloid = cost.evaluate_function(baseline_curve(cost, "cycloid"))[0]
    polynomial = cost.evaluate_function(baseline_curve(cost, "polynomial"))[0]
    assert forward_solution.cost < polynomial < cycloid
    # The optimum is a real improvement, not solver noise.
    assert forward_solution.cost < 0.9 * polynomial


def test_ipopt_finds_the_same_optimum(forward_solution, robot):
    ipopt = solve_swing(robot, FORWARD, solver="ipopt")
    assert ipopt.success, ipopt.status
    assert ipopt.cost == pytest.approx(forward_solution.cost, rel=1e-3)


def test_bad_problems_are_refused(robot):
    with pytest.raises(ValueError, match="'XX' is not a leg"):
        solve_swing(
            robot, SwingProblem(leg="XX", velocity=(0.3, 0), swing_time=0.3, stance_time=0.4)
        )
    with pytest.raises(ValueError, match="swing_time = 0"):
        solve_swing(robot, SwingProblem(leg="BR", velocity=(0.3, 0), swing_time=0, stance_time=0.4))
    with pytest.raises(ValueError, match="solver 'lm' is unknown"):
        solve_swing(robot, FORWARD, solver="lm")


def test_swing_comparison_script_writes_the_table_keys(tmp_path):
    import json
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    result = subprocess.run(
        [
            sys.executable,
            str(root / "diagrams" / "swing_comparison.py"),
            "--speeds",
            "0.3",
            "--skip-closed-loop",
            "--metrics",
            str(tmp_path / "swing.json"),
            "--plots",
            str(tmp_path),
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert result.returncode == 0, result.stdout + result.stderr
    figures = json.loads((tmp_path / "swing.json").read_text())
    assert figures["offline"]["cycloid"]["relative_pct"] == pytest.approx(100.0)
    assert (
        figures["offline"]["optimized"]["relative_pct"]
        < figures["offline"]["polynomial"]["relative_pct"]
        < 100.0
    )
    assert (tmp_path / "swing_paths.png").exists() and (tmp_path / "swing_joints.png").exists()
