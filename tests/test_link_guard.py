"""The link's guard process and its watchdog's failures: the damping goes out while the
controller's process is held (a call keeping the interpreter lock), before the first
state, and a watchdog that raises or a guard that dies fails the link for good."""

from __future__ import annotations

import signal
import time

import numpy as np
import pytest

from smartgait.hardware.guard import GUARD_PERIOD, GUARD_SILENCE_LIMIT
from smartgait.hardware.link import LinkFailure, LinkFault, RobotLink
from smartgait.hardware.protocol import (
    DAMPING,
    TORQUE,
)
from smartgait.scenario import HardwareConfig
from smartgait.testing.endpoints import loopback_endpoints
from smartgait.testing.stalling_controller import RecordingRobot, stall_the_controller

N = 18
PERIOD = 0.002
SAFE_DAMPING = 2.5
RATE = 0.25
"""The robot's clock at a quarter of the wall's, as in tests/test_hardware.py: the 50 ms
(robot) budget is 200 ms of wall time, which a busy 2-core machine's scheduling keeps."""
DAMPING_BUDGET = 0.05
"""[robot s] From the diagram's stall to the first damping command at the robot."""


def test_a_diagram_holding_the_interpreter_for_1_s_gets_damping_within_50_ms():
    """The diagram's thread holds the interpreter lock for 1 s of the robot's clock (the
    link's watchdog thread cannot run): the guard process's damping reaches the robot
    within 50 ms of the stall and keeps coming through it, every control period or so,
    so the robot never has to fall back on its own command timeout. Without the guard
    (the control) nothing at all arrives during the stall: the stall is real, and what
    damps the robot in the first run is the guard."""
    run = stall_the_controller(guard=True, stall=1.0, rate=RATE)
    received, report, start, end = run.received, run.report, run.start, run.end
    damping = np.array([t for t, mode, _ in received if mode == DAMPING and start < t < end])
    assert damping.size, "no damping during the stall"
    first = damping[0] - start
    print(f"first damping {first * 1e3:.1f} ms (robot) after the stall; {damping.size} in it")
    assert first <= DAMPING_BUDGET
    gaps = np.diff(np.r_[damping, end])
    assert gaps.max() <= DAMPING_BUDGET, f"damping paused {gaps.max():.3f} s in the stall"
    assert damping.size >= 0.5 * (end - start) / (PERIOD + GUARD_PERIOD)
    # After it the controller's torques resume (its link judged and cleared the stall).
    after = [t for t, mode, _ in received if mode == TORQUE and t >= end]
    assert len(after) >= 0.5 * 0.3 / PERIOD, f"{len(after)} torques after the stall"
    assert report["counters"]["commands_sent"] > 0
    # Every damping command while the lock was held was the guard's (the watchdog
    # thread's come once the stall is over, before the diagram's next torque).
    assert report["guard_damping_sent"] >= np.count_nonzero(damping < start + 1.0)

    stall = 1.0
    run = stall_the_controller(guard=False, stall=stall, rate=RATE)
    received, start = run.received, run.start
    # (The watchdog thread's damping comes the moment the stall ends, before the
    # diagram's next torque: after start + stall.)
    during = [t - start for t, _, _ in received if start < t < start + stall]
    assert during == [], f"commands at {during} s into a stall without the guard"


def test_damping_goes_out_before_the_first_state():
    """No robot state yet (the controller is up, the robot's states not): the link's
    watchdog sends damping every control period or so, and the link says NO_STATE."""
    config = HardwareConfig(**loopback_endpoints())
    with RecordingRobot(config, RATE) as robot:
        robot.publish = False
        with RobotLink(config, N, np.full(N, 10.0), PERIOD, safe_damping=SAFE_DAMPING) as link:
            time.sleep(0.3)
            snapshot = link.snapshot()
        received = list(robot.received)
    assert snapshot.fault == LinkFault.NO_STATE
    damping = [t for t, mode, _ in received if mode == DAMPING]
    assert len(damping) == len(received) >= 0.3 / (2 * PERIOD) * 0.5


@pytest.mark.parametrize("failure", ["watchdog raises", "guard dies"])
def test_a_broken_watchdog_or_guard_fails_the_link_after_damping(failure, capfd):
    """An exception in the watchdog thread is not swallowed, nor is the guard's death
    ignored: the reason goes to stderr and the fault log, damping goes out, and the
    diagram's next read and command raise LinkFailure (for good)."""
    config = HardwareConfig(**loopback_endpoints())
    with RecordingRobot(config, RATE) as robot:
        with RobotLink(config, N, np.full(N, 10.0), PERIOD, safe_damping=SAFE_DAMPING) as link:
            link.wait_for_first_state()
            for _ in range(20):
                link.send_command(np.zeros(N), link.snapshot().state.seq)
                time.sleep(PERIOD)
            if failure == "watchdog raises":

                def broken():
                    raise ZeroDivisionError("a bug in the watchdog")

                link._watch = broken
            else:
                link._guard.kill()
            time.sleep(0.05)  # the torques on their way arrive first
            before = len(robot.received)
            deadline = time.monotonic() + 2.0
            while not link._fatal and time.monotonic() < deadline:
                time.sleep(0.005)
            with pytest.raises(LinkFailure, match="watchdog thread raised|guard process"):
                link.snapshot()
            with pytest.raises(LinkFailure):
                link.send_command(np.zeros(N), 0)
            log = link.fault_log()
        time.sleep(0.05)
        after = robot.received[before:]
    assert log[-1].code == LinkFault.LINK_FAILED
    assert after and all(mode == DAMPING for _, mode, _ in after)
    assert "robot link failed" in capfd.readouterr().err


def test_the_link_starts_without_a_fault_beside_a_robot_already_publishing():
    """The guard starts before the state socket connects: its start-up (hundreds of ms)
    leaves no pile of unread states behind (a flood fault at every start, before)."""
    config = HardwareConfig(**loopback_endpoints())
    with RecordingRobot(config, 1.0):
        with RobotLink(config, N, np.full(N, 10.0), PERIOD, safe_damping=SAFE_DAMPING) as link:
            link.wait_for_first_state()
            for _ in range(100):
                link.send_command(np.zeros(N), link.snapshot().state.seq)
                time.sleep(PERIOD)
            log = link.fault_log()
    assert log == []


def test_the_guard_outlives_a_ctrl_c_and_a_stopped_guard_fails_the_link():
    """A Ctrl-C at the terminal reaches the whole process group: the guard goes on (the
    controller stands the robot down through it). A guard that stops running (stopped,
    or starved) for GUARD_SILENCE_LIMIT is a guard gone: the link fails."""
    config = HardwareConfig(**loopback_endpoints())
    with RecordingRobot(config, 1.0):
        with RobotLink(config, N, np.full(N, 10.0), PERIOD, safe_damping=SAFE_DAMPING) as link:
            link.wait_for_first_state()
            guard = link._guard
            guard.send_signal(signal.SIGINT)
            time.sleep(0.3)
            assert guard.poll() is None and not link._fatal
            guard.send_signal(signal.SIGSTOP)
            try:
                deadline = time.monotonic() + GUARD_SILENCE_LIMIT + 2.0
                with pytest.raises(LinkFailure, match="guard process has not run"):
                    while time.monotonic() < deadline:
                        link.send_command(np.zeros(N), link.snapshot().state.seq)
                        time.sleep(PERIOD)
            finally:
                guard.send_signal(signal.SIGCONT)


def test_the_guard_waits_for_the_controllers_first_command():
    """Before the controller's first torque or PD command the guard does not act (the
    robot is not the controller's yet, and a damping of the guard's could land just
    after that first command): 0.3 s with a state and no command, no damping from it.
    (From the first command on: the freeze test above.)"""
    config = HardwareConfig(**loopback_endpoints())
    with RecordingRobot(config, 1.0) as robot:
        link = RobotLink(config, N, np.full(N, 10.0), PERIOD, safe_damping=SAFE_DAMPING)
        with link:
            link.wait_for_first_state()
            time.sleep(0.05)  # the watchdog's damping before the first state arrives
            first_state = len(robot.received)
            time.sleep(0.3)  # no command: longer than controller_timeout
            received = robot.received[first_state:]
    assert link.guard_damping_sent == 0
    assert received == []
