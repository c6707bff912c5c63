"""The co-simulation (smartgait.runs.cosimulation): the robot in a child process, the
controller in this one, a control tick apart, in lockstep; and its transport
(smartgait.runs.lockstep): the child's failure or death is an error here, never a hang."""

import multiprocessing
import os
import time
from multiprocessing import shared_memory
from pathlib import Path

import numpy as np
import pytest

from smartgait.runs.lockstep import (
    STARTUP_TIMEOUT,
    CosimulationError,
    LockstepChannel,
    LockstepProcess,
    round_trip_time,
)

SCENARIOS = Path(__file__).resolve().parents[1] / "diagrams" / "scenarios"


# -- the transport ----------------------------------------------------------------------
def _doubles(channel: LockstepChannel, ticks: int, fail_at: int, how: str) -> None:
    """A child answering each vector with twice it, until ``fail_at``, then failing
    ``how``: "raise", "exit" (os._exit, no word), "hang"."""
    for tick in range(ticks):
        if tick == fail_at:
            if how == "raise":
                raise ValueError(f"scripted failure at tick {tick}")
            if how == "exit":
                os._exit(3)
            time.sleep(60)
        channel.send(tick, 2.0 * channel.receive(tick))
    channel.send_result({"ticks": ticks})


def _exchange(channel, ticks, timeout=10.0):
    answers = []
    for tick in range(ticks):
        channel.send(tick, np.full(3, float(tick)))
        answers.append(channel.receive(tick, STARTUP_TIMEOUT if tick == 0 else timeout))
    return answers


def _no_children_left():
    return multiprocessing.active_children() == []


def test_a_lockstep_exchange_carries_every_tick_and_the_result():
    with LockstepProcess(_doubles, (50, -1, ""), 3, 3, 0.002, "test-doubles") as channel:
        answers = _exchange(channel, 50)
        assert channel.receive_result() == {"ticks": 50}
    assert [a[0] for a in answers] == [2.0 * k for k in range(50)]
    assert _no_children_left()


@pytest.mark.parametrize(
    "how, expected",
    [
        ("raise", r"failed[\s\S]*ValueError: scripted failure at tick 7"),
        ("exit", r"ended \(exit code 3\)"),
    ],
)
def test_a_child_that_fails_or_dies_is_an_error_here_at_once(how, expected):
    start = time.perf_counter()
    with pytest.raises(CosimulationError, match=expected):
        with LockstepProcess(_doubles, (50, 7, how), 3, 3, 0.002, "test-doubles") as channel:
            _exchange(channel, 50)
    assert time.perf_counter() - start < 10.0
    assert _no_children_left()


def test_a_silent_child_is_an_error_after_the_timeout_and_is_stopped():
    with pytest.raises(CosimulationError, match=r"sent nothing for 1 s .*tick 3"):
        with LockstepProcess(_doubles, (50, 3, "hang"), 3, 3, 0.002, "test-doubles") as channel:
            _exchange(channel, 50, timeout=1.0)
    assert _no_children_left()


def test_leaving_early_ends_the_child_and_unlinks_the_memory():
    process = LockstepProcess(_doubles, (50, -1, ""), 3, 3, 0.002, "test-doubles")
    with pytest.raises(KeyboardInterrupt):
        with process as channel:
            _exchange(channel, 5)
            memory_name = process._memory.name
            raise KeyboardInterrupt
    assert process.process.exitcode == 0  # it saw the pipe close and ended by itself
    assert _no_children_left()
    with pytest.raises(FileNotFoundError):
        shared_memory.SharedMemory(name=memory_name)


def test_the_round_trip_is_far_below_a_control_tick():
    # About 50 us on an idle 2-core machine; the bound leaves room for a loaded one.
    assert round_trip_time(2000) < 1e-3
