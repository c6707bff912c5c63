"""A controller whose diagram thread stalls holding the interpreter lock, for testing the
link's guard process (smartgait.hardware.guard).

    python -m smartgait.testing.stalling_controller CONFIG_JSON

CONFIG_JSON: ``hardware`` (HardwareConfig fields), ``num_joints``, ``control_period``
[robot s], ``safe_damping``, ``guard`` (bool), and robot-clock seconds ``before``,
``stall`` and ``after``. It opens a RobotLink, waits for the first state, sends zero
torques every control period for ``before``, then holds the interpreter lock for
``stall`` (one C call through ctypes.PyDLL, which does not release it: no other thread
of this process runs meanwhile, the link's watchdog among them), then sends torques
again for ``after``, and prints the link's counters and fault log as JSON.
``stall_the_controller`` runs it against a RecordingRobot in the caller's process
(tests/test_link_guard.py, diagrams/link_benchmark.py).
"""

from __future__ import annotations

import ctypes
import dataclasses
import json
import subprocess
import sys
import threading
import time

import numpy as np
import zmq

from smartgait.hardware.link import RobotLink
from smartgait.hardware.protocol import TORQUE, RobotState, decode_command, encode_state
from smartgait.hardware.security import AllowList, LinkKeys, serve_securely
from smartgait.scenario import HardwareConfig
from smartgait.testing.endpoints import loopback_endpoints

NUM_JOINTS = 18
CONTROL_PERIOD = 0.002
SAFE_DAMPING = 2.5


class _Timespec(ctypes.Structure):
    _fields_ = [("tv_sec", ctypes.c_long), ("tv_nsec", ctypes.c_long)]


def hold_the_interpreter(seconds: float) -> None:
    """Sleeps ``seconds`` inside one C call that keeps the interpreter lock."""
    libc = ctypes.PyDLL(None)  # PyDLL: the call keeps the lock (CDLL would release it)
    whole = int(seconds)
    request = _Timespec(whole, int((seconds - whole) * 1e9))
    libc.nanosleep(ctypes.byref(request), None)


def run(config: dict) -> dict:
    hardware = HardwareConfig(**config["hardware"])
    n = config["num_joints"]
    rate = hardware.real_time_rate
    period_wall = config["control_period"] / rate
    link = RobotLink(
        hardware,
        n,
        np.full(n, 10.0),
        config["control_period"],
        safe_damping=config["safe_damping"],
        guard=config["guard"],
    )

    def control(robot_seconds: float) -> None:
        end = time.monotonic() + robot_seconds / rate
        while time.monotonic() < end:
            snapshot = link.snapshot()
            seq = snapshot.state.seq if snapshot.state is not None else -1
            link.send_command(np.zeros(n), seq)
            time.sleep(period_wall)

    with link:
        link.wait_for_first_state()
        control(config["before"])
        hold_the_interpreter(config["stall"] / rate)
        control(config["after"])
        counters = link.snapshot().counters
        log = [record.as_dict() for record in link.fault_log()]
    return {
        "counters": dataclasses.asdict(counters),
        "fault_log": log,
        "guard_damping_sent": link.guard_damping_sent,
    }


class RecordingRobot:
    """A robot side in a thread of the caller's process: publishes states every 2 ms of
    its clock (``rate`` times the wall's) unless ``publish`` is off, and records every
    command's arrival (robot clock), mode and seq in ``received``. With ``keys`` it serves
    both sockets with CurveZMQ as smartgait-bridge does (``keys.robot`` its own, an
    AllowList of ``keys.controller``, started here: ``allow_list``)."""

    def __init__(self, config: HardwareConfig, rate: float, keys: LinkKeys | None = None):
        self.rate = rate
        self.context = zmq.Context()
        self.allow_list = None
        self.states = self.context.socket(zmq.PUB)
        self.commands = self.context.socket(zmq.SUB)
        self.commands.setsockopt(zmq.SUBSCRIBE, b"")
        if keys is not None:
            self.allow_list = AllowList(self.context, (keys.controller,)).start()
            for socket in (self.states, self.commands):
                socket.setsockopt(zmq.LINGER, 0)
                serve_securely(socket, keys.robot, "the test robot")
        self.states.bind(config.state_endpoint)
        self.commands.bind(config.command_endpoint)
        self.received: list[tuple[float, str, int]] = []
        self.publish = True
        self._stop = threading.Event()
        self._start = time.monotonic()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def clock(self) -> float:
        return (time.monotonic() - self._start) * self.rate

    @property
    def modes(self) -> list[str]:
        """The received commands' modes, in order."""
        return [mode for _, mode, _ in self.received]

    def _run(self) -> None:
        n, seq, next_state = NUM_JOINTS, 0, 0.0
        while not self._stop.is_set():
            if self.publish and self.clock() >= next_state:
                seq += 1
                state = RobotState(
                    seq, self.clock(), *(np.zeros(n),) * 3, [1, 0, 0, 0], np.zeros(3), np.zeros(3)
                )
                self.states.send(encode_state(state, n))
                next_state += 0.002
            while self.commands.poll(0):
                command = decode_command(self.commands.recv(), n)
                self.received.append((self.clock(), command.mode, command.seq))
            time.sleep(0.0005)

    def __enter__(self) -> RecordingRobot:
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._thread.join()
        self.states.close(linger=0)
        self.commands.close(linger=0)
        if self.allow_list is not None:
            self.allow_list.stop()
        self.context.term()


@dataclasses.dataclass
class StallRun:
    received: list[tuple[float, str, int]]
    """(robot-clock arrival, mode, seq) of every command the robot received."""
    report: dict
    """The controller's link counters and fault log."""
    start: float
    """The robot-clock arrival of the last torque command before the stall..."""
    end: float
    """...and of the first after it."""


def stall_the_controller(guard: bool, stall: float, rate: float) -> StallRun:
    """A controller in another process stalls its diagram for ``stall`` robot seconds
    holding the interpreter lock, 0.3 s into its run, on a robot clock at ``rate``."""
    config = HardwareConfig(**loopback_endpoints(), real_time_rate=rate)
    program = {
        "hardware": {
            "state_endpoint": config.state_endpoint,
            "command_endpoint": config.command_endpoint,
            "remote_command_endpoint": config.remote_command_endpoint,
            "real_time_rate": rate,
        },
        "num_joints": NUM_JOINTS,
        "control_period": CONTROL_PERIOD,
        "safe_damping": SAFE_DAMPING,
        "guard": guard,
        "before": 0.3,
        "stall": stall,
        "after": 0.3,
    }
    with RecordingRobot(config, rate) as robot:
        result = subprocess.run(
            [sys.executable, "-m", "smartgait.testing.stalling_controller", json.dumps(program)],
            capture_output=True,
            text=True,
            timeout=120 + 2 * stall / rate,
        )
        received = list(robot.received)
    if result.returncode != 0:
        raise RuntimeError(f"the stalling controller failed:\n{result.stderr}")
    report = json.loads(result.stdout.splitlines()[-1])
    torques = [t for t, mode, _ in received if mode == TORQUE]
    gaps = np.diff(torques)
    k = int(np.argmax(gaps))
    if gaps[k] < 0.8 * stall:
        raise RuntimeError(f"no stall among the torques: longest gap {gaps[k]:.3f} s")
    return StallRun(received, report, torques[k], torques[k + 1])


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    print(json.dumps(run(json.loads(argv[0]))), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
