"""The robot link's messages: robot state up, joint commands down (docs/hardware_protocol.md).

Each message is one MessagePack map with a protocol version, a message type, a sequence
number and a timestamp. ``decode_state`` and ``decode_command`` accept only well-formed
messages of the current version with finite values of the right sizes; anything else
raises ProtocolError naming what is wrong, so a receiver can count it and drop it rather
than apply it.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import numbers
import reprlib

import msgpack
import numpy as np

from smartgait.joint_command import MAX_KD, MAX_KP

PROTOCOL_VERSION = 1
STATE = "state"
COMMAND = "command"
VELOCITY_COMMAND = "velocity_command"
MODES = ("torque", "pd", "damping")
TORQUE, PD, DAMPING = MODES
MAX_MESSAGES_PER_READ = 64
"""A receiver takes at most this many messages off its socket per read (a control tick,
a watchdog round): the read's time is bounded, and more waiting than that is a flood
(the robot sends one state per 2 ms)."""

_FIELDS = {
    STATE: frozenset(("version", "type", "seq", "stamp", "q", "v", "tau", "imu")),
    COMMAND: frozenset(
        ("version", "type", "seq", "stamp", "mode", "state_seq", "tau_ff", "q", "qd", "kp", "kd")
    ),
    VELOCITY_COMMAND: frozenset(("version", "type", "seq", "stamp", "velocity")),
}
"""Every field a message of each type has: one with any other is refused."""
_IMU_FIELDS = frozenset(("orientation", "angular_velocity", "linear_acceleration"))


class ProtocolError(ValueError):
    """A message that must not be used: malformed, wrong version, NaN, wrong sizes."""


@dataclasses.dataclass
class RobotState:
    """What the robot reports, joint vectors in the robot's joint order.

    Attributes:
        seq: sender's sequence number (increments by one per message).
        stamp: sender's clock at sampling [s].
        q, v, tau: joint angles [rad], speeds [rad/s], measured torques [N m].
        imu_orientation: quaternion [w, x, y, z] of the IMU frame in the world.
        imu_angular_velocity: gyroscope [rad/s], IMU frame.
        imu_linear_acceleration: accelerometer (proper acceleration) [m/s^2], IMU frame.
    """

    seq: int
    stamp: float
    q: np.ndarray
    v: np.ndarray
    tau: np.ndarray
    imu_orientation: np.ndarray
    imu_angular_velocity: np.ndarray
    imu_linear_acceleration: np.ndarray


@dataclasses.dataclass
class JointCommand:
    """What the controller sends.

    Modes: ``torque`` applies ``tau_ff``; ``pd`` applies
    tau_ff + kp (q - q_measured) + kd (qd - qd_measured) at the driver; ``damping`` applies
    -kd qd_measured (the safe command: ``kd`` only is used). ``state_seq`` is the ``seq``
    of the newest robot state the controller had when it made the command (-1 before the
    first), so the robot side can measure the loop's latency.
    """

    seq: int
    stamp: float
    mode: str
    state_seq: int
    tau_ff: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    kp: np.ndarray
    kd: np.ndarray


def _vector(value, size: int, name: str) -> list[float]:
    """The ``size`` finite numbers of ``value`` as floats, or ProtocolError (never any other
    error: a receiver catches ProtocolError only).

    Both sides run this on every message (500 a second each way, on the controller's
    interpreter), so the usual case is checked in bulk: a float64 array or a list of floats
    whose sum is finite. Anything else (ints, other types, a sum that is not finite)
    takes the element-by-element checks."""
    if isinstance(value, np.ndarray):
        if value.dtype == np.float64:  # tolist() gives Python floats
            array = value.ravel().tolist()
            if len(array) != size:
                raise ProtocolError(f"{name}: {len(array)} values, expected {size}")
            if math.isfinite(sum(array)):
                return array
            return _checked(array, name)
        value = value.ravel().tolist()
    if not isinstance(value, (list, tuple)):
        raise ProtocolError(
            f"{name}: expected a list of {size} numbers, got {type(value).__name__}"
        )
    if len(value) != size:
        raise ProtocolError(f"{name}: {len(value)} values, expected {size}")
    if all(type(v) is float for v in value) and math.isfinite(sum(value)):
        return list(value)
    return _checked(value, name)


_SHOWN = reprlib.Repr()
_SHOWN.maxlevel, _SHOWN.maxstring, _SHOWN.maxother = 2, 40, 40


def _shown(value) -> str:
    """A received value in an error message: cut short and shallow (a value nested a
    thousand deep has no ``repr`` Python can make: RecursionError)."""
    return _SHOWN.repr(value)


def _checked(value, name: str) -> list[float]:
    """``value``'s entries as floats, each checked to be a finite real number."""
    for v in value:
        if isinstance(v, bool) or not isinstance(v, numbers.Real):
            raise ProtocolError(f"{name}: {_shown(v)} is not a number")
    array = [float(v) for v in value]
    if not all(math.isfinite(v) for v in array):
        raise ProtocolError(f"{name}: not finite ({array})")
    return array


def encode_state(state: RobotState, num_joints: int) -> bytes:
    return msgpack.packb(
        {
            "version": PROTOCOL_VERSION,
            "type": STATE,
            "seq": int(state.seq),
            "stamp": float(state.stamp),
            "q": _vector(state.q, num_joints, "q"),
            "v": _vector(state.v, num_joints, "v"),
            "tau": _vector(state.tau, num_joints, "tau"),
            "imu": {
                "orientation": _vector(state.imu_orientation, 4, "imu.orientation"),
                "angular_velocity": _vector(state.imu_angular_velocity, 3, "imu.angular_velocity"),
                "linear_acceleration": _vector(
                    state.imu_linear_acceleration, 3, "imu.linear_acceleration"
                ),
            },
        }
    )


def damping_command(
    seq: int, stamp: float, state_seq: int, num_joints: int, damping: float
) -> JointCommand:
    """The safe command: every joint damped by ``damping`` [N m s/rad], nothing else."""
    zeros = np.zeros(num_joints)
    return JointCommand(
        seq=seq,
        stamp=float(stamp),
        mode=DAMPING,
        state_seq=int(state_seq),
        tau_ff=zeros,
        q=zeros,
        qd=zeros,
        kp=zeros,
        kd=np.full(num_joints, float(damping)),
    )


def encode_command(command: JointCommand, num_joints: int) -> bytes:
    if command.mode not in MODES:
        raise ProtocolError(f"mode {command.mode!r}: must be one of {', '.join(MODES)}")
    return msgpack.packb(
        {
            "version": PROTOCOL_VERSION,
            "type": COMMAND,
            "seq": int(command.seq),
            "stamp": float(command.stamp),
            "mode": command.mode,
            "state_seq": int(command.state_seq),
            **{
                name: _vector(getattr(command, name), num_joints, name)
                for name in ("tau_ff", "q", "qd", "kp", "kd")
            },
        }
    )


def _unpack(data: bytes, kind: str, num_joints: int) -> dict:
    limit = max_message_size(num_joints)
    if len(data) > limit:  # refused before any decoding: its cost is its size
        raise ProtocolError(f"{len(data)} bytes: larger than any message ({limit})")
    try:
        message = msgpack.unpackb(data, raw=False, strict_map_key=True)
    except Exception as e:  # msgpack raises several types for garbage
        raise ProtocolError(f"not a MessagePack message ({type(e).__name__})") from None
    if not isinstance(message, dict):
        raise ProtocolError(f"expected a map, got {type(message).__name__}")
    version = message.get("version")
    if type(version) is not int or version != PROTOCOL_VERSION:  # not True, not 1.0
        raise ProtocolError(f"version {_shown(version)}, this side speaks {PROTOCOL_VERSION}")
    if message.get("type") != kind:
        raise ProtocolError(f"type {_shown(message.get('type'))}, expected {kind!r}")
    _known_fields(message, _FIELDS[kind], f"a {kind} message")
    seq, stamp = message.get("seq"), message.get("stamp")
    if not isinstance(seq, int) or isinstance(seq, bool) or seq < 0:
        raise ProtocolError(f"seq {_shown(seq)}: must be a non-negative integer")
    if isinstance(stamp, bool) or not isinstance(stamp, (int, float)) or not math.isfinite(stamp):
        raise ProtocolError(f"stamp {_shown(stamp)}: must be a finite number")
    return message


def _known_fields(message: dict, known: frozenset, where: str) -> None:
    unknown = [key for key in message if key not in known]
    if unknown:
        names = ", ".join(_shown(key) for key in unknown[:5])
        raise ProtocolError(f"unknown field(s) {names} in {where} (known: {sorted(known)})")


def _field(message: dict, key: str, size: int, name: str | None = None) -> np.ndarray:
    if key not in message:
        raise ProtocolError(f"missing field {name or key!r}")
    return np.asarray(_vector(message[key], size, name or key))


def decode_state(data: bytes, num_joints: int) -> RobotState:
    message = _unpack(data, STATE, num_joints)
    imu = message.get("imu")
    if not isinstance(imu, dict):
        raise ProtocolError("missing field 'imu'")
    _known_fields(imu, _IMU_FIELDS, "a state's 'imu'")
    return RobotState(
        seq=message["seq"],
        stamp=float(message["stamp"]),
        q=_field(message, "q", num_joints),
        v=_field(message, "v", num_joints),
        tau=_field(message, "tau", num_joints),
        imu_orientation=_field(imu, "orientation", 4, "imu.orientation"),
        imu_angular_velocity=_field(imu, "angular_velocity", 3, "imu.angular_velocity"),
        imu_linear_acceleration=_field(imu, "linear_acceleration", 3, "imu.linear_acceleration"),
    )


def decode_command(data: bytes, num_joints: int) -> JointCommand:
    message = _unpack(data, COMMAND, num_joints)
    mode = message.get("mode")
    if mode not in MODES:
        raise ProtocolError(f"mode {_shown(mode)}: must be one of {', '.join(MODES)}")
    state_seq = message.get("state_seq")
    if not isinstance(state_seq, int) or isinstance(state_seq, bool) or state_seq < -1:
        raise ProtocolError(f"state_seq {_shown(state_seq)}: must be an integer >= -1")
    command = JointCommand(
        seq=message["seq"],
        stamp=float(message["stamp"]),
        mode=mode,
        state_seq=state_seq,
        **{name: _field(message, name, num_joints) for name in ("tau_ff", "q", "qd", "kp", "kd")},
    )
    # A negative gain adds energy; a huge one overflows the drive's PD law (1e308 made
    # it NaN): the drives take neither.
    for name, limit in (("kp", MAX_KP), ("kd", MAX_KD)):
        gains = getattr(command, name)
        if not ((gains >= 0.0).all() and (gains <= limit).all()):
            bad = next(float(g) for g in gains if not 0.0 <= g <= limit)
            raise ProtocolError(f"{name} = {bad}: must be in [0, {limit}]")
    return command


@functools.lru_cache(maxsize=8)
def max_message_size(num_joints: int) -> int:
    """[bytes] Twice the largest valid message for ``num_joints`` joints (every number at
    its widest encoding): a bigger one is no message of this protocol. Every decoder
    refuses one by its length before unpacking it, and the binding receivers set it as
    their ZMQ_MAXMSGSIZE (ZeroMQ drops the connection that sends more)."""
    n, big = num_joints, 2**64 - 1

    def wide(size: int) -> np.ndarray:
        return np.full(size, -1.0e300)

    state = RobotState(big, -1.0e300, wide(n), wide(n), wide(n), wide(4), wide(3), wide(3))
    command = JointCommand(big, -1.0e300, DAMPING, big >> 1, *(wide(n) for _ in range(5)))
    velocity = VelocityCommand(big, -1.0e300, wide(3))
    return 2 * max(
        len(encode_state(state, n)),
        len(encode_command(command, n)),
        len(encode_velocity_command(velocity)),
    )


@dataclasses.dataclass
class VelocityCommand:
    """A remote body velocity command (teleop to controller), heading frame.

    Attributes:
        seq, stamp: as in every message (the sender's clock).
        velocity: [vx, vy, yaw rate] [m/s, m/s, rad/s].
    """

    seq: int
    stamp: float
    velocity: np.ndarray


def encode_velocity_command(command: VelocityCommand) -> bytes:
    return msgpack.packb(
        {
            "version": PROTOCOL_VERSION,
            "type": VELOCITY_COMMAND,
            "seq": int(command.seq),
            "stamp": float(command.stamp),
            "velocity": _vector(command.velocity, 3, "velocity"),
        }
    )


def decode_velocity_command(data: bytes) -> VelocityCommand:
    message = _unpack(data, VELOCITY_COMMAND, 0)
    return VelocityCommand(
        seq=message["seq"],
        stamp=float(message["stamp"]),
        velocity=_field(message, "velocity", 3),
    )
