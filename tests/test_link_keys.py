"""CurveZMQ on the robot link: with keys only the controller moves the robot, only the
robot's states are taken, only allowed teleops command the controller; without keys
only loopback endpoints load, and the link says at start-up that it runs in the clear."""

from __future__ import annotations

import stat
import time
from pathlib import Path

import numpy as np
import pytest
import zmq
from pydrake.systems.analysis import Simulator

from smartgait.hardware.keygen import main as keygen
from smartgait.hardware.link import RobotLink
from smartgait.hardware.protocol import (
    VelocityCommand,
    encode_command,
    encode_velocity_command,
)
from smartgait.hardware.remote_command import RemoteCommandReceiver
from smartgait.hardware.security import (
    LinkKeys,
    connect_securely,
    load_certificate,
)
from smartgait.joint_command import PD_BLOCKS
from smartgait.scenario import HardwareConfig, LinkKeyFiles, Remote, ScenarioError, load_scenario
from smartgait.scenario.validation import is_loopback
from smartgait.testing.endpoints import loopback_endpoints
from smartgait.testing.stalling_controller import RecordingRobot

N = 18
PERIOD = 0.002
SAFE_DAMPING = 2.5
SETTLE = 0.3
"""[s] Time for connections (and CurveZMQ handshakes) to be made or refused."""


@pytest.fixture(scope="module")
def keys(tmp_path_factory) -> Path:
    """robot, controller, teleop and a stranger's certificates, made by smartgait-keys."""
    directory = tmp_path_factory.mktemp("keys")
    assert keygen([str(directory)]) == 0
    assert keygen([str(directory), "--name", "stranger"]) == 0
    return directory


def keyed_config(keys: Path, **fields) -> HardwareConfig:
    """Loopback endpoints and the keys a machine running both sides names."""
    key_files = LinkKeyFiles(
        robot=str(keys / "robot.key_secret"),
        controller=str(keys / "controller.key_secret"),
        teleops=[str(keys / "teleop.key")],
    )
    return HardwareConfig(**loopback_endpoints(), keys=key_files, **fields)


def torque_command(seq: int) -> bytes:
    from smartgait.hardware.protocol import JointCommand

    zeros = np.zeros(N)
    return encode_command(JointCommand(seq, 0.0, "torque", -1, zeros + 5.0, *(zeros,) * 4), N)


def test_smartgait_keys_makes_owner_only_secrets_and_never_overwrites(keys, capsys):
    for name in ("robot", "controller", "teleop", "stranger"):
        assert (keys / f"{name}.key").exists()
        mode = stat.S_IMODE((keys / f"{name}.key_secret").stat().st_mode)
        assert mode == 0o600, f"{name}.key_secret is {oct(mode)}"
    assert keygen([str(keys), "--name", "robot"]) == 2
    assert "exists" in capsys.readouterr().err
    load_certificate(str(keys / "robot.key"), "x")  # still the same, readable


def test_only_loopback_loads_without_keys_and_keys_are_checked_at_load(keys):
    assert is_loopback("tcp://127.0.0.1:5601") and is_loopback("tcp://localhost:5601")
    assert is_loopback("ipc:///tmp/robot") and is_loopback("tcp://[::1]:5601")
    for endpoint in ("tcp://*:5603", "tcp://0.0.0.0:5603", "tcp://10.0.0.7:5601", "tcp://eth0:1"):
        assert not is_loopback(endpoint)
    with pytest.raises(ScenarioError, match=r"hardware.remote_command_endpoint = 'tcp://\*:5603'"):
        load_scenario(None, text="hardware: {remote_command_endpoint: 'tcp://*:5603'}")
    robot, controller = keys / "robot.key", keys / "controller.key_secret"
    load_scenario(
        None,
        text=f"hardware: {{remote_command_endpoint: 'tcp://*:5603', "
        f"keys: {{robot: {robot}, controller: {controller}}}}}",
    )
    with pytest.raises(ScenarioError, match="hardware.keys.controller is not"):
        load_scenario(None, text=f"hardware: {{keys: {{robot: {robot}}}}}")
    with pytest.raises(ScenarioError, match=r"hardware.keys.teleops\[0\] = .*not a readable"):
        load_scenario(
            None,
            text=f"hardware: {{keys: {{robot: {robot}, controller: {controller}, "
            f"teleops: [{keys / 'missing.key'}]}}}}",
        )
    # The controller with only the public half of its own certificate: named at once.
    config = HardwareConfig(keys=LinkKeyFiles(robot=str(robot), controller=str(robot)))
    with pytest.raises(ScenarioError, match="hardware.keys.controller = .* public certificate"):
        RobotLink(config, N, np.full(N, 10.0), PERIOD, safe_damping=SAFE_DAMPING)


def test_with_keys_the_controller_drives_the_robot_and_nobody_else_can(keys, capfd):
    """The controller's link with keys: the robot's states in, its commands out. A
    stranger without keys, or with a key of its own (knowing the robot's public one),
    connects to the command socket and sends 200 torque commands: none arrives, and the
    robot's allow-list refused it. Neither reads the robot's states."""
    config = keyed_config(keys)
    stranger_keys = load_certificate(str(keys / "stranger.key_secret"), "stranger")
    robot_public = load_certificate(str(keys / "robot.key"), "robot")
    with RecordingRobot(config, 1.0, LinkKeys.from_config(config)) as robot:
        with RobotLink(config, N, np.full(N, 10.0), PERIOD, safe_damping=SAFE_DAMPING) as link:
            state = link.wait_for_first_state()
            for _ in range(50):
                link.send_command(np.zeros(N), link.snapshot().state.seq, np.zeros(PD_BLOCKS * N))
                time.sleep(PERIOD)
        assert "running without CurveZMQ keys" not in capfd.readouterr().err
        time.sleep(0.05)
        assert state.seq >= 1 and robot.modes.count("torque") >= 40
        refused_before = robot.allow_list.refused
        robot.received.clear()

        context = zmq.Context()
        try:
            for own in (None, stranger_keys):
                sender = context.socket(zmq.PUB)
                reader = context.socket(zmq.SUB)
                reader.setsockopt(zmq.SUBSCRIBE, b"")
                for socket in (sender, reader):
                    socket.setsockopt(zmq.LINGER, 0)
                    if own is not None:
                        connect_securely(socket, own, robot_public, "the stranger")
                sender.connect(config.command_endpoint)
                reader.connect(config.state_endpoint)
                time.sleep(SETTLE)
                for k in range(200):
                    sender.send(torque_command(k))
                    time.sleep(0.001)
                time.sleep(0.05)
                states_read = 0
                while reader.poll(0):
                    reader.recv()
                    states_read += 1
                assert robot.modes == [], f"a stranger ({own and 'own key'}) moved the robot"
                assert states_read == 0
                sender.close()
                reader.close()
        finally:
            context.destroy(linger=0)
        assert robot.allow_list.refused > refused_before  # the stranger with its own key


def test_with_keys_the_link_takes_no_state_from_an_impostor_robot(keys):
    """A robot side serving with a key other than the robot's (the stranger's, say): the
    controller's link never takes a state from it."""
    config = keyed_config(keys, connect_timeout=0.5)
    impostor = HardwareConfig(
        state_endpoint=config.state_endpoint,
        command_endpoint=config.command_endpoint,
        keys=LinkKeyFiles(
            robot=str(keys / "stranger.key_secret"), controller=str(keys / "controller.key")
        ),
    )
    with RecordingRobot(impostor, 1.0, LinkKeys.from_config(impostor)):
        with RobotLink(config, N, np.full(N, 10.0), PERIOD, safe_damping=SAFE_DAMPING) as link:
            with pytest.raises(ConnectionError, match="no robot state"):
                link.wait_for_first_state()


def test_with_keys_only_an_allowed_teleop_commands_the_controller(keys):
    """The remote command receiver with keys: a teleop without keys, or with a key not
    on the list, gets nothing in (not even counted as rejected: its connection is
    refused); the teleop whose public key is listed drives the command."""
    config = keyed_config(keys)
    receiver = RemoteCommandReceiver(Remote(), config, period=PERIOD)
    simulator = Simulator(receiver)
    context = simulator.get_mutable_context()
    receiver.GetInputPort("enable").FixValue(context, [1.0])
    controller_public = load_certificate(str(keys / "controller.key"), "controller")
    zmq_context = zmq.Context()
    try:
        receiver.open()
        teleops = {
            "no key": None,
            "unlisted key": load_certificate(str(keys / "stranger.key_secret"), "stranger"),
            "listed key": load_certificate(str(keys / "teleop.key_secret"), "teleop"),
        }
        received = {}
        for name, own in teleops.items():
            teleop = zmq_context.socket(zmq.PUB)
            teleop.setsockopt(zmq.LINGER, 0)
            if own is not None:
                connect_securely(teleop, own, controller_public, "the teleop")
            teleop.connect(config.remote_command_endpoint)
            before = receiver.GetOutputPort("command_status").Eval(context).copy()
            for k in range(30):
                teleop.send(encode_velocity_command(VelocityCommand(k, 0.0, [0.2, 0.0, 0.0])))
                time.sleep(0.01)
                simulator.AdvanceTo(context.get_time() + PERIOD)
            status = receiver.GetOutputPort("command_status").Eval(context)
            received[name] = (status[1] - before[1], status[2] - before[2])
            teleop.close()
        refused = receiver.teleops_refused
    finally:
        receiver.close()
        zmq_context.destroy(linger=0)
    assert received["no key"] == (0, 0) and received["unlisted key"] == (0, 0)
    assert received["listed key"][0] > 10 and received["listed key"][1] == 0
    assert refused >= 1


def test_without_keys_the_link_says_it_runs_in_the_clear(capfd):
    config = HardwareConfig(**loopback_endpoints())
    with RobotLink(config, N, np.full(N, 10.0), PERIOD, safe_damping=SAFE_DAMPING, guard=False):
        pass
    err = capfd.readouterr().err
    assert "running without CurveZMQ keys" in err and "loopback" in err


def test_a_served_socket_without_its_allow_list_refuses_everyone(keys):
    """Fail closed: a robot side whose ZAP handler is not running (never started, or its
    thread gone) lets nobody in, the controller's own key included (without
    ZMQ_ZAP_ENFORCE_DOMAIN libzmq would let in anyone knowing the robot's public key)."""
    config = keyed_config(keys, connect_timeout=0.5)
    robot = RecordingRobot(config, 1.0, LinkKeys.from_config(config))
    robot.allow_list.stop()
    with robot:
        with RobotLink(config, N, np.full(N, 10.0), PERIOD, safe_damping=SAFE_DAMPING) as link:
            with pytest.raises(ConnectionError, match="no robot state"):
                link.wait_for_first_state()
            time.sleep(0.1)
    assert robot.modes == []


def test_bad_certificates_are_named_at_load(keys, tmp_path):
    robot = keys / "robot.key"
    short = tmp_path / "short.key"
    short.write_text(robot.read_text().replace(robot.read_text().split('"')[1], "short"))
    loose = tmp_path / "loose.key_secret"
    loose.write_text((keys / "controller.key_secret").read_text())
    loose.chmod(0o644)
    for path, message in ((short, "not a CurveZMQ key"), (loose, "readable by others")):
        with pytest.raises(ScenarioError, match=f"hardware.keys.controller = .*{message}"):
            load_scenario(None, text=f"hardware: {{keys: {{robot: {robot}, controller: {path}}}}}")


@pytest.mark.parametrize("name", ["../escaped", "", "a b"])
def test_smartgait_keys_refuses_names_that_are_not_plain_file_names(name, tmp_path, capsys):
    assert keygen([str(tmp_path), "--name", name]) == 2
    assert "letters, digits" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == [] and not (tmp_path.parent / "escaped.key").exists()
