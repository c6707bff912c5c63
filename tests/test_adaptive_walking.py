"""The full Smart Gait (gait.mode !Adaptive: modules A, B and C) in closed loop, against
the periodic gait on the same scenario."""

from pathlib import Path

import pytest
from test_walking import assert_balanced

from smartgait.runs import run_walk
from smartgait.scenario import load_scenario

SCENARIOS = Path(__file__).resolve().parents[1] / "diagrams" / "scenarios"
ADAPTIVE = "gait: {mode: !Adaptive {}}"
BACK_OVER_A_TRENCH = """
initial_pose: {kind: standing}
duration: 9.1
command: !Constant {velocity: [-0.5, 0.0, 0.0]}
terrain: {trench: {center: [-1.0, 0.0], width: 0.25, depth: 0.5}}
"""


def test_the_adaptive_gait_walks_forward_and_decides_at_its_rate():
    run = run_walk(
        load_scenario(SCENARIOS / "walk_forward.yaml", text=f"{ADAPTIVE}\nduration: 4.1")
    )
    m = run.metrics
    assert_balanced(run)
    assert m["mean_velocity_mps"][0] == pytest.approx(0.3, rel=0.15)
    assert m["wbc"]["failed_solves"] == 0
    assert m["walk"]["lift_offs"] >= 6 and m["walk"]["blocked_lifts"] == 0
    # Decisions every 10 ms from the start: at least 50 a second (issue 13).
    assert m["adaptor"]["decisions"] >= 50 * m["sim_time_s"]
    assert m["adaptor"]["invalid_inputs"] == 0


def test_the_adaptive_gait_backs_over_a_known_trench_without_a_foot_in_the_gap():
    """Experiment 4.5's second half: a 0.25 m gap with 0.05 m virtual margins, known to
    the controller, crossed backing at 0.5 m/s: every foot on the far board, no fall, no
    touch-down in the gap, no failed solve. (Inside the margins some feet still land:
    they lag their swings and come down short of the footholds planned outside.)"""
    run = run_walk(load_scenario(None, text=f"{BACK_OVER_A_TRENCH}\n{ADAPTIVE}"))
    m = run.metrics
    assert not m["fell"] and m["trench"]["crossed"]
    assert m["trench"]["touchdowns_in_gap"] == 0
    assert m["wbc"]["failed_solves"] == 0
