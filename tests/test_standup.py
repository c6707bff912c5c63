"""The stand-up controller on diagram simulations: it stands the robot up from every
start pose and holds it, through a kick."""

import numpy as np
import pytest

from smartgait.joint_command import split_pd
from smartgait.messages import StandUpStatus
from smartgait.runs import run_stand
from smartgait.scenario import load_scenario
from smartgait.station import StationPorts

HEIGHT_TOLERANCE = 0.01  # final body height within this of nominal [m]
SLIP_LIMIT = 0.01  # no foot slides more than this while holding [m]


def stand(text):
    return run_stand(load_scenario(text=text))


@pytest.mark.parametrize(
    "kind, expected_plan", [("lying", "full"), ("hanging", "direct"), ("standing", "direct")]
)
def test_stands_up_from_every_start_pose(kind, expected_plan):
    run = stand(f"initial_pose: {{kind: {kind}}}\nduration: 6.0")
    m = run.metrics
    assert m["standup"]["plan"] == expected_plan
    assert m["standup"]["completed"]
    assert not m["fell"]
    assert abs(m["standup"]["height_error_m"]) < HEIGHT_TOLERANCE
    assert m["slip"]["max_m"] < SLIP_LIMIT
    assert max(m["max_tilt_rad"].values()) < 0.02
    # Holding still: the body does not drift.
    assert np.all(np.abs(m["mean_velocity_mps"]) < 0.005)


def test_stands_up_from_a_noisy_lying_pose():
    run = stand("initial_pose: {kind: lying, joint_noise: 0.1}\nrandom_seed: 7\nduration: 5.5")
    assert not run.metrics["fell"]
    assert abs(run.metrics["standup"]["height_error_m"]) < HEIGHT_TOLERANCE


def test_holds_the_stance_through_a_kick():
    run = stand(
        "initial_pose: {kind: standing}\nduration: 3.0\n"
        "disturbances: {body_kicks: [{time: 1.0, direction: [0, 1, 0], impulse: 8.0}]}"
    )
    m = run.metrics
    assert not m["fell"]
    assert abs(m["body_height"]["final_m"] - m["body_height"]["nominal_m"]) < HEIGHT_TOLERANCE
    # The kick moves the robot (it is not ignored) but the stance survives it.
    assert m["max_tilt_rad"]["roll"] > 1e-3
    assert m["max_tilt_rad"]["roll"] < 0.1


def test_a_hard_kick_is_reported_as_a_fall():
    run = stand(
        "initial_pose: {kind: standing}\nduration: 2.5\n"
        "disturbances: {body_kicks: [{time: 0.5, direction: [0, 1, 0.3], impulse: 60.0}]}"
    )
    assert run.metrics["fell"]


def test_imu_at_rest_reads_gravity_up():
    from pydrake.systems.analysis import Simulator

    from smartgait.runs.assembly import build_run_diagram

    built = build_run_diagram(load_scenario(text="initial_pose: {kind: standing}"), "standup")
    diagram, robot = built.diagram, built.robot
    simulator = Simulator(diagram)
    simulator.AdvanceTo(1.0)
    station = diagram.GetSubsystemByName("station")
    context = station.GetMyContextFromRoot(simulator.get_context())
    ports = StationPorts(robot.name)
    accel = station.GetOutputPort(ports.imu_linear_acceleration_measured).Eval(context)
    gyro = station.GetOutputPort(ports.imu_angular_velocity_measured).Eval(context)
    quat = station.GetOutputPort(ports.imu_orientation_measured).Eval(context)
    np.testing.assert_allclose(accel, [0, 0, 9.81], atol=0.02)
    np.testing.assert_allclose(gyro, 0, atol=1e-3)
    np.testing.assert_allclose(np.abs(quat), [1, 0, 0, 0], atol=1e-3)


def test_nan_measurement_is_reported_and_the_other_joints_keep_control(robot):
    from pydrake.systems.analysis import Simulator

    from smartgait.control.standup import StandUpController

    controller = StandUpController(robot)
    context = controller.CreateDefaultContext()
    q = robot.standing_joint_positions()
    q_port = controller.GetInputPort("joint_position_measured")
    q_port.FixValue(context, q)
    controller.GetInputPort("joint_velocity_measured").FixValue(context, np.full(18, 0.5))
    simulator = Simulator(controller, context)
    period = robot.params.standup.control_period
    simulator.AdvanceTo(period)
    torque_port = controller.GetOutputPort("joint_torque_commanded")
    pd_port = controller.GetOutputPort("joint_pd_commanded")
    healthy, healthy_pd = torque_port.Eval(context).copy(), pd_port.Eval(context).copy()
    q_bad = q.copy()
    q_bad[4] = np.nan
    q_port.FixValue(context, q_bad)
    simulator.AdvanceTo(2 * period)
    torque, pd = torque_port.Eval(context), pd_port.Eval(context)
    status = StandUpStatus(controller.GetOutputPort("status").Eval(context))
    assert np.all(np.isfinite(torque)) and np.all(np.isfinite(pd))
    assert status.segment == -1  # the status says a measurement is bad
    # The bad joint: damping only (no stiffness, no feed-forward), on the drive.
    q_d, qd_d, kp, kd = split_pd(pd, 18)
    assert torque[4] == 0.0 and kp[4] == 0.0 and qd_d[4] == 0.0
    assert kd[4] == pytest.approx(robot.params.standup.kd)
    others = np.arange(18) != 4
    np.testing.assert_allclose(torque[others], healthy[others], atol=1e-9)
    np.testing.assert_allclose(kp[others], split_pd(healthy_pd, 18)[2][others])
    assert np.all(kp[others] == robot.params.standup.kp)
