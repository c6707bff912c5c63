"""The robot's side of the link around a sim station: the system smartgait-bridge runs.

It plays the robot's end of docs/hardware_protocol.md: the station's measurements go out
as state messages, and the newest joint command is applied as the robot's drivers would
(torque, joint PD or damping, saturated at the peak torque). Faults can be injected into
the state stream: dropped messages, delay, a frozen stream, garbage and NaN messages.
``smartgait.runs.bridge`` runs it (its command line is ``smartgait-bridge``).
"""

from __future__ import annotations

import collections
import dataclasses
import math
import time

import msgpack
import numpy as np
import zmq
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem

from smartgait.hardware.protocol import (
    DAMPING,
    MAX_MESSAGES_PER_READ,
    MODES,
    PD,
    PROTOCOL_VERSION,
    STATE,
    ProtocolError,
    RobotState,
    decode_command,
    encode_state,
)
from smartgait.joint_command import drive_torque
from smartgait.messages import measured_sizes
from smartgait.robot.description import RobotDescription
from smartgait.scenario import HardwareConfig

STATE_RATE = 500.0
"""State messages per robot-clock second (the EtherCAT master's publish rate)."""
COMMAND_POLL_RATE = 500.0
"""The robot side takes new commands this often, per robot second. A real drive cycle is
1 kHz; 1000 here cut the loop latency by about half a millisecond, but in Python the
simulated robot then no longer kept 1x on a 2-core machine beside a controller."""
LATENCY_HISTORY = 4096
"""Send times kept for matching commands to the state they answer."""
GARBAGE = b"\xc1 not a message"


@dataclasses.dataclass
class FaultInjection:
    """Faults the bridge injects into its state stream (times on the robot's clock)."""

    drop_fraction: float = 0.0
    """Share of state messages not sent, drawn per message from ``seed``."""
    delay: float = 0.0
    """Every state message leaves this much later [s]."""
    freeze_at: float = math.inf
    """The state stream stops here [s]..."""
    freeze_duration: float = 0.0
    """...for this long [s] (the physics and the command input go on)."""
    garbage_at: tuple[float, ...] = ()
    """A malformed (non-MessagePack) message goes out instead of a state at these times."""
    nan_at: tuple[float, ...] = ()
    """A state with a NaN joint angle goes out instead of the state at these times."""
    seed: int = 0

    def __post_init__(self):
        if not 0.0 <= self.drop_fraction < 1.0:
            raise ValueError(f"drop fraction {self.drop_fraction}: must be in [0, 1)")
        for name in ("delay", "freeze_duration"):
            if not getattr(self, name) >= 0.0:
                raise ValueError(f"{name.replace('_', ' ')} {getattr(self, name)}: must be >= 0")


@dataclasses.dataclass
class LinkLog:
    """What the robot side saw of the link, for the metrics."""

    latencies: list = dataclasses.field(default_factory=list)
    """Wall seconds from a state's send to the arrival of the first command answering it."""
    command_intervals: list = dataclasses.field(default_factory=list)
    """Wall seconds between consecutive torque or PD commands (the controller's rhythm)."""
    commands_by_mode: dict = dataclasses.field(default_factory=lambda: dict.fromkeys(MODES, 0))
    """Every command taken, by mode (the damping before the first torque or PD command
    among them)."""
    damping_before_control: int = 0
    """Damping commands before the first torque or PD command (the link damps the robot
    until the controller runs)."""
    commands_rejected: int = 0
    nonfinite_torques: int = 0
    """Drive updates whose torque came out non-finite (damping applied instead)."""
    robot_side_damping_ticks: int = 0
    states_sent: int = 0
    states_dropped: int = 0
    garbage_sent: int = 0
    nan_sent: int = 0
    freeze_started_wall: float | None = None
    freeze_started_robot: float | None = None
    first_damping_after_freeze: tuple[float, float] | None = None
    """(wall, robot-clock) seconds from the freeze to the first damping command."""
    last_command_wall: float | None = None


class RobotSideBridge(LeafSystem):
    """The robot's side of the link around a sim station.

    Every command-poll period (COMMAND_POLL_RATE) take the newest valid command off the
    command socket; every state period (2 ms) send the station's measurements as a state
    message (faults injected as configured). The torque output applies the newest
    command per its mode against the current joint readings, at the plant's rate, and
    damping when the command is older than the robot's command timeout (or none came
    yet).

    ::

                                             +-----------------+
        joint_position_measured (n) -------->|                 |
        joint_velocity_measured (n) -------->|                 |
        joint_torque_measured (n) ---------->| RobotSideBridge |--> joint_torque_commanded (n)
        imu_orientation_measured (4) ------->|   (ZeroMQ)      |
        imu_angular_velocity_measured (3) -->|                 |
        imu_linear_acceleration_measured (3)>|                 |
                                             +-----------------+
    """

    def __init__(
        self,
        robot: RobotDescription,
        config: HardwareConfig,
        faults: FaultInjection,
        state_socket,
        command_socket,
    ):
        super().__init__()
        self.set_name("robot_side_bridge")
        n = robot.num_joints
        self._n = n
        self._config = config
        self._safe_damping = robot.params.safe_damping
        self._faults = faults
        self._limits = robot.effort_limits
        self._state_socket = state_socket
        self._command_socket = command_socket
        self._rng = np.random.default_rng(faults.seed)
        self._pending = collections.deque()  # (send at robot time, bytes, seq)
        self._sent_wall = collections.OrderedDict()  # seq -> wall send time
        self._answered = set()
        self._seq = 0
        self._garbage_due = sorted(faults.garbage_at)
        self._nan_due = sorted(faults.nan_at)
        self.log = LinkLog()
        self._inputs = {
            name: self.DeclareVectorInputPort(name, size)
            for name, size in measured_sizes(n).items()
        }
        # (the newest valid command or None, the robot time it arrived).
        self._command = self.DeclareAbstractState(AbstractValue.Make((None, -math.inf)))
        # The drivers read the joints, not the torque they apply (that would be a loop).
        self.DeclareVectorOutputPort(
            "joint_torque_commanded",
            BasicVector(n),
            self._apply,
            prerequisites_of_calc={
                self.time_ticket(),
                self.all_state_ticket(),
                self.input_port_ticket(self._inputs["joint_position_measured"].get_index()),
                self.input_port_ticket(self._inputs["joint_velocity_measured"].get_index()),
            },
        )
        self._ticks_per_state = round(COMMAND_POLL_RATE / STATE_RATE)
        self._tick = 0
        self.DeclarePeriodicUnrestrictedUpdateEvent(1.0 / COMMAND_POLL_RATE, 0.0, self._exchange)

    # -- the drivers ----------------------------------------------------------------------
    def _apply(self, context, output) -> None:
        command, received = context.get_abstract_state(self._command).get_value()
        q = self._inputs["joint_position_measured"].Eval(context)
        v = self._inputs["joint_velocity_measured"].Eval(context)
        stale = context.get_time() - received > self._config.robot_command_timeout
        if command is None or stale or command.mode == DAMPING:
            kd = self._safe_damping if command is None or stale else command.kd
            tau = -kd * v
        elif command.mode == PD:
            tau = drive_torque(command.tau_ff, command.q, command.qd, command.kp, command.kd, q, v)
        else:
            tau = command.tau_ff
        if not np.isfinite(tau).all():
            # The drives re-check what their own PD law made (np.clip keeps a NaN):
            # damping instead, counted.
            self.log.nonfinite_torques += 1
            tau = -self._safe_damping * v
        output.SetFromVector(np.clip(tau, -self._limits, self._limits))

    # -- the link -------------------------------------------------------------------------
    def take_commands(self, robot_time: float, current):
        """The newest valid command of at most MAX_MESSAGES_PER_READ waiting on the socket
        (or ``current``), logged; a flood's rest waits for the next ticks."""
        newest = current
        for _ in range(MAX_MESSAGES_PER_READ):
            try:
                data = self._command_socket.recv(zmq.NOBLOCK)
            except zmq.Again:
                break
            now = time.monotonic()
            try:
                command = decode_command(data, self._n)
            except ProtocolError:
                self.log.commands_rejected += 1
                continue
            log = self.log
            log.commands_by_mode[command.mode] += 1
            if command.mode == DAMPING and log.last_command_wall is None:
                log.damping_before_control += 1
            if command.mode != DAMPING:  # the controller's own rhythm (not the watchdog's)
                if log.last_command_wall is not None:
                    log.command_intervals.append(now - log.last_command_wall)
                log.last_command_wall = now
            sent = self._sent_wall.get(command.state_seq)
            if sent is not None and command.state_seq not in self._answered:
                self._answered.add(command.state_seq)
                log.latencies.append(now - sent)
            if (
                command.mode == DAMPING
                and log.freeze_started_wall is not None
                and log.first_damping_after_freeze is None
            ):
                log.first_damping_after_freeze = (
                    now - log.freeze_started_wall,
                    robot_time - log.freeze_started_robot,
                )
            newest = (command, robot_time)
        return newest

    def publish_state(self, context) -> None:
        t = context.get_time()
        faults = self._faults
        frozen = faults.freeze_at <= t < faults.freeze_at + faults.freeze_duration
        if frozen and self.log.freeze_started_wall is None:
            self.log.freeze_started_wall = time.monotonic()
            self.log.freeze_started_robot = t
        self._seq += 1
        if frozen:
            pass
        elif self._garbage_due and t >= self._garbage_due[0]:
            self._garbage_due.pop(0)
            self._pending.append((t + faults.delay, GARBAGE, None))
            self.log.garbage_sent += 1
        elif self._nan_due and t >= self._nan_due[0]:
            self._nan_due.pop(0)
            self._pending.append((t + faults.delay, self._nan_state(context), None))
            self.log.nan_sent += 1
        elif faults.drop_fraction and self._rng.random() < faults.drop_fraction:
            self.log.states_dropped += 1
        else:
            data = encode_state(self._state(context), self._n)
            self._pending.append((t + faults.delay, data, self._seq))
        while self._pending and self._pending[0][0] <= t + 1e-9:
            _, data, seq = self._pending.popleft()
            self._state_socket.send(data)
            if seq is not None:
                self.log.states_sent += 1
                self._sent_wall[seq] = time.monotonic()
                if len(self._sent_wall) > LATENCY_HISTORY:
                    old, _ = self._sent_wall.popitem(last=False)
                    self._answered.discard(old)

    def _exchange(self, context, state) -> None:
        t = context.get_time()
        current = context.get_abstract_state(self._command).get_value()
        newest = self.take_commands(t, current)
        command, received = newest
        if command is None or t - received > self._config.robot_command_timeout:
            self.log.robot_side_damping_ticks += 1
        state.get_mutable_abstract_state(self._command).set_value(newest)
        if self._tick % self._ticks_per_state == 0:
            self.publish_state(context)
        self._tick += 1

    def _state(self, context) -> RobotState:
        read = {name: port.Eval(context) for name, port in self._inputs.items()}
        return RobotState(
            seq=self._seq,
            stamp=context.get_time(),
            q=read["joint_position_measured"],
            v=read["joint_velocity_measured"],
            tau=read["joint_torque_measured"],
            imu_orientation=read["imu_orientation_measured"],
            imu_angular_velocity=read["imu_angular_velocity_measured"],
            imu_linear_acceleration=read["imu_linear_acceleration_measured"],
        )

    def _nan_state(self, context) -> bytes:
        # The encoder refuses NaN, as a real driver's should not: build the map by hand.
        state = self._state(context)
        q = state.q.tolist()
        q[0] = float("nan")
        return msgpack.packb(
            {
                "version": PROTOCOL_VERSION,
                "type": STATE,
                "seq": self._seq,
                "stamp": state.stamp,
                "q": q,
                "v": state.v.tolist(),
                "tau": state.tau.tolist(),
                "imu": {
                    "orientation": state.imu_orientation.tolist(),
                    "angular_velocity": state.imu_angular_velocity.tolist(),
                    "linear_acceleration": state.imu_linear_acceleration.tolist(),
                },
            }
        )

    def command_state_index(self):
        return self._command
