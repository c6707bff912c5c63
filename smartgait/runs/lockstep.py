"""Two processes exchanging one vector each per control tick, in lockstep: the transport
of the co-simulation (smartgait.runs.cosimulation).

The vectors live in one shared-memory block; a Pipe carries only small messages saying
which tick's vector is ready (and, once, a child's result or its traceback). The parent
writes the ``command`` region, the child the ``state`` region, each in two slots (tick
k in slot k % 2). Each side sends one vector, then waits for one, and ``receive``
returns a copy: a side writes a slot again (its message k + 2) only after the peer's
message that came after the peer read message k, so a slot is never rewritten while it
is read. No clock is involved: the same inputs give the same exchange whatever the
machine's speed.

Waits are bounded, and a peer that ends is seen at once (its end of the pipe closes):
the waiting side raises CosimulationError, with the child's traceback when the child
failed. ``LockstepProcess`` is the parent's side (a context manager that spawns the
child and always stops it and unlinks the memory); the child's function gets its
``LockstepChannel`` as first argument.

    with LockstepProcess(simulate_robot, args, state_size, command_size, period) as channel:
        channel.send(-1, command)
        state = channel.receive(0, timeout=STARTUP_TIMEOUT)
"""

from __future__ import annotations

import multiprocessing
import pickle
import signal
import struct
import sys
import time
import traceback
from multiprocessing import shared_memory

import numpy as np

STARTUP_TIMEOUT = 300.0
"""Longest wait [s] for a message that follows work outside the tick loop: the child's
start-up (importing Drake, building the station, settling it onto boxes), the parent's
controller build, the child's result (its logs, a replay written)."""
TICK_TIMEOUT = 30.0
"""Longest wait [s] for a tick's vector. A tick takes milliseconds; a peer silent this
long is stuck, and waiting on would hang the run."""
STOP_TIMEOUT = 2.0
"""How long the parent lets the child end by itself before terminating it [s]: a child
ends at its next message once the pipe is closed, and none is needed after that."""

_TICK = b"t"
_RESULT = b"r"
_ERROR = b"e"
_TICK_FORMAT = struct.Struct("<q")


class CosimulationError(RuntimeError):
    """The other process failed, ended, went silent or broke the lockstep."""


class PeerClosed(CosimulationError):
    """The other process closed its end of the channel."""


class LockstepChannel:
    """One process's end: sends its vector of a tick, receives the peer's.

    Args:
        connection: this end of the Pipe.
        memory: the shared-memory block (both regions, two slots each).
        state_size, command_size: the vectors' lengths (floats).
        parent: this end is the parent's (it writes commands and reads states).
        period: the control period [s], for the errors' simulation times.
        describe_peer: a callable saying how the peer ended (e.g. its exit code), for the
            error when its end of the pipe closes.
    """

    def __init__(
        self,
        connection,
        memory: shared_memory.SharedMemory,
        state_size: int,
        command_size: int,
        parent: bool,
        period: float,
        describe_peer=None,
    ):
        self._connection = connection
        buffer = np.ndarray((2 * (state_size + command_size),), np.float64, memory.buf)
        states = buffer[: 2 * state_size].reshape(2, state_size)
        commands = buffer[2 * state_size :].reshape(2, command_size)
        self._outgoing, self._incoming = (commands, states) if parent else (states, commands)
        self._peer = "robot" if parent else "controller"
        self._period = period
        self._describe_peer = describe_peer or (lambda: "")
        self.wait_times: list[float] = []
        """Seconds each ``receive`` of a tick waited for the peer's message."""

    @staticmethod
    def memory_size(state_size: int, command_size: int) -> int:
        """Bytes of the shared-memory block for vectors of these lengths."""
        return 8 * 2 * (state_size + command_size)

    def _at(self, tick: int) -> str:
        return f"tick {tick} (t = {tick * self._period:.3f} s)"

    def send(self, tick: int, values) -> None:
        """Writes this side's vector of ``tick`` and tells the peer."""
        self._outgoing[tick % 2] = values
        self._post(_TICK + _TICK_FORMAT.pack(tick), lambda: f"its vector of {self._at(tick)}")

    def receive(self, tick: int, timeout: float = TICK_TIMEOUT) -> np.ndarray:
        """The peer's vector of ``tick`` (a copy), waiting up to ``timeout`` seconds."""
        start = time.perf_counter()
        kind, body = self._next_message(timeout, lambda: f"its vector of {self._at(tick)}")
        if kind != _TICK:
            raise CosimulationError(
                f"the {self._peer} process sent a result instead of its vector of "
                f"{self._at(tick)}: the two sides disagree on the run's number of ticks"
            )
        (sent,) = _TICK_FORMAT.unpack(body)
        if sent != tick:
            raise CosimulationError(
                f"lockstep broken: the {self._peer} process sent {self._at(sent)} where "
                f"{self._at(tick)} was due"
            )
        values = self._incoming[tick % 2].copy()
        self.wait_times.append(time.perf_counter() - start)
        return values

    def send_result(self, result) -> None:
        """The child's last message: its result, pickled (logs, figures)."""
        self._post(_RESULT + pickle.dumps(result, pickle.HIGHEST_PROTOCOL), lambda: "its result")

    def receive_result(self, timeout: float = STARTUP_TIMEOUT):
        """The child's result, once its ticks are done."""
        kind, body = self._next_message(timeout, lambda: "its result after the last tick")
        if kind != _RESULT:
            raise CosimulationError(
                f"the {self._peer} process sent {self._at(_TICK_FORMAT.unpack(body)[0])} "
                "after the last tick: the two sides disagree on the run's number of ticks"
            )
        return pickle.loads(body)

    def send_error(self, text: str) -> None:
        """Tells the peer this side failed, with ``text`` (a traceback)."""
        self._post(_ERROR + text.encode(), lambda: "its failure")

    # The messages' descriptions (``what``, ``awaited``, ``doing``) are callables, formatted
    # only for an error: formatting one costs about as much as sending the message.
    def _post(self, message: bytes, what) -> None:
        try:
            self._connection.send_bytes(message)
        except (BrokenPipeError, ConnectionResetError):
            # The peer is gone: its last message, if it left one, says why.
            if self._connection.poll(0):
                self._read(lambda: f"tried to send {what()}")
            raise PeerClosed(
                f"the {self._peer} process ended{self._describe_peer()} before this one "
                f"could send {what()}"
            ) from None

    def _next_message(self, timeout: float, awaited) -> tuple[bytes, bytes]:
        # poll() returns at a message or at the peer's end closing (its process ended).
        if not self._connection.poll(timeout):
            raise CosimulationError(
                f"the {self._peer} process sent nothing for {timeout:.0f} s (waiting for "
                f"{awaited()}): it is stuck"
            )
        return self._read(lambda: f"waited for {awaited()}")

    def _read(self, doing) -> tuple[bytes, bytes]:
        """The next message as (kind, body); raises at the peer's failure or end, saying
        what this side was ``doing()``."""
        try:
            message = self._connection.recv_bytes()
        except (EOFError, ConnectionResetError):
            raise PeerClosed(
                f"the {self._peer} process ended{self._describe_peer()} while this one {doing()}"
            ) from None
        kind, body = message[:1], message[1:]
        if kind == _ERROR:
            raise CosimulationError(
                f"the {self._peer} process failed (this one {doing()}):\n" + body.decode()
            )
        return kind, body

    def close(self) -> None:
        """Closes this end of the pipe and lets go of the shared memory (its block can
        only close once no array views it)."""
        self._connection.close()
        self._outgoing = self._incoming = None


class LockstepProcess:
    """The parent's side: a child process running ``target(channel, *args)`` at the other
    end of a LockstepChannel, as a context manager.

    The child is spawned (a fresh interpreter: forking a process that holds Drake's or
    Meshcat's threads is unsafe), ignores Ctrl-C (the parent ends it) and reports an
    exception's traceback to the parent before it exits. Leaving the block, however it
    is left (normally, an exception, KeyboardInterrupt), closes the pipe (a child still
    waiting ends), waits STOP_TIMEOUT for the child, terminates it if it is still there,
    and unlinks the shared memory.
    """

    def __init__(
        self, target, args: tuple, state_size: int, command_size: int, period: float, name: str
    ):
        self._target = target
        self._args = args
        self._sizes = (state_size, command_size)
        self._period = period
        self._name = name
        self.process: multiprocessing.process.BaseProcess | None = None
        self._memory: shared_memory.SharedMemory | None = None
        self._channel: LockstepChannel | None = None

    def __enter__(self) -> LockstepChannel:
        context = multiprocessing.get_context("spawn")
        self._memory = shared_memory.SharedMemory(
            create=True, size=LockstepChannel.memory_size(*self._sizes)
        )
        try:
            parent_end, child_end = context.Pipe()
            self.process = context.Process(
                target=_child_main,
                args=(self._target, child_end, self._memory.name, *self._sizes, self._period),
                kwargs={"args": self._args},
                name=self._name,
                daemon=True,  # a parent that exits without leaving the block takes it along
            )
            self.process.start()
            child_end.close()  # the child's death must close the pipe's last copy of its end
            self._channel = LockstepChannel(
                parent_end, self._memory, *self._sizes, True, self._period, self._exit_status
            )
        except BaseException:
            self.__exit__(*sys.exc_info())
            raise
        return self._channel

    def _exit_status(self) -> str:
        self.process.join(1.0)
        code = self.process.exitcode
        if code is None:
            return " (its end of the pipe closed, the process still running)"
        if code < 0:
            return f" (killed by {signal.Signals(-code).name})"
        return f" (exit code {code})"

    def __exit__(self, *exc) -> None:
        try:
            if self._channel is not None:
                self._channel.close()
            if self.process is not None and self.process.pid is not None:
                self.process.join(STOP_TIMEOUT)
                if self.process.is_alive():
                    self.process.terminate()
                    self.process.join(STOP_TIMEOUT)
                if self.process.is_alive():
                    self.process.kill()
                    self.process.join()
        finally:
            if self._memory is not None:
                # Unlinked first: a close that fails (a view still alive) must not
                # leave the block in /dev/shm.
                memory, self._memory = self._memory, None
                try:
                    memory.unlink()
                finally:
                    memory.close()


def _child_main(target, connection, memory_name, state_size, command_size, period, args):
    """The child process: ``target(channel, *args)``, its failure reported to the parent."""
    # Ctrl-C in a terminal reaches the whole process group: the parent handles it and
    # ends this process by closing the pipe.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    memory = shared_memory.SharedMemory(name=memory_name)
    channel = LockstepChannel(connection, memory, state_size, command_size, False, period)
    code = 0
    try:
        target(channel, *args)
    except PeerClosed:
        pass  # the parent ended the run (it finished, failed or was interrupted): no one to tell
    except BaseException:
        code = 1
        try:
            channel.send_error(traceback.format_exc())
        except OSError:
            pass  # the parent is gone too
    finally:
        channel.close()
        memory.close()
    sys.exit(code)


def _echo(channel: LockstepChannel, exchanges: int) -> None:
    """A child that answers each of the parent's vectors with one of its own."""
    state = np.zeros(1)
    for tick in range(exchanges):
        channel.receive(tick, STARTUP_TIMEOUT if tick == 0 else TICK_TIMEOUT)
        channel.send(tick, state)


def round_trip_time(exchanges: int = 5000) -> float:
    """Median wall time [s] of one exchange with an idle child: a vector sent, the
    child's answer received (the transport's own cost per tick)."""
    times = []
    with LockstepProcess(_echo, (exchanges,), 1, 1, 1.0, "smartgait-lockstep-echo") as channel:
        command = np.zeros(1)
        for tick in range(exchanges):
            start = time.perf_counter()
            channel.send(tick, command)
            channel.receive(tick, STARTUP_TIMEOUT if tick == 0 else TICK_TIMEOUT)
            times.append(time.perf_counter() - start)
    return float(np.median(times[1:]))
