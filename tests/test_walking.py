"""Closed-loop walking on diagram simulations: tracking, balance, slip, estimation."""

from pathlib import Path

import numpy as np
import pytest
from test_standup import LEVEL_LIMIT

from smartgait.runs import run_walk
from smartgait.scenario import ScenarioError, load_scenario

SCENARIOS = Path(__file__).resolve().parents[1] / "diagrams" / "scenarios"
MIN_HEIGHT = 0.2  # [m] the body stays above this throughout the walk
MAX_TILT = 0.3  # [rad] roll and pitch stay under this throughout
MAX_SLIP = 0.01  # [m] no stance foot slips more than this


def walk(name, text=""):
    return run_walk(load_scenario(filename=SCENARIOS / name, text=text))


def assert_balanced(run):
    m = run.metrics
    assert not m["fell"]
    walking = run.record.time >= run.walk_start
    z = run.record.state[walking, 6]
    assert z.min() > MIN_HEIGHT
    assert max(m["max_tilt_rad"].values()) < MAX_TILT
    assert m["wbc"]["fallback_ticks"] == 0
    assert m["safety"]["events"] == 0  # a simulation never trips the safety mode


def mean_velocity(run, start, end):
    """Mean ground-truth [vx, vy] in the heading frame and yaw rate over [start, end]."""
    from smartgait.metrics import body_trajectory

    keep = (run.record.time >= start) & (run.record.time <= end)
    body = body_trajectory(run.record)
    p, yaw = body["position"][keep], np.unwrap(body["rpy"][keep, 2])
    dt = run.record.time[keep][-1] - run.record.time[keep][0]
    d = p[-1, :2] - p[0, :2]
    c, s = np.cos(yaw[0]), np.sin(yaw[0])
    return np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1], yaw[-1] - yaw[0]]) / dt


@pytest.fixture(scope="module")
def forward():
    # With the foot force estimate on: nothing acts on it, the walk is the same.
    return walk("walk_forward.yaml", "controller: {foot_force_estimate: true}")


def test_forward_walk_tracks_the_command(forward):
    m = forward.metrics
    vx, vy, _ = m["mean_velocity_mps"]
    assert m["command"][0] == pytest.approx(0.3)
    assert abs(vx - 0.3) < 0.1 * 0.3
    assert abs(vy) < 0.03
    assert_balanced(forward)
    assert m["slip"]["max_m"] < MAX_SLIP


def test_forward_walk_estimator_is_accurate(forward):
    estimator = forward.metrics["estimator"]
    assert estimator["velocity_rms_mps"] < 0.05
    # The leg odometry's drift over the 4 s walk (1.2 m): 10.2 mm; within 2 cm.
    assert estimator["travel_error_m"] < 0.02


def test_forward_walk_is_a_tripod_gait(forward):
    events = forward.metrics["gait_events"]
    lifts = {leg: np.array(e["lift_off_s"]) for leg, e in events.items()}
    assert all(len(v) >= 6 for v in lifts.values())
    # Legs of a tripod lift together; the two tripods alternate half a period apart.
    np.testing.assert_allclose(lifts["FL"][:6], lifts["MR"][:6], atol=0.003)
    np.testing.assert_allclose(lifts["FL"][:6], lifts["BL"][:6], atol=0.003)
    offset = (lifts["FR"][1] - lifts["FL"][1]) % 0.7
    assert offset == pytest.approx(0.35, abs=0.01)
    assert forward.metrics["energy"]["mean_abs_torque_swing"] > 0


@pytest.mark.parametrize(
    "name, axis, target",
    [("walk_lateral.yaml", 1, 0.2), ("walk_backward.yaml", 0, -0.3), ("walk_turn.yaml", 2, 0.5)],
)
def test_lateral_backward_and_turning_walks_track_within_15_percent(name, axis, target):
    run = walk(name)
    achieved = run.metrics["mean_velocity_mps"][axis]
    assert abs(achieved - target) < 0.15 * abs(target), achieved
    assert_balanced(run)
    assert run.metrics["slip"]["max_m"] < MAX_SLIP


def test_speed_ramp_tracks_at_cruise_and_stops():
    run = walk("walk_ramp.yaml")
    assert_balanced(run)
    t0 = run.walk_start
    ramp = 0.8 / 0.5  # target over the scenario's acceleration limit
    cruise = mean_velocity(run, t0 + ramp + 0.5, t0 + 4.0)
    assert abs(cruise[0] - 0.8) < 0.15 * 0.8, cruise
    final = run.record.state[-200:, 25 + 3]  # body vx over the last 0.4 s
    assert np.abs(final).max() < 0.1


@pytest.mark.parametrize(
    "text, message",
    [
        ("command: {velocity: [.nan, 0, 0]}", r"command.velocity\[0\] \(vx\) = nan"),
        ("command: {velocity: [0, 0.9, 0]}", r"command.velocity\[1\] \(vy\) = 0.9: beyond"),
        (
            "command: !Profile {segments: [{duration: 1, velocity: [0, 0, .inf]}]}",
            r"command.segments\[0\].velocity\[2\] \(yaw rate\) = inf",
        ),
    ],
)
def test_bad_commands_are_rejected_naming_them(text, message):
    with pytest.raises(ScenarioError, match=message):
        load_scenario(text=text)


@pytest.mark.parametrize(
    "gait, speed",
    [
        ("{pattern: tetrapod, period_duty: !Fixed {period: 0.9, duty: 0.7}}", 0.2),
        (
            "{offsets: {BR: 0.0, MR: 0.1667, FR: 0.3333, BL: 0.5, ML: 0.6667, FL: 0.8333}, "
            "period_duty: !Fixed {period: 1.2, duty: 0.85}}",
            0.15,
        ),
    ],
    ids=["tetrapod", "wave_as_offset_table"],
)
def test_other_gaits_walk(gait, speed):
    run = walk(
        "walk_forward.yaml", f"duration: 4.5\ngait: {gait}\ncommand: {{velocity: [{speed}, 0, 0]}}"
    )
    assert abs(run.metrics["mean_velocity_mps"][0] - speed) < 0.15 * speed
    assert_balanced(run)


RESTAND_TRANSITIONS = [
    ("STAND_STILL", "STATION_FAULT"),
    ("DAMPING", "STATION_FAULT"),
    ("RECOVERING", "HEALTHY"),
    ("STAND_STILL", "STANCE_HELD"),
    ("WALKING", "HEALTHY"),
]
"""The supervisor's modes after a link fault mid-walk: stop, damp, stand up, walk on."""


def test_a_link_fault_mid_walk_damps_stands_up_again_and_walks_on():
    """The simulated station plays a 0.3 s stale link mid-walk (damping, as the link's
    watchdog would send): the supervisor stops, damps, stands the robot up again from
    where it lies and walks on. The sim twin of the hardware freeze test."""
    run = walk(
        "walk_forward.yaml",
        "duration: 10.0\ndisturbances: {link_faults: [{start: 2.5, end: 2.8, code: 2}]}",
    )
    safety = run.metrics["safety"]
    after = [(tr["mode"], tr["cause"]) for tr in safety["transitions"] if tr["t"] >= 2.5]
    assert after == RESTAND_TRANSITIONS
    resumed = safety["transitions"][-1]["t"]
    # It lay in damping (body near the ground), then stood and walked on at the command.
    z = run.record.state[:, 6]
    assert z[(run.record.time > 2.9) & (run.record.time < 3.3)].min() < 0.15
    assert mean_velocity(run, resumed + 1.0, 10.0)[0] == pytest.approx(0.3, rel=0.15)
    assert run.metrics["wbc"]["failed_solves"] == 0


def test_a_walk_started_lying_tilted_on_a_box_hands_over_to_walking():
    """Lying tilted (about 18 degrees) onto a 0.1 m box under one side of the belly, the
    robot stands up level by its IMU; the supervisor hands over to the walking controller
    once the stance holds level and still, and the robot walks the command."""
    from smartgait.control.supervisor import HOLD_BEFORE_WALKING
    from smartgait.metrics import body_trajectory

    run = walk(
        "walk_forward.yaml",
        "initial_pose: {kind: lying}\nduration: 9.0\n"
        "terrain: {boxes: [{center: [0, -0.11, 0.05], size: [0.4, 0.08, 0.1]}]}",
    )
    m = run.metrics
    body = body_trajectory(run.record)
    assert body["rpy"][0, 0] < -0.2  # it started tilted onto the box
    modes = [(tr["mode"], tr["cause"]) for tr in m["safety"]["transitions"]]
    assert modes == [
        ("STANDING_UP", "START"),
        ("STAND_STILL", "STANCE_HELD"),
        ("WALKING", "HEALTHY"),
    ]
    phases = m["walk"]
    assert phases["handover_s"] - phases["standup_end_s"] == pytest.approx(
        HOLD_BEFORE_WALKING, abs=0.01
    )
    # Level when the walking controller took the joints (ground truth).
    at_handover = np.argmax(run.record.time >= phases["handover_s"])
    assert np.abs(body["rpy"][at_handover, :2]).max() < LEVEL_LIMIT
    assert_balanced(run)
    assert m["mean_velocity_mps"][0] == pytest.approx(0.3, rel=0.15)
    assert m["slip"]["max_m"] < MAX_SLIP
    assert m["wbc"]["failed_solves"] == 0


def test_a_collapse_onto_a_box_mid_walk_stands_up_level_and_walks_on():
    """A 0.3 s stale link mid-walk over a 0.1 m box: damping lets the robot collapse,
    tilted onto the box; the re-stand, from that attitude, levels the body by the IMU,
    and the robot walks on once the stance holds level and still."""
    from smartgait.messages import StandUpStatus, column
    from smartgait.metrics import body_trajectory

    run = walk(
        "walk_forward.yaml",
        "duration: 11.0\n"
        "terrain: {boxes: [{center: [0.1, -0.11, 0.05], size: [0.4, 0.08, 0.1]}]}\n"
        "disturbances: {link_faults: [{start: 1.4, end: 1.7, code: 2}]}",
    )
    safety = run.metrics["safety"]
    after = [(tr["mode"], tr["cause"]) for tr in safety["transitions"] if tr["t"] >= 1.4]
    assert after == RESTAND_TRANSITIONS
    restand = safety["first_entry_s"]["RECOVERING"]
    held, resumed = (tr["t"] for tr in safety["transitions"][-2:])
    body = body_trajectory(run.record)
    t = run.record.time
    # It lay tilted onto the box when the re-stand began, and stood level.
    assert body["rpy"][np.argmax(t >= restand), 0] < -0.15
    assert np.abs(body["rpy"][np.argmax(t >= held), :2]).max() < LEVEL_LIMIT
    times, status = run.logs["standup_status"]
    assert column(status, StandUpStatus, "levelling_stages")[times > restand].max() >= 1
    assert not np.any(column(status, StandUpStatus, "failed") > 0.5)
    assert mean_velocity(run, resumed + 1.0, 11.0)[0] == pytest.approx(0.3, rel=0.15)
    assert np.abs(body["rpy"][t > resumed, :2]).max() < MAX_TILT
    assert run.metrics["wbc"]["failed_solves"] == 0


def test_forward_walk_foot_force_estimate_tracks_the_ground_truth(forward):
    """The WBC's foot force estimate (the measured torques through the joint rows of the
    dynamics) against the feet's true contact forces over the walk, at the estimate's
    10 ms lag. Feet carrying more than 20 N: the normal force within 5% at the median
    sample and 30% at the 90th percentile (0.8% and 18% when written), the horizontal
    force within 3 N at the median (1.1-1.4 N), and read above 10 N in 99.5% of samples
    (99.98%). Feet carrying nothing read below 10 N in 93% (95%: the rest are at
    lift-off and touch-down, within the swings' first and last 15% or as stance
    begins)."""
    times, estimate = forward.logs["foot_force_estimate"]  # controller.foot_force_estimate
    record = forward.record
    walking = (times >= forward.walk_start) & (times <= record.time[-1])
    times, estimate = times[walking], estimate[walking].reshape(-1, 6, 3)
    truth = record.foot_forces[np.searchsorted(record.time, times - 0.01 - 1e-9)]
    truth = truth.reshape(-1, 6, 3)
    loaded, free = truth[..., 2] > 20.0, truth[..., 2] == 0.0
    relative = np.abs(estimate[..., 2] - truth[..., 2])[loaded] / truth[..., 2][loaded]
    assert np.median(relative) < 0.05
    assert np.percentile(relative, 90) < 0.30
    horizontal = np.abs(estimate[..., :2] - truth[..., :2])[loaded]
    assert np.all(np.median(horizontal, axis=0) < 3.0)
    assert np.mean(estimate[..., 2][loaded] > 10.0) > 0.995
    assert np.mean(estimate[..., 2][free] < 10.0) > 0.93
