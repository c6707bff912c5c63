"""A hostile sender for a receiving socket of the link: huge messages, then a flood.

    python -m smartgait.testing.message_attack ENDPOINT [HUGE_COUNT HUGE_MB FLOOD_COUNT]

It connects a PUB to ENDPOINT (as a teleop or a controller would), sends HUGE_COUNT
messages of HUGE_MB megabytes (default 20 of 100), then FLOOD_COUNT small ones (default
100,000) as fast as it can, and exits. ``attack_receiver`` runs it against a
RemoteCommandReceiver ticking in this process and measures what the receiver went
through (tests/test_safety.py, diagrams/link_benchmark.py).
"""

from __future__ import annotations

import subprocess
import sys
import time

import numpy as np
import zmq
from pydrake.systems.analysis import Simulator

from smartgait.hardware.protocol import (
    MAX_MESSAGES_PER_READ,
    VelocityCommand,
    encode_velocity_command,
)
from smartgait.hardware.remote_command import RemoteCommandReceiver
from smartgait.scenario import HardwareConfig, Remote

PERIOD = 0.002
"""The receiver's update period [s] (the controller's 500 Hz)."""
FLOOD_CONNECT_WAIT = 0.5
"""[s] The flood's connection is given this long to come up (loopback: about 1 ms)."""


def resident_mb() -> float:
    """This process's resident memory now [MB] (Linux /proc; nan elsewhere)."""
    try:
        with open("/proc/self/statm") as f:
            pages = int(f.read().split()[1])
    except OSError:
        return float("nan")
    import resource

    return pages * resource.getpagesize() / 1e6


def send_attack(endpoint: str, huge_count: int, huge_mb: float, flood_count: int) -> None:
    context = zmq.Context()
    socket = context.socket(zmq.PUB)
    socket.setsockopt(zmq.SNDHWM, 0)  # queue everything: the receiver decides what it takes
    socket.setsockopt(zmq.LINGER, 2000)
    socket.connect(endpoint)
    time.sleep(0.2)
    huge = zmq.Frame(b"\x81" * int(huge_mb * 1e6))
    for _ in range(huge_count):
        socket.send(huge, copy=False)
        time.sleep(0.05)  # each after a reconnect (the receiver drops the connection)
    socket.close()
    # The flood on a connection of its own: the receiver dropped the first one at the
    # last huge message, and a PUB sends nothing while it reconnects (the flood once
    # left entirely in that gap). A fresh connection is up, its subscription passed on,
    # well within FLOOD_CONNECT_WAIT.
    flood = context.socket(zmq.PUB)
    flood.setsockopt(zmq.SNDHWM, 0)
    flood.setsockopt(zmq.LINGER, 2000)
    flood.connect(endpoint)
    time.sleep(FLOOD_CONNECT_WAIT)
    small = encode_velocity_command(VelocityCommand(1, 0.0, [0.1, 0.0, 0.0]))
    for _ in range(flood_count):
        flood.send(small)
    flood.close()
    context.term()


def attack_receiver(
    huge_count: int = 20, huge_mb: float = 100.0, flood_count: int = 100_000
) -> dict:
    """A RemoteCommandReceiver ticked every PERIOD in this process while a legitimate
    teleop sends one command per tick and the attacker (another process) sends its
    messages. Returns update times [ms] before and during the attack, the resident
    memory growth [MB], and the legitimate commands taken after the attack."""
    from smartgait.testing.endpoints import loopback_endpoints

    config = HardwareConfig(**loopback_endpoints())
    receiver = RemoteCommandReceiver(Remote(), config, period=PERIOD)
    simulator = Simulator(receiver)
    context = simulator.get_mutable_context()
    receiver.GetInputPort("enable").FixValue(context, [1.0])
    zmq_context = zmq.Context()
    teleop = zmq_context.socket(zmq.PUB)
    teleop.setsockopt(zmq.LINGER, 0)
    good = encode_velocity_command(VelocityCommand(1, 0.0, [0.2, 0.0, 0.0]))

    def tick() -> float:
        teleop.send(good)
        start = time.perf_counter()
        simulator.AdvanceTo(context.get_time() + PERIOD)
        elapsed = time.perf_counter() - start
        time.sleep(PERIOD)
        return elapsed * 1e3

    try:
        receiver.open()
        teleop.connect(config.remote_command_endpoint)
        for _ in range(100):
            tick()
        normal = [tick() for _ in range(300)]
        memory_before = resident_mb()
        status_before = receiver.GetOutputPort("command_status").Eval(context).copy()
        attacker = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "smartgait.testing.message_attack",
                config.remote_command_endpoint,
                str(huge_count),
                str(huge_mb),
                str(flood_count),
            ]
        )
        attacked, memory_peak = [], memory_before
        while attacker.poll() is None or len(attacked) < 300:
            attacked.append(tick())
            if len(attacked) % 25 == 0:
                memory_peak = max(memory_peak, resident_mb())
            if len(attacked) > 200_000:
                attacker.kill()
                break

        # The flood's rest drains, MAX_MESSAGES_PER_READ an update: it is over when an
        # update takes less than a batch (the socket's queue emptied).
        def taken_so_far() -> float:
            status = receiver.GetOutputPort("command_status").Eval(context)
            return status[1] + status[2]

        count = taken_so_far()
        while len(attacked) < 200_000:
            attacked.append(tick())
            count, previous = taken_so_far(), count
            if count - previous < MAX_MESSAGES_PER_READ // 2:
                break
        for _ in range(20):
            attacked.append(tick())
        status = receiver.GetOutputPort("command_status").Eval(context)
        # Every message taken off the socket (valid or not) beyond the teleop's own.
        taken = status[1] + status[2] - status_before[1] - status_before[2] - len(attacked)
        received = status[1]
        for _ in range(100):
            tick()
        received_after = receiver.GetOutputPort("command_status").Eval(context)[1] - received
        fresh = receiver.GetOutputPort("command_fresh").Eval(context)[0]
    finally:
        receiver.close()
        zmq_context.destroy(linger=0)
    return {
        "update_ms_normal_median": float(np.median(normal)),
        "update_ms_normal_max": float(np.max(normal)),
        "update_ms_attacked_median": float(np.median(attacked)),
        "update_ms_attacked_max": float(np.max(attacked)),
        "memory_growth_mb": memory_peak - memory_before,
        "memory_mb": memory_peak,
        "attack_messages_taken": int(taken),
        "legitimate_commands_after": int(received_after),
        "fresh_after": bool(fresh),
        "attacker_exit": attacker.returncode,
    }


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    endpoint, *counts = argv
    huge_count, huge_mb, flood_count = (
        (int(counts[0]), float(counts[1]), int(counts[2])) if counts else (20, 100.0, 100_000)
    )
    send_attack(endpoint, huge_count, huge_mb, flood_count)
    return 0


if __name__ == "__main__":
    sys.exit(main())
