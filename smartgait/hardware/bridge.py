"""smartgait-bridge: the simulated LittleStrong behind the robot link, in its own process.

It plays the robot's side of docs/hardware_protocol.md: the sim station steps in real time
(or at ``hardware.real_time_rate``), its measurements go out as state messages, and the
newest joint command is applied as the robot's drivers would (torque, joint PD or
damping, saturated at the peak torque). Faults can be injected into the state stream:
dropped messages, delay, a frozen stream, garbage and NaN messages. At the end it writes
the run's ground-truth metrics and what it saw of the link (loop latency, jitter,
commands by mode, the damping latency after a freeze).

    smartgait-bridge --scenario diagrams/scenarios/hardware_walk.yaml --metrics out/b.json
    smartgait-bridge --drop 0.05 --freeze-at 2.0 --freeze-duration 0.2 --duration 6

Like a real robot's drives, the bridge applies damping when no command came for
``hardware.robot_command_timeout``. Until the first command arrives the simulated robot
waits at its initial pose with its clock stopped (a real robot is at rest too), so the
controller's start-up does not count against the robot.
"""

from __future__ import annotations

import argparse
import collections
import dataclasses
import math
import signal
import sys
import time
from pathlib import Path

import msgpack
import numpy as np
import zmq
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, DiagramBuilder, LeafSystem

from smartgait.hardware.protocol import (
    DAMPING,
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
from smartgait.robot.description import RobotDescription
from smartgait.scenario import HardwareConfig, Scenario
from smartgait.station import MakeStation, StationPorts
from smartgait.visualization.replay import MeshcatReplay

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
    commands_rejected: int = 0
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
            for name, size in (
                ("joint_position_measured", n),
                ("joint_velocity_measured", n),
                ("joint_torque_measured", n),
                ("imu_orientation_measured", 4),
                ("imu_angular_velocity_measured", 3),
                ("imu_linear_acceleration_measured", 3),
            )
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
            kd = self._config.damping_gain if command is None or stale else command.kd
            tau = -kd * v
        elif command.mode == PD:
            tau = drive_torque(command.tau_ff, command.q, command.qd, command.kp, command.kd, q, v)
        else:
            tau = command.tau_ff
        output.SetFromVector(np.clip(tau, -self._limits, self._limits))

    # -- the link -------------------------------------------------------------------------
    def take_commands(self, robot_time: float, current):
        """The newest valid command off the socket (or ``current``), logged."""
        newest = current
        while True:
            try:
                data = self._command_socket.recv(zmq.NOBLOCK)
            except zmq.Again:
                return newest
            now = time.monotonic()
            try:
                command = decode_command(data, self._n)
            except ProtocolError:
                self.log.commands_rejected += 1
                continue
            log = self.log
            log.commands_by_mode[command.mode] += 1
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


def _percentiles(values, scale=1e3) -> dict:
    if not values:
        return {"count": 0, "median": None, "p99": None, "max": None}
    array = np.asarray(values) * scale
    return {
        "count": len(values),
        "median": float(np.median(array)),
        "p99": float(np.percentile(array, 99)),
        "max": float(array.max()),
    }


def link_metrics(log: LinkLog, config: HardwareConfig, control_period: float) -> dict:
    """The link figures (milliseconds, wall clock); jitter against ``control_period``
    (robot clock)."""
    period = control_period / config.real_time_rate
    jitter = [abs(dt - period) for dt in log.command_intervals]
    freeze = log.first_damping_after_freeze
    return {
        "real_time_rate": config.real_time_rate,
        "loop_latency_ms": _percentiles(log.latencies),
        "command_interval_ms": _percentiles(log.command_intervals),
        "command_jitter_ms": _percentiles(jitter),
        "commands_by_mode": dict(log.commands_by_mode),
        "commands_rejected": log.commands_rejected,
        "robot_side_damping_ticks": log.robot_side_damping_ticks,
        "states_sent": log.states_sent,
        "states_dropped": log.states_dropped,
        "garbage_sent": log.garbage_sent,
        "nan_sent": log.nan_sent,
        "freeze_started_s": log.freeze_started_robot,
        "damping_after_freeze_wall_ms": None if freeze is None else 1e3 * freeze[0],
        "damping_after_freeze_robot_ms": None if freeze is None else 1e3 * freeze[1],
    }


def run_bridge(
    scenario: Scenario,
    faults: FaultInjection,
    duration: float,
    window_start: float | None = None,
    wait_for_controller: bool = True,
    stop=None,
    replay_path: Path | None = None,
) -> dict:
    """Runs the simulated robot behind the link for ``duration`` robot-clock seconds (or
    until ``stop()`` is true) and returns its metrics over that time; it then stays up a
    little longer (``max_clock_lag + state_timeout``) for a controller that lags."""
    from pydrake.systems.analysis import Simulator

    from smartgait.metrics import RunLoggers, RunRecord, compute_metrics
    from smartgait.simulation import make_simulator

    config = scenario.hardware
    robot = RobotDescription.load(scenario.robot)
    ports = StationPorts(robot.name)
    context = zmq.Context()
    state_socket = context.socket(zmq.PUB)
    state_socket.setsockopt(zmq.SNDHWM, 100)
    state_socket.setsockopt(zmq.LINGER, 0)
    state_socket.bind(config.state_endpoint)
    command_socket = context.socket(zmq.SUB)
    command_socket.setsockopt(zmq.SUBSCRIBE, b"")
    command_socket.setsockopt(zmq.LINGER, 0)
    command_socket.bind(config.command_endpoint)
    try:
        builder = DiagramBuilder()
        replay = MeshcatReplay() if replay_path else None
        station = builder.AddNamedSystem(
            "station", MakeStation(scenario, meshcat=replay.meshcat if replay else None)
        )
        bridge = builder.AddSystem(
            RobotSideBridge(robot, config, faults, state_socket, command_socket)
        )
        for name, port in bridge._inputs.items():
            builder.Connect(station.GetOutputPort(getattr(ports, name)), port)
        builder.Connect(
            bridge.get_output_port(), station.GetInputPort(ports.joint_torque_commanded)
        )
        loggers = RunLoggers.add(builder, station, ports, 0.002)
        diagram = builder.Build()
        simulator: Simulator = make_simulator(diagram, scenario)
        root = simulator.get_mutable_context()
        bridge_context = bridge.GetMyMutableContextFromRoot(root)
        wall_start = time.perf_counter()
        simulator.set_target_realtime_rate(config.real_time_rate)
        if replay:
            replay.start()
        # Initialized before the wait, so the robot's clock starts the moment the first
        # command arrives (the controller measures its lag from then).
        simulator.Initialize()
        if wait_for_controller:
            # The robot waits at rest, its clock stopped, publishing its state.
            while (stop is None or not stop()) and time.perf_counter() - wall_start < 600:
                first = bridge.take_commands(0.0, (None, -math.inf))
                if first[0] is not None:
                    bridge_context.get_mutable_abstract_state(
                        bridge.command_state_index()
                    ).set_value(first)
                    break
                bridge.publish_state(bridge_context)
                time.sleep(1.0 / STATE_RATE)
        simulator.ResetStatistics()
        wall_start = time.perf_counter()
        step = 0.05

        def advance_to(end):
            while root.get_time() < end - 1e-9 and (stop is None or not stop()):
                simulator.AdvanceTo(min(root.get_time() + step, end))

        advance_to(duration)
        wall = time.perf_counter() - wall_start
        # A real robot does not vanish when a controller's run ends: stay up for as long
        # as a controller within its limits may lag behind (max_clock_lag) plus
        # state_timeout, so its last ticks still see a live robot. Not in the metrics.
        advance_to(duration + config.max_clock_lag + config.state_timeout)
        if replay:
            replay.write(replay_path)
    finally:
        state_socket.close()
        command_socket.close()
        context.term()
    record = RunRecord.from_loggers(loggers, diagram, root).until(duration)
    plant = station.GetSubsystemByName("plant")
    start = window_start if window_start is not None else 0.0
    start = min(start, max(float(record.time[-1]) - 0.002, 0.0))
    metrics = compute_metrics(robot, plant, record, window_start=start, wall_time_s=wall)
    metrics["link"] = link_metrics(bridge.log, config, 1.0 / scenario.controller.rate)
    metrics["faults"] = dataclasses.asdict(faults)
    return metrics


def bridge_command(
    metrics: Path, scenario_text: str, scenario_file: Path | None = None, *args: str
) -> list[str]:
    """The command line that starts smartgait-bridge with this interpreter, writing its
    metrics to ``metrics`` (for tests and benchmarks that run it beside a controller)."""
    command = [sys.executable, "-m", "smartgait.hardware.bridge", "--scenario-text", scenario_text]
    if scenario_file is not None:
        command += ["--scenario", str(scenario_file)]
    return [*command, "--metrics", str(metrics), *args]


def _times(text: str) -> tuple[float, ...]:
    return tuple(float(v) for v in text.split(",") if v.strip())


def make_parser() -> argparse.ArgumentParser:
    from smartgait.cli import make_argument_parser

    parser = make_argument_parser(__doc__.splitlines()[0], None)
    parser.add_argument("--duration", type=float, help="robot-clock seconds (default: scenario)")
    parser.add_argument(
        "--window-start", type=float, help="metrics from this robot time on [s] (default 0)"
    )
    parser.add_argument(
        "--real-time-rate", type=float, help="robot clock / wall clock (default: scenario)"
    )
    parser.add_argument("--drop", type=float, default=0.0, help="share of states dropped")
    parser.add_argument("--delay", type=float, default=0.0, help="added state delay [s]")
    parser.add_argument("--freeze-at", type=float, default=math.inf, help="freeze time [s]")
    parser.add_argument("--freeze-duration", type=float, default=0.0, help="[s]")
    parser.add_argument("--garbage-at", type=_times, default=(), help="times, comma separated")
    parser.add_argument("--nan-at", type=_times, default=(), help="times, comma separated")
    parser.add_argument("--seed", type=int, default=0, help="seed of the drops")
    parser.add_argument(
        "--no-wait",
        action="store_true",
        help="start the robot's clock at once instead of at the first command",
    )
    return parser


def main(argv: list[str] | None = None) -> int:
    from smartgait.cli import scenario_from_args, write_outputs

    args = make_parser().parse_args(argv)
    scenario = scenario_from_args(args)
    if args.real_time_rate is not None:
        scenario.hardware.real_time_rate = args.real_time_rate
    try:
        faults = FaultInjection(
            drop_fraction=args.drop,
            delay=args.delay,
            freeze_at=args.freeze_at,
            freeze_duration=args.freeze_duration,
            garbage_at=args.garbage_at,
            nan_at=args.nan_at,
            seed=args.seed,
        )
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    stopping = []
    signal.signal(signal.SIGTERM, lambda *_: stopping.append(True))
    print(
        f"bridge: robot state on {scenario.hardware.state_endpoint}, commands on "
        f"{scenario.hardware.command_endpoint}, clock at {scenario.hardware.real_time_rate}x "
        "real time",
        flush=True,
    )
    try:
        metrics = run_bridge(
            scenario,
            faults,
            args.duration or scenario.duration,
            window_start=args.window_start,
            wait_for_controller=not args.no_wait,
            stop=lambda: bool(stopping),
            replay_path=args.replay,
        )
    except KeyboardInterrupt:
        return 130
    link = metrics["link"]
    latency = link["loop_latency_ms"]
    print(
        f"bridge: {metrics['sim_time_s']:.2f} s of robot time; fell: {metrics['fell']}; "
        f"loop latency median {latency['median']} ms, p99 {latency['p99']} ms; commands "
        f"{link['commands_by_mode']}",
        flush=True,
    )
    write_outputs(args, metrics)
    return 0


if __name__ == "__main__":
    sys.exit(main())


__all__ = ["FaultInjection", "RobotSideBridge", "bridge_command", "run_bridge"]
