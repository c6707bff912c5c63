"""The simulated station: ports, sensors, terrain and disturbances."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from smartgait.messages import STATION_STATUS_FIELDS
from smartgait.scenario import load_scenario
from smartgait.station import MakeStation, StationPorts

PORTS = StationPorts("littlestrong")


def station_ports(station):
    inputs = {station.get_input_port(i).get_name() for i in range(station.num_input_ports())}
    outputs = {station.get_output_port(i).get_name() for i in range(station.num_output_ports())}
    return inputs | outputs


def simulate(scenario_text, duration, torque=None):
    station = MakeStation(load_scenario(text=scenario_text))
    context = station.CreateDefaultContext()
    station.GetInputPort(PORTS.joint_torque_commanded).FixValue(
        context, np.zeros(18) if torque is None else torque
    )
    simulator = Simulator(station, context)
    simulator.AdvanceTo(duration)
    return station, context


def test_ports_are_the_documented_set():
    station = MakeStation(load_scenario())
    assert station.get_name() == "station"
    assert station_ports(station) == PORTS.robot_ports() | PORTS.sim_only_ports()
    for name in PORTS.robot_ports() - {PORTS.joint_torque_commanded, PORTS.joint_pd_commanded}:
        size = station.GetOutputPort(name).size()
        sizes = {
            "imu_orientation_measured": 4,
            "station_fault": 1,
            "station_status": len(STATION_STATUS_FIELDS),
        }
        assert size == sizes.get(name.split(".")[1], 3 if "imu" in name else 18)
    for name in ("plant", "scene_graph", "accelerometer", "gyroscope", "disturbances"):
        assert station.HasSubsystemNamed(name)


def test_joint_outputs_follow_the_leg_order(robot):
    station, context = simulate("initial_pose: {kind: standing}", 0.0)
    q = station.GetOutputPort(PORTS.joint_position_measured).Eval(context)
    np.testing.assert_allclose(q, robot.standing_joint_positions(), atol=1e-12)


def test_torque_command_is_saturated_at_the_peak_torque(robot):
    torque = np.full(18, 1000.0)
    station, context = simulate("initial_pose: {kind: lying}", 0.002, torque)
    applied = station.GetOutputPort(PORTS.joint_torque_measured).Eval(context)
    np.testing.assert_allclose(applied, robot.effort_limits)


def body_velocity(station, context):
    x = station.GetOutputPort(PORTS.state_ground_truth).Eval(context)
    return x[25 + 3 : 25 + 6]


@pytest.mark.parametrize("impulse, direction", [(4.0, [0, 1, 0]), (6.0, [1, 0, 0])])
def test_body_kick_delivers_its_impulse(robot, impulse, direction):
    # In the air (hanging start, about 0.1 s before touch-down), momentum is conserved
    # horizontally, so the body's speed after the kick is the impulse over the mass.
    station, context = simulate(
        "initial_pose: {kind: hanging}\n"
        f"disturbances: {{body_kicks: [{{time: 0.01, direction: {direction}, "
        f"impulse: {impulse}, duration: 0.02}}]}}",
        0.05,
    )
    # Linear momentum lives in the whole robot; with rigid legs held by nothing the body
    # takes a share, so compare the robot's centre-of-mass velocity.
    plant = station.GetSubsystemByName("plant")
    plant_context = plant.GetMyContextFromRoot(context)
    v_com = plant.CalcCenterOfMassTranslationalVelocityInWorld(plant_context)
    np.testing.assert_allclose(
        v_com[:2], impulse / robot.total_mass * np.array(direction[:2]), rtol=0.01, atol=1e-3
    )


def test_foot_drag_pushes_the_foot(robot):
    station, context = simulate(
        "initial_pose: {kind: hanging}\n"
        "disturbances: {foot_drags: [{leg: FR, start: 0.0, end: 0.03, force: [0, -40, 0]}]}",
        0.05,
    )
    plant = station.GetSubsystemByName("plant")
    v_com = plant.CalcCenterOfMassTranslationalVelocityInWorld(plant.GetMyContextFromRoot(context))
    assert v_com[1] == pytest.approx(-40 * 0.03 / robot.total_mass, rel=0.02)


def test_trench_wider_than_the_robot_swallows_it():
    station, context = simulate(
        "initial_pose: {kind: lying}\nterrain: {trench: {center: [0, 0], width: 1.2, depth: 0.4}}",
        0.6,
    )
    x = station.GetOutputPort(PORTS.state_ground_truth).Eval(context)
    assert x[6] < -0.25  # fell to the trench floor, 0.4 m down


def test_box_under_the_robot_catches_it(robot):
    # Unpowered, the standing robot collapses onto its belly: onto the box top, 0.1 m up.
    station, context = simulate(
        "initial_pose: {kind: standing}\n"
        "terrain: {boxes: [{center: [0, 0, 0.05], size: [0.3, 0.2, 0.1]}]}",
        1.0,
    )
    x = station.GetOutputPort(PORTS.state_ground_truth).Eval(context)
    half_height = 0.5 * robot.params.body_size[2]
    assert x[6] == pytest.approx(0.1 + half_height, abs=0.01)
