"""The link's guard: a small process that damps the robot when the controller goes silent.

The RobotLink's own watchdog is a thread of the controller's process, and every thread
of a Python process waits while one holds the interpreter lock: a long call that holds
it (a decoder, a C extension, a pause of the whole process) silences the watchdog with
the diagram. The guard is a process of its own, so nothing in the controller can hold it.
The link writes a heartbeat into a small shared file at every command it sends (the
diagram's and its watchdog's: wall time, the state the command answered, the robot
clock); the guard reads it every GUARD_PERIOD, and when no command has gone out for
``controller_timeout`` it sends the damping command itself, on its own connection to
the robot's command socket (with the controller's keys), every control period until
commands go out again. It acts once the controller has taken the robot (its first
torque or PD command; before it the link's watchdog damps until the first state, and the
drives' own timeout after it), and when the controller's process is gone it sends one
last damping command and exits. It sends
nothing else; what it does not see (a stale or malformed state while the controller
still runs) is the link's watchdog's to act on.

    python -m smartgait.hardware.guard CONFIG_JSON

The link starts and stops it (``RobotLink.start``, ``close``). An exception in the
guard ends it with a traceback on its stderr; the link sees it gone and fails the run
(LinkFault.LINK_FAILED) after its own damping.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import mmap
import os
import signal
import sys
import time
from pathlib import Path

import numpy as np
import zmq
import zmq.auth

from smartgait.hardware.protocol import damping_command, encode_command

GUARD_PERIOD = 0.005
"""[robot-clock s] How often the guard reads the heartbeat (and, while it acts, at least
this often it may send): the damping follows the controller's silence by at most
``controller_timeout`` plus this, plus the guard's own scheduling delay."""
HEARTBEAT_SIZE = 128
"""Bytes of the heartbeat file: float64 [writes, last command wall s (monotonic), its
state seq, its robot-clock stamp, stop, ready, damping commands the guard sent, the
guard's last look (wall s, monotonic), armed (the controller has sent a torque or PD
command)]."""
WRITES, BEAT_WALL, STATE_SEQ, STAMP, STOP, READY, DAMPING_SENT, GUARD_WALL, ARMED = range(9)
MAX_SLEEP = 0.05
"""[wall s] The guard looks at least this often, whatever the robot's clock rate: at the
stop flag, its parent, and (for the link) the sign that it runs."""
GUARD_SILENCE_LIMIT = 1.0
"""[wall s] The link takes a guard that has not looked for this long as gone (stopped,
or starved): the link fails. Twenty of its longest sleeps: no scheduling delay of a
working machine comes near it."""
START_TIMEOUT = 10.0
"""[wall s] How long the link waits for the guard to connect to the robot's socket."""


@dataclasses.dataclass(frozen=True)
class GuardConfig:
    """What the guard needs, passed as JSON on its command line."""

    heartbeat_path: str
    command_endpoint: str
    num_joints: int
    safe_damping: float
    silence_timeout: float
    """[robot s] No command for this long: the guard damps (controller_timeout)."""
    damping_period: float
    """[robot s] The damping command's period (the control period)."""
    real_time_rate: float
    parent_pid: int
    controller_key: str = ""
    """The controller's secret certificate file (empty: the link runs in the clear)."""
    robot_key: str = ""
    """The robot's certificate file (its public key)."""

    def to_json(self) -> str:
        return json.dumps(dataclasses.asdict(self))

    @classmethod
    def from_json(cls, text: str) -> GuardConfig:
        return cls(**json.loads(text))


class Heartbeat:
    """The link's side of the heartbeat file (a seqlock: ``writes`` is odd while a write
    is under way, so the guard never takes half of one)."""

    def __init__(self, path: str):
        with open(path, "wb") as f:
            f.write(b"\0" * HEARTBEAT_SIZE)
        with open(path, "r+b") as f:
            self._map = mmap.mmap(f.fileno(), HEARTBEAT_SIZE)
        self.values = np.frombuffer(self._map, dtype=np.float64)

    def beat(self, wall: float, state_seq: int, stamp: float, control: bool) -> None:
        """A command went out; ``control``: a torque or PD command (arms the guard)."""
        values = self.values
        if control:
            values[ARMED] = 1.0
        values[WRITES] += 1.0
        values[BEAT_WALL] = wall
        values[STATE_SEQ] = state_seq
        values[STAMP] = stamp
        values[WRITES] += 1.0

    def close(self) -> None:
        del self.values  # the array holds the map's buffer
        self._map.close()


def read_heartbeat(values: np.ndarray) -> tuple[float, int, float] | None:
    """(wall, state seq, stamp) of the link's last command; None mid-write."""
    before = values[WRITES]
    wall, seq, stamp = values[BEAT_WALL], values[STATE_SEQ], values[STAMP]
    if before != values[WRITES] or before % 2:
        return None
    return float(wall), int(seq), float(stamp)


def run_guard(config: GuardConfig) -> int:
    with open(config.heartbeat_path, "r+b") as f:
        shared = mmap.mmap(f.fileno(), HEARTBEAT_SIZE)
    values = np.frombuffer(shared, dtype=np.float64)
    context = zmq.Context()
    socket = context.socket(zmq.PUB)
    socket.setsockopt(zmq.SNDHWM, 10)
    socket.setsockopt(zmq.LINGER, 100)
    if config.controller_key:
        public, secret = zmq.auth.load_certificate(config.controller_key)
        socket.curve_publickey, socket.curve_secretkey = public, secret
        socket.curve_serverkey = zmq.auth.load_certificate(config.robot_key)[0]
    socket.connect(config.command_endpoint)
    rate = config.real_time_rate
    period = GUARD_PERIOD / rate
    silence = config.silence_timeout / rate
    damping_period = config.damping_period / rate
    beat = (time.monotonic(), -1, 0.0)
    last_damping, seq = -np.inf, 0
    values[GUARD_WALL] = time.monotonic()
    values[READY] = 1.0
    try:
        while values[STOP] == 0.0:
            now = time.monotonic()
            values[GUARD_WALL] = now
            parent_gone = os.getppid() != config.parent_pid
            read = read_heartbeat(values)
            if read is not None and read[0] > beat[0]:
                beat = read
            last = beat[0]
            armed = values[ARMED] != 0.0
            due = armed and now - last > silence and now - last_damping >= damping_period
            if due:
                # Once more, just before sending: a command that left meanwhile ends
                # the silence (a damping sent after it would override it at the robot).
                read = read_heartbeat(values)
                due = read is None or read[0] <= beat[0]
            if parent_gone or due:
                seq += 1
                state_seq = beat[1]
                # The robot's clock now, from the last command's stamp (0 before any).
                stamp = beat[2] + (now - beat[0]) * rate if state_seq >= 0 else 0.0
                command = damping_command(
                    seq, stamp, state_seq, config.num_joints, config.safe_damping
                )
                socket.send(encode_command(command, config.num_joints))
                last_damping = now
                values[DAMPING_SENT] = seq
            if parent_gone:
                # Nobody else will: the link made the file's directory for this guard.
                heartbeat = Path(config.heartbeat_path)
                heartbeat.unlink(missing_ok=True)
                with contextlib.suppress(OSError):
                    heartbeat.parent.rmdir()
                return 0
            # Acting: wake at the damping's rate; else at the guard's (or, armed, at the
            # moment the silence would begin, if that is sooner).
            if armed and now - last > silence:
                wait = min(period, damping_period)
            elif armed:
                wait = min(period, last + silence - now)
            else:
                wait = period
            time.sleep(min(max(wait, 0.0), MAX_SLEEP))
    finally:
        socket.close()
        context.term()
        del values
        shared.close()
    return 0


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) != 1:
        print("usage: python -m smartgait.hardware.guard CONFIG_JSON", file=sys.stderr)
        return 2
    # A Ctrl-C at the terminal goes to the whole process group: the controller stands
    # the robot down, and the guard goes on until the link stops it (or its parent is
    # gone).
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    return run_guard(GuardConfig.from_json(argv[0]))


if __name__ == "__main__":
    sys.exit(main())
