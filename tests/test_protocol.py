"""The robot link's messages: round trips, and rejection of anything malformed."""

import msgpack
import numpy as np
import pytest

from smartgait.hardware.protocol import (
    JointCommand,
    ProtocolError,
    RobotState,
    VelocityCommand,
    decode_command,
    decode_state,
    decode_velocity_command,
    encode_command,
    encode_state,
    encode_velocity_command,
    max_message_size,
)

N = 18


def state(seq=7):
    rng = np.random.default_rng(seq)
    return RobotState(
        seq,
        12.5,
        rng.normal(size=N),
        rng.normal(size=N),
        rng.normal(size=N),
        np.array([1.0, 0, 0, 0]),
        rng.normal(size=3),
        np.array([0, 0, 9.81]),
    )


def command(mode="pd"):
    return JointCommand(
        3,
        1.25,
        mode,
        41,
        np.ones(N),
        np.zeros(N),
        np.zeros(N),
        np.full(N, 150.0),
        np.full(N, 2.5),
    )


def test_state_and_command_round_trip():
    s = state()
    back = decode_state(encode_state(s, N), N)
    assert back.seq == s.seq and back.stamp == s.stamp
    for name in (
        "q",
        "v",
        "tau",
        "imu_orientation",
        "imu_angular_velocity",
        "imu_linear_acceleration",
    ):
        np.testing.assert_array_equal(getattr(back, name), getattr(s, name))
    c = decode_command(encode_command(command(), N), N)
    assert c.mode == "pd" and c.kp[0] == 150.0
    assert c.state_seq == 41
    v = decode_velocity_command(encode_velocity_command(VelocityCommand(2, 3.5, [0.3, 0, 0.1])))
    assert v.seq == 2 and v.velocity.tolist() == [0.3, 0.0, 0.1]


@pytest.mark.parametrize(
    "data, message",
    [
        (b"\xc1garbage", "not a MessagePack message"),
        (msgpack.packb([1, 2, 3]), "expected a map"),
        (msgpack.packb({"version": 2, "type": "state"}), "version 2, this side speaks 1"),
        (
            msgpack.packb({"version": 1, "type": "command", "seq": 1, "stamp": 0.0}),
            "type 'command', expected 'state'",
        ),
        (msgpack.packb({"version": 1, "type": "state", "seq": -1, "stamp": 0.0}), "seq -1"),
    ],
)
def test_malformed_states_are_rejected(data, message):
    with pytest.raises(ProtocolError, match=message):
        decode_state(data, N)


def test_nan_and_wrong_sizes_are_rejected_on_both_ends():
    bad = state()
    bad.q[4] = np.nan
    with pytest.raises(ProtocolError, match="q: not finite"):
        encode_state(bad, N)
    message = msgpack.unpackb(encode_state(state(), N))
    message["v"] = message["v"][:17]
    with pytest.raises(ProtocolError, match="v: 17 values, expected 18"):
        decode_state(msgpack.packb(message), N)
    message = msgpack.unpackb(encode_command(command(), N))
    message["tau_ff"][0] = float("inf")
    with pytest.raises(ProtocolError, match="tau_ff: not finite"):
        decode_command(msgpack.packb(message), N)
    with pytest.raises(ProtocolError, match="mode 'brake'"):
        encode_command(command("brake"), N)


def test_commands_need_the_state_they_answer_and_finite_velocities():
    message = msgpack.unpackb(encode_command(command(), N))
    del message["state_seq"]
    with pytest.raises(ProtocolError, match="state_seq None"):
        decode_command(msgpack.packb(message), N)
    with pytest.raises(ProtocolError, match="velocity: not finite"):
        encode_velocity_command(VelocityCommand(0, 0.0, [np.nan, 0, 0]))
    with pytest.raises(ProtocolError, match="type 'state', expected 'velocity_command'"):
        decode_velocity_command(msgpack.packb({"version": 1, "type": "state"}))
    with pytest.raises(ProtocolError, match="691 bytes: larger than any message"):
        decode_velocity_command(encode_state(state(), N))  # a state is no velocity command


@pytest.mark.parametrize(
    "value, message",
    [
        (["a"] * N, "'a' is not a number"),
        ({"x": 1}, "expected a list of 18 numbers, got dict"),
        ([[1.0]] * N, r"\[1.0\] is not a number"),
        ([True] * N, "True is not a number"),
    ],
)
def test_wrong_value_types_are_protocol_errors(value, message):
    """Only ProtocolError may come out of a decoder: receivers catch that and nothing else."""
    message_map = msgpack.unpackb(encode_state(state(), N))
    message_map["q"] = value
    with pytest.raises(ProtocolError, match=message):
        decode_state(msgpack.packb(message_map), N)


@pytest.mark.parametrize(
    "edit, message",
    [
        (lambda m: m.update(extra=1), "unknown field"),
        (lambda m: m["imu"].update(magnetometer=[0.0, 0.0, 0.0]), "unknown field.*'imu'"),
    ],
)
def test_states_with_unknown_fields_are_refused(edit, message):
    """A field this side does not know is refused, not ignored (a 4-million-key map
    once took 5.5 s to decode; it is now refused by its size first)."""
    message_map = msgpack.unpackb(encode_state(state(), N))
    edit(message_map)
    with pytest.raises(ProtocolError, match=message):
        decode_state(msgpack.packb(message_map), N)


@pytest.mark.parametrize(
    "name, value, message",
    [
        ("kd", -100.0, r"kd = -100.0: must be in \[0, 50.0\]"),
        ("kp", 1e308, r"kp = 1e\+308: must be in \[0, 1000.0\]"),
        ("extra", 1.0, "unknown field"),
    ],
)
def test_the_drives_refuse_gains_that_add_energy_or_overflow(name, value, message):
    """kd < 0 pumps energy in; kp = 1e308 made the drive's PD law NaN."""
    message_map = msgpack.unpackb(encode_command(command(), N))
    message_map[name] = [value] * N
    with pytest.raises(ProtocolError, match=message):
        decode_command(msgpack.packb(message_map), N)


def test_the_size_limit_admits_every_valid_message_and_little_more():
    limit = max_message_size(N)
    big = 2**64 - 1
    widest = [
        encode_state(state(big), N),
        encode_command(command(), N),
        encode_velocity_command(VelocityCommand(big, -1e300, [1e300, -1e300, 1e300])),
    ]
    assert all(len(data) <= limit / 2 for data in widest)
    assert limit < 4096  # a 100 MB message is refused by ZeroMQ before any decoding


@pytest.mark.parametrize(
    "data, message",
    [
        # Nested 1000 deep (1010 bytes): msgpack decodes it, Python cannot repr it (it
        # raised RecursionError); refused by its size where that is below it, else
        # shown cut short.
        (b"\x81" + msgpack.packb("version") + b"\x91" * 1000 + b"\x00", "bytes: larger|version"),
        (
            b"\x81" + msgpack.packb("version") + b"\x91" * 300 + b"\x00",
            r"version \[+\.\.\.\]+, this side",
        ),
        (msgpack.packb({"version": True, "type": "state"}), "version True"),
        (msgpack.packb({"version": 1.0, "type": "state"}), "version 1.0"),
        (b"\x80" * 5000, "5000 bytes: larger than any message"),
    ],
)
def test_every_bad_message_is_a_protocol_error_whatever_its_shape(data, message):
    """Only ProtocolError may leave a decoder (receivers catch that and nothing else)."""
    for decode in (
        lambda d: decode_state(d, N),
        lambda d: decode_command(d, N),
        decode_velocity_command,
    ):
        with pytest.raises(ProtocolError, match=message):
            decode(data)
