"""The controller's end of the robot link: ZeroMQ sockets, a watchdog thread and a guard
process.

The diagram drains the robot's state stream itself, at each read (``snapshot``, just
before a control tick): it keeps the newest good state and counts what it rejects. The
thread is the watchdog: every WATCHDOG_PERIOD it drains the stream too (states may wait
unread while the diagram is busy, and they are not stale for that) and judges the link:
before the first state, when the state is older than ``state_timeout``, a malformed
message arrived, or the diagram has sent no command for ``controller_timeout`` (it is
stuck), the thread itself sends the damping command every control period, so the safe
command goes out whatever the diagram does. The thread does not wake on every state: the
controller's two threads share one interpreter lock, and every wake-up of the watchdog
is time the diagram waits (with a thread woken by each state, and at least every
millisecond, the diagram's own systems ran up to twice as long as in one thread).

Sharing the lock, the thread also stops while a call holds it: the guard process
(smartgait.hardware.guard) sends the damping command when no command at all has left
the process for ``controller_timeout``. An exception in the watchdog, or the guard gone,
fails the link for good (LinkFault.LINK_FAILED: damping, and the diagram's next read or
command raises LinkFailure). Commands from the diagram pass through ``send_command`` (a
torque and optionally a PD law for the drives), which refuses NaN, out-of-limit torques
and gains, and sends damping instead while the link is at fault.

Durations are robot-clock seconds: wall seconds times ``real_time_rate``
(HardwareConfig).
"""

from __future__ import annotations

import collections
import dataclasses
import enum
import math
import os
import shutil
import subprocess
import sys
import tempfile
import threading
import time
import traceback
from pathlib import Path

import numpy as np
import zmq

from smartgait.hardware.guard import (
    DAMPING_SENT,
    GUARD_SILENCE_LIMIT,
    GUARD_WALL,
    READY,
    START_TIMEOUT,
    STOP,
    GuardConfig,
    Heartbeat,
)
from smartgait.hardware.protocol import (
    MAX_MESSAGES_PER_READ,
    PD,
    TORQUE,
    JointCommand,
    ProtocolError,
    RobotState,
    damping_command,
    decode_state,
    encode_command,
)
from smartgait.hardware.security import LinkKeys, announce_clear_link, connect_securely
from smartgait.joint_command import MAX_KD, MAX_KP, PD_BLOCKS, split_pd
from smartgait.scenario import HardwareConfig

LIMIT_TOLERANCE = 1e-3
"""A torque beyond its joint's limit by more than this share is refused; up to it (an
optimizer's tolerance) it is clipped to the limit."""
CLOSE_LINGER_MS = 100
"""How long closing waits for the last damping command to leave [ms]."""
WATCHDOG_PERIOD = 0.005
"""While the link is healthy the watchdog thread wakes this often [robot-clock s] to
drain the state stream and judge the link, so a fault it must act on (the diagram stuck)
is seen at most about this much after its timeout; while such a fault lasts it wakes
every control period, the damping's own rate. A stale state is also seen by the diagram,
at its next read."""
RESPONSE_HISTORY = 100_000
"""The link keeps the newest this many response times (read to command, response_times)."""
FAULT_LOG_SIZE = 1000
"""The link keeps this many fault records (the newest); the count of faults is kept in full."""
MAX_SEQUENCE_GAP = 1000
"""A state continues the stream if its seq is above the last one's by at most this (two
seconds of the robot's 500 states a second lost on the way)..."""
MAX_STAMP_GAP = 2.0
"""...and its stamp above the last one's by at most this [s]. Anything else (an old or a
forged message, a restarted robot) is a candidate stream..."""
RESTART_CONFIRMATIONS = 3
"""...taken as the robot's new stream only once this many more messages continue it."""
FIRST_STATE_POLL = 0.001
"""[wall s] How often ``wait_for_first_state`` drains the socket while it waits."""
GIL_SWITCH_INTERVAL = 0.0005
"""[s] Python hands the interpreter lock between threads this often (default 5 ms):
the watchdog thread must get to run within a fraction of a millisecond of waking while
the controller computes. It costs the diagram nothing while the watchdog sleeps."""


class LinkFault(enum.IntEnum):
    """The station's fault code (``station_fault`` output); 0 is healthy."""

    OK = 0
    NO_STATE = 1
    """No state has arrived yet."""
    STALE_STATE = 2
    """The newest state is older than ``state_timeout``."""
    MALFORMED_STATE = 3
    """A malformed message arrived (or the robot restarted its sequence), and fewer than
    ``healthy_messages_to_clear`` good ones since."""
    REJECTED_COMMAND = 4
    """The controller's last command was NaN or beyond a joint's limit (damping sent)."""
    CLOCK_LAG = 5
    """The controller's clock fell more than ``max_clock_lag`` behind the robot's."""
    CONTROLLER_STALLED = 6
    """The diagram sent no command for ``controller_timeout``."""
    LINK_FAILED = 7
    """The link's watchdog thread raised, or its guard process is gone: the link cannot
    keep its guarantee, so it sends damping and the diagram's next call raises
    LinkFailure (for good: a new RobotLink, or a restart, is the way back)."""


class LinkFailure(RuntimeError):
    """The link failed for good (LinkFault.LINK_FAILED); the message says why."""


@dataclasses.dataclass
class LinkCounters:
    states_received: int = 0
    states_malformed: int = 0
    states_missed: int = 0
    """Sequence numbers skipped (messages lost on the way)."""
    commands_sent: int = 0
    commands_rejected: int = 0
    damping_sent: int = 0
    fault_onsets: int = 0
    robot_restarts: int = 0
    """The robot's sequence started again from below the last one seen."""
    deadline_misses: int = 0
    """Commands sent more than a control period (robot clock) after the diagram read the
    state they answer: ticks the controller did not finish in time."""

    def as_list(self) -> list[float]:
        # Every tick: field by field (dataclasses.astuple deep-copies, ten times slower).
        return [float(getattr(self, name)) for name in _COUNTER_FIELDS]


_COUNTER_FIELDS = tuple(field.name for field in dataclasses.fields(LinkCounters))


@dataclasses.dataclass
class FaultRecord:
    """One fault of the link: when it began, which limit tripped, and the figures that
    tripped it, as the thread that noticed it saw them. Times are robot-clock seconds."""

    code: LinkFault
    onset_s: float
    """The robot's clock at the onset (extrapolated from the newest state; nan before the
    first state)."""
    state_age_s: float
    """Age of the newest state at the onset (compare ``state_timeout``)."""
    since_command_s: float
    """Time since the diagram's last command at the onset (compare ``controller_timeout``;
    nan before its first command)."""
    clock_lag_s: float
    """The controller's clock lag at the onset (compare ``max_clock_lag``)."""
    link_thread_gap_s: float
    """How long the link's thread had not run at the onset (robot clock): above
    ``state_timeout``, the thread itself could not read the states (the process was
    stalled), rather than the robot having sent none."""
    noticed_by: str
    """``diagram`` (a snapshot or a command) or ``watchdog`` (the link's thread)."""
    previous: LinkFault
    """The code before it: OK for a fault's onset, another code when a fault changes."""
    detail: str = ""
    """The link's last error at the onset (a rejected message or command)."""
    duration_s: float | None = None
    """How long the fault lasted (None while it lasts)."""

    def as_dict(self) -> dict:
        record = dataclasses.asdict(self)
        record["code"] = self.code.name
        record["previous"] = self.previous.name
        return record


@dataclasses.dataclass(frozen=True)
class LinkSnapshot:
    """What the diagram reads each tick (never changed once made)."""

    state: RobotState | None
    fault: LinkFault
    age: float
    """Robot-clock seconds since the newest good state was read off the socket (inf
    before the first): from its arrival to the next drain, up to a control period (while
    the diagram runs) or WATCHDOG_PERIOD (while it does not) less than its real age."""
    robot_time: float
    """The robot's clock now, extrapolated from the newest state's stamp (nan before)."""
    counters: LinkCounters
    last_error: str

    def __deepcopy__(self, memo) -> LinkSnapshot:
        return self  # immutable: contexts may share it (Drake copies state every update)


class RobotLink:
    """Receives robot states and sends joint commands (docs/hardware_protocol.md).

    Use as a context manager, or call ``start`` and ``close``::

        with RobotLink(config, n, limits, period, safe_damping=2.5) as link:
            state = link.wait_for_first_state()
            ...
            link.send_command(tau, state.seq)
    """

    def __init__(
        self,
        config: HardwareConfig,
        num_joints: int,
        effort_limits: np.ndarray,
        control_period: float,
        joint_names: tuple[str, ...] | None = None,
        *,
        safe_damping: float,
        guard: bool = True,
    ):
        """``guard``: start the guard process with the link (off only to test what the
        watchdog thread does alone)."""
        if not (math.isfinite(safe_damping) and safe_damping > 0):
            raise ValueError(f"safe_damping = {safe_damping}: must be > 0 [N m s/rad]")
        self._keys = LinkKeys.from_config(config)
        if self._keys is not None:
            self._keys.controller.require_secret("the controller")
        self._use_guard = guard
        self._guard: subprocess.Popen | None = None
        self._heartbeat: Heartbeat | None = None
        self._guard_dir: str | None = None
        self._fatal = ""
        self._guard_damping_sent = 0
        self._safe_damping = float(safe_damping)
        self.config = config
        self._n = num_joints
        self._joint_names = tuple(joint_names or (f"joint {i}" for i in range(num_joints)))
        self._limits = np.asarray(effort_limits, float)
        if self._limits.shape != (num_joints,):
            raise ValueError(f"effort_limits: {self._limits.size} values for {num_joints} joints")
        # For the bulk check of every command (_command_ok): the torques' tolerated
        # bounds, and the gains' upper bounds in the PD vector's kp, kd order.
        self._tolerated = self._limits * (1.0 + LIMIT_TOLERANCE)
        self._gain_max = np.r_[np.full(num_joints, MAX_KP), np.full(num_joints, MAX_KD)]
        self._rate = config.real_time_rate
        self._watchdog_period_wall = WATCHDOG_PERIOD / self._rate
        self._control_period = control_period
        self._damping_period = control_period / self._rate  # wall seconds
        # Wall time of the diagram's last read of the link, and the robot-clock seconds
        # from each read to the command that followed it.
        self._read_wall: float | None = None
        self._responses: collections.deque[float] = collections.deque(maxlen=RESPONSE_HISTORY)
        # _lock guards the link's figures; _send_lock serializes the command socket (the
        # diagram's thread and the watchdog both send) and every send decision, so a
        # torque can never overtake a damping command decided at the same moment.
        # _recv_lock serializes the state socket (the diagram and the watchdog both
        # drain it). Order: _send_lock, then _recv_lock, then _lock.
        self._lock = threading.Lock()
        self._send_lock = threading.Lock()
        self._recv_lock = threading.Lock()
        self._stop = threading.Event()
        self._first_state = threading.Event()
        self._thread: threading.Thread | None = None
        self._zmq: zmq.Context | None = None
        self._state_socket = None
        self._command_socket = None
        self._counters = LinkCounters()
        self._state: RobotState | None = None
        self._received_wall = -np.inf
        self._good_streak = 0
        self._restart_candidates: list[RobotState] = []
        self._malformed_pending = False
        self._command_fault = False
        self._clock_lag_fault = False
        self._clock_lag = 0.0
        self._fault_log: collections.deque[FaultRecord] = collections.deque(maxlen=FAULT_LOG_SIZE)
        self._open_fault: FaultRecord | None = None
        self._last_error = ""
        self._last_fault = LinkFault.NO_STATE
        self._last_damping_wall = -np.inf
        self._last_diagram_wall: float | None = None
        self._thread_ran_wall = time.monotonic()
        self._command_seq = 0
        self._thread_cpu_s = 0.0

    @property
    def running(self) -> bool:
        return self._thread is not None

    @property
    def guard_damping_sent(self) -> int:
        """Damping commands the guard process sent, over every start so far (read when it
        stops: after ``close``)."""
        return self._guard_damping_sent

    @property
    def thread_cpu_s(self) -> float:
        """CPU time [s] the link's thread used, over every start so far (each run's
        share is read when its thread has stopped: after ``close``)."""
        return self._thread_cpu_s

    # -- life cycle -----------------------------------------------------------------------
    def start(self) -> RobotLink:
        if self._thread is not None:
            return self
        sys.setswitchinterval(min(sys.getswitchinterval(), GIL_SWITCH_INTERVAL))
        self._stop.clear()
        self._last_diagram_wall = None
        self._read_wall = None
        self._thread_ran_wall = time.monotonic()
        self._open_fault = None
        if self._keys is None:
            announce_clear_link("robot link", self.config)
        # The guard first: its start-up (a Python process, a few hundred ms) must not
        # happen with the state socket connected and nobody reading it (the states
        # would pile up past a read's worth: a flood fault at every start).
        if self._use_guard:
            self._start_guard()
        try:
            self._open_sockets()
        except BaseException:
            self._stop_guard()
            raise
        self._thread = threading.Thread(target=self._run, name="robot-link", daemon=True)
        self._thread.start()
        return self

    def _open_sockets(self) -> None:
        self._zmq = zmq.Context()
        self._state_socket = self._zmq.socket(zmq.SUB)
        self._state_socket.setsockopt(zmq.SUBSCRIBE, b"")
        self._state_socket.setsockopt(zmq.RCVHWM, 1000)
        # No ZMQ_MAXMSGSIZE here: on a connecting SUB (libzmq 4.3.5) one message over it
        # drops the connection for good (measured: no state again within 15 s), so a
        # single bad message would end the link. The decoder refuses one by its length
        # (protocol.max_message_size) before unpacking it.
        self._state_socket.setsockopt(zmq.LINGER, 0)
        self._command_socket = self._zmq.socket(zmq.PUB)
        self._command_socket.setsockopt(zmq.SNDHWM, 10)
        if self._keys is not None:
            # States only from the robot's key; commands only to it (CurveZMQ checks
            # the server's key), from the controller's (the robot's allow-list).
            for socket in (self._state_socket, self._command_socket):
                connect_securely(socket, self._keys.controller, self._keys.robot, "the controller")
        try:
            self._state_socket.connect(self.config.state_endpoint)
            self._command_socket.connect(self.config.command_endpoint)
        except zmq.ZMQError:
            self._zmq.destroy(linger=0)
            self._state_socket = self._command_socket = self._zmq = None
            raise

    def close(self) -> None:
        """Stops the thread, sends a last damping command and closes the sockets."""
        if self._thread is None:
            return
        self._stop.set()
        self._thread.join(timeout=1.0)
        with self._send_lock:
            self._send_damping_locked()
            self._stop_guard()  # under the lock: a command may not beat into a closed file
        with self._recv_lock:  # the diagram's thread may be draining it
            self._state_socket.close(linger=0)
            self._state_socket = None
        # Give the last damping command time to leave (linger 0 would discard it).
        self._command_socket.close(linger=CLOSE_LINGER_MS)
        self._zmq.term()
        self._thread = None

    def _start_guard(self) -> None:
        """Starts the guard process and waits until it has connected."""
        self._guard_dir = tempfile.mkdtemp(prefix="smartgait-guard-")
        path = str(Path(self._guard_dir) / "heartbeat")
        self._heartbeat = Heartbeat(path)
        keys = self._keys
        config = GuardConfig(
            heartbeat_path=path,
            command_endpoint=self.config.command_endpoint,
            num_joints=self._n,
            safe_damping=self._safe_damping,
            silence_timeout=self.config.controller_timeout,
            damping_period=self._control_period,
            real_time_rate=self._rate,
            parent_pid=os.getpid(),
            controller_key=keys.controller.path if keys else "",
            robot_key=keys.robot.path if keys else "",
        )
        self._guard = subprocess.Popen(
            [sys.executable, "-m", "smartgait.hardware.guard", config.to_json()]
        )
        deadline = time.monotonic() + START_TIMEOUT
        while self._heartbeat.values[READY] == 0.0:
            code = self._guard.poll()
            if code is not None or time.monotonic() > deadline:
                self._stop_guard()
                why = f"exited with code {code}" if code is not None else "did not start"
                raise LinkFailure(f"the link's guard process {why} (its stderr says why)")
            time.sleep(0.005)

    def _stop_guard(self) -> None:
        if self._guard is not None:
            self._heartbeat.values[STOP] = 1.0
            try:
                self._guard.wait(timeout=1.0)
            except subprocess.TimeoutExpired:
                self._guard.kill()
                self._guard.wait()
            self._guard = None
            self._guard_damping_sent += int(self._heartbeat.values[DAMPING_SENT])
        if self._heartbeat is not None:
            self._heartbeat.close()
            self._heartbeat = None
        if self._guard_dir is not None:
            shutil.rmtree(self._guard_dir, ignore_errors=True)
            self._guard_dir = None

    def __enter__(self) -> RobotLink:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.close()

    def wait_for_first_state(self, timeout: float | None = None) -> RobotState:
        """The first good state; ConnectionError if none arrives within ``timeout``
        (default ``connect_timeout``) wall seconds."""
        timeout = self.config.connect_timeout if timeout is None else timeout
        # Drained here too: the watchdog alone would read it only at its next wake-up,
        # WATCHDOG_PERIOD of the robot's clock later (long, on a slow robot clock).
        deadline = time.monotonic() + timeout
        while not self._first_state.is_set() and time.monotonic() < deadline:
            self._drain_states()
            self._first_state.wait(min(FIRST_STATE_POLL, max(deadline - time.monotonic(), 0)))
        if not self._first_state.is_set():
            with self._lock:
                detail = f"; last error: {self._last_error}" if self._last_error else ""
                malformed = self._counters.states_malformed
            raise ConnectionError(
                f"no robot state at {self.config.state_endpoint} within {timeout} s "
                f"({malformed} malformed messages{detail}): is the robot (or "
                "smartgait-bridge) running?"
            )
        with self._lock:
            return self._state

    # -- what the diagram calls ---------------------------------------------------------
    def snapshot(self, timed: bool = True) -> LinkSnapshot:
        """The link now, after draining the state stream. ``timed``: the diagram's read
        before a tick, from which the next command's response time counts (not the reads
        while it initializes). Raises LinkFailure once the link has failed."""
        if self._fatal:
            raise LinkFailure(self._fatal)
        self._drain_states()
        with self._lock:
            self._read_wall = time.monotonic() if timed else None
            age = self._age()
            return LinkSnapshot(
                state=self._state,
                fault=self._fault(),
                age=age,
                robot_time=self._robot_time(),
                counters=dataclasses.replace(self._counters),
                last_error=self._last_error,
            )

    def set_clock_lag(self, lag: float) -> None:
        """The receiver's measure of how far the diagram's clock is behind the robot's
        [s]; beyond ``max_clock_lag`` it is a fault (CLOCK_LAG)."""
        with self._lock:
            self._clock_lag = lag
            self._clock_lag_fault = lag > self.config.max_clock_lag

    def response_times(self) -> np.ndarray:
        """Robot-clock seconds from each read of the state by the diagram (snapshot) to
        the command it sent next (the newest RESPONSE_HISTORY); a tick whose response
        took longer than the control period counts in ``counters.deadline_misses``."""
        with self._lock:
            return np.array(self._responses)

    def fault_log(self) -> list[FaultRecord]:
        """Every fault's onset and every change of its code, oldest first (the newest
        FAULT_LOG_SIZE records); ``counters.fault_onsets`` counts the onsets (the records
        whose ``previous`` is OK or NO_STATE)."""
        with self._lock:
            return [dataclasses.replace(record) for record in self._fault_log]

    def send_command(self, tau: np.ndarray, state_seq: int, pd: np.ndarray | None = None) -> bool:
        """Sends a joint command made from the state ``state_seq``: the torque ``tau``,
        and the PD law ``pd`` for the drives if it has a gain (smartgait.joint_command;
        the protocol's ``pd`` mode). Damping goes instead if the command is not finite,
        a torque is beyond its joint's limit, a gain is negative or beyond MAX_KP /
        MAX_KD, or the link is at fault. True if the command went out. Raises
        LinkFailure, after a damping command, once the link has failed."""
        tau = np.asarray(tau, float)
        pd = np.zeros(PD_BLOCKS * self._n) if pd is None else np.asarray(pd, float)
        ok = self._command_ok(tau, pd)
        error = "" if ok else _command_error(tau, pd, self._limits, self._joint_names)
        bad = bool(error)
        if not bad:  # within the tolerance (a QP solver's): clipped, not refused
            tau = np.clip(tau, -self._limits, self._limits)
        self._drain_states()  # judged on the newest state, not the one the tick read
        with self._send_lock:
            with self._lock:
                self._last_diagram_wall = time.monotonic()
                self._log_response()
                if bad:
                    self._counters.commands_rejected += 1
                    self._last_error = error
                self._command_fault = bad
                fault = self._fault()
            if fault != LinkFault.OK:
                self._send_damping_locked()
                if fault == LinkFault.LINK_FAILED:
                    raise LinkFailure(self._fatal)
                return False
            self._send_locked(tau, state_seq, pd)
            with self._lock:
                self._counters.commands_sent += 1
        return True

    def _command_ok(self, tau: np.ndarray, pd: np.ndarray) -> bool:
        """The usual case in a few bulk checks (every command, every tick): the sizes
        right, every value finite (a finite sum), no torque beyond its tolerated bound,
        the gains in [0, MAX_KP] and [0, MAX_KD]. False sends the command to
        _command_error, which finds what is wrong (or, after a sum that overflowed,
        that nothing is)."""
        n = self._n
        if tau.shape != (n,) or pd.shape != (PD_BLOCKS * n,):
            return False
        if not math.isfinite(tau.sum() + pd.sum()):
            return False
        gains = pd[2 * n :]
        return bool(
            (np.abs(tau) <= self._tolerated).all()
            and gains.min() >= 0.0
            and (gains <= self._gain_max).all()
        )

    # -- internals (the _lock holder calls these) -------------------------------------------
    def _log_response(self) -> None:
        """The time from the diagram's last read to the command it sends now."""
        if self._read_wall is None:
            return
        response = (self._last_diagram_wall - self._read_wall) * self._rate
        self._read_wall = None  # one response per read
        self._responses.append(response)
        if response > self._control_period:
            self._counters.deadline_misses += 1

    def _age(self) -> float:
        return (time.monotonic() - self._received_wall) * self._rate

    def _robot_time(self) -> float:
        return self._state.stamp + self._age() if self._state is not None else float("nan")

    def _since_command(self) -> float:
        if self._last_diagram_wall is None:
            return float("nan")  # not started sending yet
        return (time.monotonic() - self._last_diagram_wall) * self._rate

    def _stalled(self) -> bool:
        return self._since_command() > self.config.controller_timeout

    def _fault(self) -> LinkFault:
        """Caller holds _lock. The fault now, its onsets and changes logged."""
        fault = self._verdict()
        if fault != self._last_fault:
            self._log_fault_change(fault)
        self._last_fault = fault
        return fault

    def _verdict(self) -> LinkFault:
        """Caller holds _lock. The fault now, without logging it."""
        if self._fatal:
            fault = LinkFault.LINK_FAILED
        elif self._state is None:
            fault = LinkFault.NO_STATE
        elif self._age() > self.config.state_timeout:
            fault = LinkFault.STALE_STATE
        elif self._malformed_pending:
            fault = LinkFault.MALFORMED_STATE
        elif self._stalled():
            fault = LinkFault.CONTROLLER_STALLED
        elif self._command_fault:
            fault = LinkFault.REJECTED_COMMAND
        elif self._clock_lag_fault:
            fault = LinkFault.CLOCK_LAG
        else:
            fault = LinkFault.OK
        return fault

    def _log_fault_change(self, fault: LinkFault) -> None:
        """Caller holds _lock. A fault's onset, a change of its code, or its end."""
        now = self._robot_time()
        if self._open_fault is not None and np.isfinite(now):
            self._open_fault.duration_s = max(now - self._open_fault.onset_s, 0.0)
        self._open_fault = None
        if self._last_fault == LinkFault.NO_STATE and fault == LinkFault.OK:
            return  # the first state: the link coming up is not a fault
        if fault == LinkFault.OK:
            return
        if self._last_fault in (LinkFault.OK, LinkFault.NO_STATE):
            self._counters.fault_onsets += 1  # an onset (not a change of code)
        record = FaultRecord(
            code=fault,
            onset_s=now,
            state_age_s=self._age(),
            since_command_s=self._since_command(),
            clock_lag_s=self._clock_lag,
            link_thread_gap_s=(time.monotonic() - self._thread_ran_wall) * self._rate,
            noticed_by="watchdog" if threading.current_thread() is self._thread else "diagram",
            previous=self._last_fault,
            detail=self._last_error,
        )
        self._fault_log.append(record)
        self._open_fault = record

    # -- the thread -----------------------------------------------------------------------
    def _run(self) -> None:
        try:
            period = self._watchdog_period_wall
            while not self._stop.wait(period):
                acting = self._watch()
                period = self._damping_period if acting else self._watchdog_period_wall
        except Exception as e:  # noqa: BLE001 - reported, and the link fails for good
            self._fail(
                f"the link's watchdog thread raised {type(e).__name__}: {e}",
                traceback.format_exc(),
            )
        finally:
            # This thread's own CPU time (the share of a core the link costs at its rate).
            self._thread_cpu_s += time.thread_time()

    def _fail(self, why: str, details: str = "") -> None:
        """The link fails for good: LINK_FAILED from now on, the reason on stderr and
        in the fault log, and a damping command at once."""
        with self._send_lock:
            with self._lock:
                if not self._fatal:
                    self._fatal = why
                    self._last_error = why
                    self._fault()
            print(f"robot link failed: {why}\n{details}", file=sys.stderr, flush=True)
            self._send_damping_locked()

    def _watch(self) -> bool:
        """The thread's own safe command: the state cannot be trusted (so neither can the
        diagram's torques, which are replaced by damping too), or the diagram is stuck.

        Every judgement follows a drain of the state socket: when this thread could not
        run for a while (the process held by a long call, or a busy machine), states wait
        in the socket, and the link is not stale for that. A stale verdict is checked
        once more after another drain, in case the thread was held between the two.
        True while it acts on a fault (then it wakes every control period)."""
        if self._guard is not None and not self._fatal:
            code = self._guard.poll()
            silent = time.monotonic() - self._heartbeat.values[GUARD_WALL]
            if code is not None:
                self._fail(f"the link's guard process exited with code {code}")
            elif silent > GUARD_SILENCE_LIMIT:
                self._fail(f"the link's guard process has not run for {silent:.2f} s")
        self._drain_states()
        with self._send_lock:
            with self._lock:
                stale = self._verdict() == LinkFault.STALE_STATE
            if stale:
                self._drain_states()
            with self._lock:
                fault = self._fault()
                self._thread_ran_wall = time.monotonic()
            if fault in WATCHDOG_FAULTS:
                if time.monotonic() - self._last_damping_wall >= self._damping_period:
                    self._send_damping_locked()
                return True
        return False

    def _drain_states(self) -> None:
        """Reads every state waiting in the socket (either thread; no lock held). A
        state's age counts from its read: from its arrival to the next drain, at most a
        control period while the diagram runs (WATCHDOG_PERIOD while it does not).
        Nothing to read before ``start`` and after ``close``."""
        with self._recv_lock:
            if self._state_socket is not None:
                self._drain_states_locked()

    def _drain_states_locked(self) -> None:
        for _ in range(MAX_MESSAGES_PER_READ):
            try:
                data = self._state_socket.recv(zmq.NOBLOCK)
            except zmq.Again:
                return
            now = time.monotonic()
            try:
                state = decode_state(data, self._n)
            except ProtocolError as e:
                with self._lock:
                    self._reject(f"malformed state: {e}")
                continue
            with self._lock:
                self._take_state(state, now)
            self._first_state.set()
        if self._state_socket.poll(0):
            # More than a read's worth waiting: a flood (or this process held for over
            # MAX_MESSAGES_PER_READ state periods). Not read on: the read's time stays
            # bounded, and the stream is not trusted until it has been healthy again.
            with self._lock:
                self._reject(f"more than {MAX_MESSAGES_PER_READ} states waiting at one read")

    def _take_state(self, state: RobotState, now: float) -> None:
        """Caller holds _lock. ``state`` continues the stream (taken), or it does not: a
        stale or forged message, or the first of a restarted robot's. One message never
        moves the stream on its own: it waits as a candidate, and a stream that
        continues it for RESTART_CONFIRMATIONS more messages is taken as the robot's
        new one (a restart, as a fault until it has proved itself); meanwhile the old
        stream goes on being taken."""
        previous = self._state
        if previous is not None and not _continues(previous, state):
            candidates = self._restart_candidates
            if candidates and _continues(candidates[-1], state):
                candidates.append(state)
            else:
                self._restart_candidates = [state]
                self._reject(
                    f"state seq {state.seq} (stamp {state.stamp:.6g}) does not continue "
                    f"seq {previous.seq} (stamp {previous.stamp:.6g})"
                )
                return
            if len(candidates) <= RESTART_CONFIRMATIONS:
                return
            self._counters.robot_restarts += 1
            self._reject(f"the robot restarted (seq {candidates[0].seq} after {previous.seq})")
            self._restart_candidates = []
            previous = None
        if previous is not None:
            self._counters.states_missed += state.seq - previous.seq - 1
        self._counters.states_received += 1
        self._state = state
        self._received_wall = now
        self._good_streak += 1
        if self._good_streak >= self.config.healthy_messages_to_clear:
            self._malformed_pending = False

    def _reject(self, why: str) -> None:
        """Caller holds _lock."""
        self._counters.states_malformed += 1
        self._malformed_pending = True
        self._good_streak = 0
        self._last_error = why

    def _send_damping_locked(self) -> None:
        self._send_locked(None, None, None)
        self._last_damping_wall = time.monotonic()
        with self._lock:
            self._counters.damping_sent += 1

    def _send_locked(self, tau: np.ndarray | None, state_seq: int | None, pd) -> None:
        """Caller holds _send_lock. ``tau`` None: the damping command. Stamps are on the
        robot's clock (extrapolated). Each command is a heartbeat for the guard."""
        with self._lock:
            if state_seq is None:
                state_seq = self._state.seq if self._state is not None else -1
            stamp = self._robot_time() if self._state is not None else 0.0
        self._command_seq += 1
        if tau is None:
            command = damping_command(
                self._command_seq, stamp, state_seq, self._n, self._safe_damping
            )
        else:
            zeros = np.zeros(self._n)
            q, qd, kp, kd = split_pd(pd, self._n)
            mode = PD if np.any(kp) or np.any(kd) else TORQUE
            command = JointCommand(
                seq=self._command_seq,
                stamp=float(stamp),
                mode=mode,
                state_seq=int(state_seq),
                tau_ff=tau,
                q=q if mode == PD else zeros,
                qd=qd if mode == PD else zeros,
                kp=kp if mode == PD else zeros,
                kd=kd if mode == PD else zeros,
            )
        self._command_socket.send(encode_command(command, self._n))
        if self._heartbeat is not None:
            self._heartbeat.beat(time.monotonic(), state_seq, stamp, tau is not None)


def _continues(previous: RobotState, state: RobotState) -> bool:
    """``state`` can follow ``previous`` in one stream: a later sequence number by at most
    MAX_SEQUENCE_GAP, and a stamp no earlier and later by at most MAX_STAMP_GAP (a clock
    of coarse resolution may repeat a stamp)."""
    return (
        0 < state.seq - previous.seq <= MAX_SEQUENCE_GAP
        and 0.0 <= state.stamp - previous.stamp <= MAX_STAMP_GAP
    )


WATCHDOG_FAULTS = (
    LinkFault.NO_STATE,
    LinkFault.LINK_FAILED,
    LinkFault.STALE_STATE,
    LinkFault.MALFORMED_STATE,
    LinkFault.CONTROLLER_STALLED,
)
"""Faults on which the link thread sends damping by itself (before the first state too:
the robot damped until the controller has something to act on)."""


def _command_error(tau: np.ndarray, pd: np.ndarray, limits: np.ndarray, names) -> str:
    """Why a command may not leave ("" if it may)."""
    n = limits.size
    if tau.shape != limits.shape:
        return f"rejected command: {tau.size} torques for {n} joints"
    if pd.shape != (PD_BLOCKS * n,):
        return f"rejected command: a PD command of {pd.size} values for {n} joints"
    bad = np.flatnonzero(~np.isfinite(tau))
    if bad.size:
        return f"rejected command: {names[bad[0]]} torque is {tau[bad[0]]}"
    over = np.flatnonzero(np.abs(tau) > limits * (1.0 + LIMIT_TOLERANCE))
    if over.size:
        j = over[0]
        return (
            f"rejected command: {names[j]} torque {tau[j]:.3f} N m is beyond its limit "
            f"{limits[j]} N m"
        )
    blocks = split_pd(pd, n)
    for block, label in zip(blocks, ("angle target", "speed target", "kp", "kd"), strict=True):
        bad = np.flatnonzero(~np.isfinite(block))
        if bad.size:
            return f"rejected command: {names[bad[0]]} {label} is {block[bad[0]]}"
    for gains, label, limit in ((blocks[2], "kp", MAX_KP), (blocks[3], "kd", MAX_KD)):
        bad = np.flatnonzero((gains < 0) | (gains > limit))
        if bad.size:
            return (
                f"rejected command: {names[bad[0]]} {label} = {gains[bad[0]]}: must be in "
                f"[0, {limit}]"
            )
    return ""
