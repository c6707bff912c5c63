"""The full Smart Gait (gait.mode !Adaptive: modules A, B and C) in closed loop, against
the periodic gait on the same scenario."""

from pathlib import Path

import numpy as np
import pytest
from test_walking import assert_balanced

from smartgait.control.static_support import make_control_plant
from smartgait.geometry import world_to_heading
from smartgait.messages import BodyState
from smartgait.metrics.disturbance import dragged_foot_metrics
from smartgait.metrics.terrain import feet_positions
from smartgait.robot.description import RobotDescription
from smartgait.runs import run_walk
from smartgait.scenario import load_scenario

SCENARIOS = Path(__file__).resolve().parents[1] / "diagrams" / "scenarios"
ADAPTIVE = "gait: {mode: !Adaptive {}}"
DRAGGED_WHILE_STANDING = """
initial_pose: {kind: standing}
duration: 5.1
command: !Constant {velocity: [0.0, 0.0, 0.0]}
disturbances: {foot_drags: [{leg: FR, start: 2.5, end: 3.1, force: [0.0, -60.0, 0.0]}]}
"""
# Experiment 4.5 as diagrams/adaptor_comparison.py runs it (trench_text): a 0.25 m gap
# whose near edge lies 0.6 m beyond the leading feet, crossed forward at 0.4 m/s and
# backing at 0.5 m/s.
OVER_A_TRENCH = {
    "forward": """
initial_pose: {kind: standing}
duration: 8.3
command: !Constant {velocity: [0.4, 0.0, 0.0]}
terrain: {trench: {center: [1.0250, 0.0], width: 0.25, depth: 0.5}}
""",
    "back": """
initial_pose: {kind: standing}
duration: 6.9
command: !Constant {velocity: [-0.5, 0.0, 0.0]}
terrain: {trench: {center: [-1.0250, 0.0], width: 0.25, depth: 0.5}}
""",
}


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
    # No stance foot of a walk on flat ground is mistaken for a slipping one.
    assert m["wbc"]["slipping_samples"] == 0


@pytest.mark.parametrize("direction", ["forward", "back"])
def test_the_adaptive_gait_crosses_a_known_trench_without_a_foot_in_the_gap(direction):
    """Experiment 4.5: a 0.25 m gap with 0.05 m virtual margins, known to the controller,
    crossed forward at 0.4 m/s and backing at 0.5 m/s: every foot on the far board, no
    fall, no touch-down in the gap, no failed solve. Inside the margins a foot may still
    land: 1 forward (7.6 mm deep) and 0 backing here, 0-2 each way per run over 16
    seeded starts, with precise landings (README, Module C, "Precise landings and the
    odometry's drift"). Not asserted: one start's count is luck within that spread."""
    run = run_walk(load_scenario(None, text=f"{OVER_A_TRENCH[direction]}\n{ADAPTIVE}"))
    m = run.metrics
    assert not m["fell"] and m["trench"]["crossed"]
    assert m["trench"]["touchdowns_in_gap"] == 0
    assert m["wbc"]["failed_solves"] == 0


def dragged(force: float):
    """A standing adaptive run with the front-right foot dragged outward: (the run, its
    scenario, the robot, the dragged foot's figures)."""
    text = DRAGGED_WHILE_STANDING.replace("-60.0", f"{-force}")
    scenario = load_scenario(None, text=f"{text}\n{ADAPTIVE}")
    run = run_walk(scenario)
    robot = RobotDescription.load(scenario.robot)
    foot = dragged_foot_metrics(
        robot, scenario.disturbances.foot_drags[0], run.record, run.metrics["gait_events"]
    )
    return run, scenario, robot, foot


def test_a_foot_dragged_with_60_n_while_standing_comes_back_within_2_cm():
    """Experiment 4.4's drag: the front-right foot pulled outward with 60 N for 0.6 s
    while the robot stands under the walking controller. The foot slides at once (it
    cannot hold against friction); the WBC takes it out of its rigid contacts while it
    slips and holds it instead, so every QP solves, the robot stays up, and the foot ends
    within 2 cm of its nominal place under the body (issue 13)."""
    run, _, _, foot = dragged(60.0)
    m = run.metrics
    assert not m["fell"]
    assert m["wbc"]["failed_solves"] == 0
    assert m["wbc"]["slipping_samples"] > 0  # the drag made the foot slip: the hold acted
    assert foot["foot_return_error_m"] <= 0.02


def test_after_a_100_n_drag_the_robot_settles_every_foot_back_under_the_body():
    """The 100 N drag pushes the body 15 cm aside and leaves the feet up to 5 cm off
    their nominal places under it once it stands (the dragged foot 2.3 cm: Raibert
    landings while the body still moved, then the body's creep back to its target).
    At rest and still, the adaptor's settling steps (REST_TOLERANCE) put them back: the
    dragged foot within 2 cm (issue 13) and every foot within 2 cm. (One QP solve fails
    in the recovery from the drag: not asserted here.)"""
    run, scenario, robot, foot = dragged(100.0)
    m = run.metrics
    assert not m["fell"]
    assert foot["foot_return_error_m"] <= 0.02
    last = run.record.state[-1:]
    feet = feet_positions(make_control_plant(robot), robot, last)[0]
    body = BodyState.from_plant_state(last[0])
    for i, leg in enumerate(robot.leg_names):
        local = world_to_heading(body.yaw, *(feet[i, :2] - body.position[:2]))
        nominal = robot.params.standing.footprint[leg]
        assert np.hypot(local[0] - nominal[0], local[1] - nominal[1]) <= 0.02, leg
    # The settling steps came once the body stood still, well after the drag.
    settled_from = scenario.disturbances.foot_drags[0].end + 0.5
    events = m["gait_events"].values()
    assert any(t > settled_from for leg in events for t in leg["lift_off_s"])
    # And they ended: the robot stands in its last half second.
    assert not any(t > m["sim_time_s"] - 0.5 for leg in events for t in leg["lift_off_s"])
