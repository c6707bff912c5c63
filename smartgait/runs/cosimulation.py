"""The co-simulated walk: the simulated robot in a child process, the walking controller
in this one, running in parallel on two cores, pipelined by one control tick.

In one diagram the physics and the controller take turns, so a tick costs the sum of
the two. Here the child steps the station over [t_k, t_k+1) with the command computed
at t_k-1 while this process computes the command of t_k from the state at t_k, as the
real robot runs (the link delivers a command about a tick after the state it answers:
smartgait.station.hardware_station). The two exchange exactly one state and one command
per control tick, in lockstep (smartgait.runs.lockstep): no clock is involved, so a run
gives the same logs on any machine, at any load. Per tick k = 0 .. N (N = duration /
control period)::

    robot (child process)                     controller (this process)
    ---------------------                     -------------------------
    advance the station to t_k (k > 0)        at t_k - READ_AHEAD of a period:
    send s_k, its measured outputs at t_k       send c_k-1, wait for s_k
    wait for c_k-1; apply it                  tick k: c_k from s_k
    log the ground truth at t_k

``c_-1`` is the controller's command after its initialization, before its first tick:
what the in-process diagram applies first. ``s_0`` is in this process's context before
its simulator initializes (the controller's initialization reads it).

The result is, to the last bit, the one-process diagram with the station's outputs and
the controller's commands each held from READ_AHEAD before a tick (tests/
test_cosimulation.py builds it). It is not the in-process walk's: there the plant's step
at t_k (an update that, with the default ``use_sampled_output_ports``, runs before the
controller's discrete updates) comes first, so the estimator and the WBC compute from
the state one plant step after t_k and their command drives the plant from that step
on; here every controller system reads the state at t_k and its command drives the plant
from t_k+1: up to one control tick more latency, about what the robot link adds.

This process holds the controller diagram of an in-process walk
(assembly.add_walking_controller), with a CosimulatedStation for the station: the same
ports, so the controller cannot tell. The child holds the sim station (MakeStation)
with its ground-truth loggers, from the scenario's seed and initial pose (make_simulator),
and the Meshcat replay when one is asked for; it writes the replay and sends its logs
back at the end, for the walk's metrics (smartgait.runs.walk).
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

import numpy as np
from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import DiagramBuilder, LeafSystem

from smartgait.control.static_support import make_control_plant
from smartgait.joint_command import PD_BLOCKS, no_pd
from smartgait.messages import MEASURED_QUANTITIES, STATION_STATUS_FIELDS, StationPorts
from smartgait.metrics import RunLoggers, RunRecord
from smartgait.robot.description import RobotDescription
from smartgait.runs.assembly import LOG_PERIOD, RunDiagram, add_walking_controller
from smartgait.runs.execution import make_simulator, read_logs, run
from smartgait.runs.lockstep import (
    STARTUP_TIMEOUT,
    TICK_TIMEOUT,
    LockstepChannel,
    LockstepProcess,
)
from smartgait.scenario import Scenario, ScenarioError
from smartgait.station import MakeStation
from smartgait.station.hardware_station import READ_AHEAD
from smartgait.visualization.replay import MeshcatReplay

MEASUREMENTS = (*MEASURED_QUANTITIES, "station_fault", "station_status")
"""The station outputs a state carries (StationPorts attributes), in its order: every
output of a station but the sim-only ground truth, which stays with the robot's loggers."""


def measurement_sizes(num_joints: int) -> dict[str, int]:
    """Length of each of MEASUREMENTS in a state."""
    n = num_joints
    sizes = (n, n, n, 4, 3, 3, 1, len(STATION_STATUS_FIELDS))
    return dict(zip(MEASUREMENTS, sizes, strict=True))


def _slices(num_joints: int) -> list[slice]:
    bounds = np.cumsum([0, *measurement_sizes(num_joints).values()])
    return [slice(int(a), int(b)) for a, b in zip(bounds[:-1], bounds[1:], strict=True)]


def state_size(num_joints: int) -> int:
    """A state: MEASUREMENTS, one after the other."""
    return sum(measurement_sizes(num_joints).values())


def command_size(num_joints: int) -> int:
    """A command: the joint torques, then the drives' PD law (PD_BLOCKS x n)."""
    return (1 + PD_BLOCKS) * num_joints


class CosimulatedStation(LeafSystem):
    """The simulated robot in another process, behind the station's ports, in lockstep.

    ::

                                    +--------------------+
        joint_pd_commanded -------->|                    |--> joint_position_measured
          (optional)                |                    |--> joint_velocity_measured
                                    |                    |--> joint_torque_measured
        joint_torque_commanded ---->| CosimulatedStation |--> imu_orientation_measured
                                    |  (lockstep channel |--> imu_angular_velocity_measured
                                    |   to the robot's   |--> imu_linear_acceleration_measured
                                    |   process)         |--> station_fault
                                    |                    |--> station_status
                                    +--------------------+

    Every name is prefixed with ``{robot}.``, as in MakeStation (StationPorts): the ports
    of every station (StationPorts.robot_ports(), as the HardwareStation's); the sim-only
    ground truth is logged in the robot's process.

    READ_AHEAD of a period before each control tick, one unrestricted update sends the
    command the controller computed at the last tick, then waits for the robot's state
    at this tick (the send first: the robot steps on while this process waits). The
    state is held in discrete state, one group per output port, which the outputs are:
    no Python call when the controller reads them. An initialization publish event
    (after the controller's own initialization) sends the command for the robot's first
    tick. The state at t = 0 must be in the context before the simulator initializes
    (receive_first_state). With the PD input unconnected the commands are torques alone.
    """

    def __init__(self, channel: LockstepChannel, robot: RobotDescription, period: float):
        super().__init__()
        self.set_name("station")
        ports = StationPorts(robot.name)
        n = robot.num_joints
        self._channel = channel
        self._period = period
        self._no_pd = no_pd(n)
        self._torque = self.DeclareVectorInputPort(ports.joint_torque_commanded, n)
        self._pd = self.DeclareVectorInputPort(ports.joint_pd_commanded, PD_BLOCKS * n)
        self._slices = _slices(n)
        self._groups = []
        for quantity, size in measurement_sizes(n).items():
            group = self.DeclareDiscreteState(size)
            self.DeclareStateOutputPort(getattr(ports, quantity), group)
            self._groups.append(group)
        self._command = np.empty(command_size(n))
        self._n = n
        self.DeclareInitializationPublishEvent(self._send_first_command)
        self.DeclarePeriodicUnrestrictedUpdateEvent(
            period, (1.0 - READ_AHEAD) * period, self._exchange
        )

    def receive_first_state(self, context) -> None:
        """Waits for the robot's state at t = 0 (the robot process's start-up) and puts it
        in ``context`` (this system's), after make_simulator set the context up and
        before the simulator initializes."""
        self._hold(context.get_mutable_discrete_state(), self._channel.receive(0, STARTUP_TIMEOUT))

    def _hold(self, discrete_state, state: np.ndarray) -> None:
        for group, part in zip(self._groups, self._slices, strict=True):
            discrete_state.set_value(group, state[part])

    def _send(self, context, tick: int) -> None:
        n = self._n
        self._command[:n] = self._torque.Eval(context)
        self._command[n:] = self._pd.Eval(context) if self._pd.HasValue(context) else self._no_pd
        self._channel.send(tick, self._command)

    def _send_first_command(self, context) -> None:
        self._send(context, -1)

    def _exchange(self, context, state) -> None:
        tick = round(context.get_time() / self._period)  # the tick READ_AHEAD from now
        self._send(context, tick - 1)
        self._hold(state.get_mutable_discrete_state(), self._channel.receive(tick, TICK_TIMEOUT))


@dataclasses.dataclass
class CosimulationTiming:
    """Where each process's wall time went, per control tick [s] (tick 0's waits, which
    hold the other side's start-up, left out)."""

    controller_wait: np.ndarray
    """This process's wait for each state (its controller ticks in between)."""
    robot_tick: np.ndarray
    """The robot process's whole tick: advance, measure, exchange, log (its wall time
    per tick, as the controller side's is its wait plus its own work)."""
    robot_step: np.ndarray
    """The robot process's advance of the station over each tick."""
    robot_wait: np.ndarray
    """The robot process's wait for each command."""

    def summary(self) -> dict:
        """Median, p99 and total [ms] of each, as a JSON-ready dict."""

        def figures(seconds):
            ms = 1e3 * np.asarray(seconds)
            return {
                "median_ms": float(np.median(ms)),
                "p99_ms": float(np.percentile(ms, 99)),
                "total_ms": float(np.sum(ms)),
            }

        return {
            "ticks": len(self.robot_step),
            "controller_wait": figures(self.controller_wait),
            "robot_tick": figures(self.robot_tick),
            "robot_step": figures(self.robot_step),
            "robot_wait": figures(self.robot_wait),
        }


@dataclasses.dataclass
class Cosimulation:
    """A co-simulated run, read out."""

    built: RunDiagram
    """This process's diagram (controller and CosimulatedStation)."""
    record: RunRecord
    """The robot process's ground truth."""
    logs: dict
    """name -> (times, samples) of the controller's logged outputs."""
    wall_time_s: float
    """This process's simulation, initialization to the last tick."""
    plant: MultibodyPlant
    """A plant of the robot for the metrics' kinematics (the robot's own is in the
    other process)."""
    timing: CosimulationTiming


@dataclasses.dataclass
class _RobotResult:
    record: RunRecord
    tick_times: np.ndarray
    step_times: np.ndarray
    wait_times: np.ndarray


TIME_TOLERANCE = 1e-9
"""Times closer than this [s] are one instant (a tick and a log sample)."""


def log_times(duration: float):
    """The times the controller's loggers sample at in a run of ``duration``: every
    LOG_PERIOD, computed as Drake computes a periodic event's time, up to the end."""
    j = 0
    while j * LOG_PERIOD <= duration:
        yield j * LOG_PERIOD
        j += 1


def control_ticks(scenario: Scenario) -> int:
    """The run's number of control ticks; the duration must hold a whole number."""
    period = 1.0 / scenario.controller.rate
    ticks = round(scenario.duration / period)
    if abs(ticks * period - scenario.duration) > 1e-9:
        raise ScenarioError(
            f"duration = {scenario.duration} s: a co-simulation runs whole control ticks, "
            f"so it must be a multiple of the control period {period} s"
        )
    return ticks


def cosimulate_walk(scenario: Scenario, replay_path: Path | None = None) -> Cosimulation:
    """The walk of ``scenario``, co-simulated (see the module's docstring); the replay,
    if asked for, is written by the robot process."""
    ticks = control_ticks(scenario)
    robot = RobotDescription.load(scenario.robot)
    period = 1.0 / scenario.controller.rate
    n = robot.num_joints
    # The scenario crosses as YAML: Drake's config structs inside it do not pickle.
    args = (yaml_dump_typed(scenario), str(replay_path) if replay_path else None, ticks)
    with LockstepProcess(
        _simulate_robot, args, state_size(n), command_size(n), period, "smartgait-robot"
    ) as channel:
        # Built while the robot process starts up and builds its station.
        builder = DiagramBuilder()
        station = builder.AddNamedSystem("station", CosimulatedStation(channel, robot, period))
        controller, loggers = add_walking_controller(builder, station, robot, scenario)
        diagram = builder.Build()
        diagram.set_name("cosimulated_walk")
        built = RunDiagram(diagram, station, controller, robot, loggers, None, False)
        simulator = make_simulator(diagram, scenario)
        station.receive_first_state(
            station.GetMyMutableContextFromRoot(simulator.get_mutable_context())
        )
        simulator, wall = run(built, scenario, simulator=simulator)
        result: _RobotResult = channel.receive_result()
        controller_wait = np.asarray(channel.wait_times[1:])
    logs = read_logs(loggers, simulator.get_context())
    timing = CosimulationTiming(
        controller_wait, result.tick_times, result.step_times, result.wait_times
    )
    return Cosimulation(built, result.record, logs, wall, make_control_plant(robot), timing)


def _simulate_robot(
    channel: LockstepChannel, scenario_yaml: str, replay_path: str | None, ticks: int
) -> None:
    """The robot process: the sim station stepped tick by tick against the commands."""
    scenario = yaml_load_typed(schema=Scenario, data=scenario_yaml)
    robot = RobotDescription.load(scenario.robot)
    ports = StationPorts(robot.name)
    n = robot.num_joints
    replay = MeshcatReplay() if replay_path else None
    builder = DiagramBuilder()
    station = builder.AddNamedSystem(
        "station", MakeStation(scenario, meshcat=replay.meshcat if replay else None)
    )
    # Sampled when this loop says: at a tick, once the tick's command is in (periodic
    # loggers would sample before it, with the torque of the last tick's command).
    ground_truth = RunLoggers.add(builder, station, ports, LOG_PERIOD, forced=True)
    diagram = builder.Build()
    simulator = make_simulator(diagram, scenario)
    root = simulator.get_mutable_context()
    context = station.GetMyMutableContextFromRoot(root)
    # Until the first command: no torque, no PD law (what a visualizer's initialization
    # publish sees).
    torque = station.GetInputPort(ports.joint_torque_commanded).FixValue(context, np.zeros(n))
    pd = station.GetInputPort(ports.joint_pd_commanded).FixValue(context, no_pd(n))
    outputs = [station.GetOutputPort(getattr(ports, quantity)) for quantity in MEASUREMENTS]
    slices = _slices(n)
    state = np.empty(state_size(n))
    period = 1.0 / scenario.controller.rate
    samples = list(log_times(scenario.duration))
    sample = 0  # the next of them
    starts, step_times = np.zeros(ticks + 2), np.zeros(ticks)
    if replay:
        replay.start()
    simulator.Initialize()
    for tick in range(ticks + 1):
        t = min(tick * period, scenario.duration)
        start = starts[tick] = time.perf_counter()
        # Samples between the last tick and this one: under the last tick's command.
        while sample < len(samples) and samples[sample] < t - TIME_TOLERANCE:
            simulator.AdvanceTo(samples[sample])
            ground_truth.record(root)
            sample += 1
        if tick:
            # The plant's update at t is not done here (update events at the end of an
            # advance are the next advance's first), so the command set below drives it.
            simulator.AdvanceTo(t)
            step_times[tick - 1] = time.perf_counter() - start
        for port, part in zip(outputs, slices, strict=True):
            state[part] = port.Eval(context)
        channel.send(tick, state)
        command = channel.receive(tick - 1, STARTUP_TIMEOUT if tick == 0 else TICK_TIMEOUT)
        torque.GetMutableData().get_mutable_value().SetFromVector(command[:n])
        pd.GetMutableData().get_mutable_value().SetFromVector(command[n:])
        if sample < len(samples) and abs(samples[sample] - t) <= TIME_TOLERANCE:
            ground_truth.record(root)  # with the torque the drives apply from this tick on
            sample += 1
    starts[-1] = time.perf_counter()
    if replay:
        replay.write(replay_path)
    record = RunRecord.from_loggers(ground_truth, diagram, root)
    # Tick 0 (the loop's first pass: s_0 out, c_-1 in) waited for this process's build.
    tick_times, wait_times = np.diff(starts[1:]), np.asarray(channel.wait_times[1:])
    channel.send_result(_RobotResult(record, tick_times, step_times, wait_times))
