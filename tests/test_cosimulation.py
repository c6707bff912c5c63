"""The co-simulation (smartgait.runs.cosimulation): the robot in a child process, the
controller in this one, a control tick apart, in lockstep; and its transport
(smartgait.runs.lockstep): the child's failure or death is an error here, never a hang."""

import multiprocessing
import os
import signal
import threading
import time
from multiprocessing import shared_memory
from pathlib import Path

import numpy as np
import pytest
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import LogVectorOutput

from smartgait.control.controller import MakeController
from smartgait.messages import StationPorts, WbcStatus
from smartgait.metrics import RunLoggers, RunRecord
from smartgait.robot.description import RobotDescription
from smartgait.runs import run_walk
from smartgait.runs.assembly import CONTROLLER_LOGS, LOG_PERIOD
from smartgait.runs.cosimulation import measurement_sizes
from smartgait.runs.execution import make_simulator, read_logs
from smartgait.runs.lockstep import (
    STARTUP_TIMEOUT,
    CosimulationError,
    LockstepChannel,
    LockstepProcess,
    round_trip_time,
)
from smartgait.scenario import ScenarioError, load_scenario
from smartgait.station import MakeStation
from smartgait.station.hardware_station import READ_AHEAD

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


# -- the co-simulated walk --------------------------------------------------------------
WALK = "duration: 3.0\ninitial_pose: {joint_noise: 0.01}\nrandom_seed: 7"
"""A short walk (walking from 1.3 s, metrics from 2.3 s), from a seeded noisy pose."""


def _scenario(text=""):
    """The walk of WALK, with ``text``'s fields in place of its own (one mapping holds a
    key once)."""
    fields = {line.split(":")[0] for line in text.splitlines() if line.strip()}
    kept = [line for line in WALK.splitlines() if line.split(":")[0] not in fields]
    return load_scenario(filename=SCENARIOS / "walk_forward.yaml", text="\n".join([*kept, text]))


@pytest.fixture(scope="module")
def parallel_walk():
    return run_walk(_scenario(), parallel=True)


def _same_logs(record, logs, other_record, other_logs):
    """Two runs' ground truth and controller logs are equal to the last bit, but for the
    WBC's wall-clock solve time."""
    for field in ("time", "state", "torque", "foot_forces"):
        np.testing.assert_array_equal(getattr(record, field), getattr(other_record, field))
    assert logs.keys() == other_logs.keys()
    for name, (times, samples) in logs.items():
        other_times, other = other_logs[name]
        np.testing.assert_array_equal(times, other_times)
        if name == "wbc_status":  # but solve_time_s, wall time
            keep = [i for i, f in enumerate(WbcStatus.get_fields()) if f != "solve_time_s"]
            samples, other = samples[:, keep], other[:, keep]
        np.testing.assert_array_equal(samples, other, err_msg=name)


def test_the_co_simulated_walk_walks(parallel_walk):
    m = parallel_walk.metrics
    assert not m["fell"]
    assert m["safety"]["final_mode"] == "WALKING"
    assert m["wbc"]["failed_solves"] == 0
    assert abs(m["mean_velocity_mps"][0] - 0.3) < 0.15 * 0.3  # the brief's 15 %
    assert abs(m["mean_velocity_mps"][1]) < 0.03
    # Every tick of each side accounted for.
    assert m["cosimulation"]["ticks"] == 1500
    assert len(parallel_walk.record.time) == len(parallel_walk.logs["command"][0]) == 1501


def test_the_same_co_simulation_twice_gives_the_same_logs(parallel_walk):
    again = run_walk(_scenario(), parallel=True)
    _same_logs(parallel_walk.record, parallel_walk.logs, again.record, again.logs)


class _HeldFromReadAhead(LeafSystem):
    """Its vector inputs as outputs, held from READ_AHEAD of a period before each tick
    (and, with ``at_initialization``, from the initialization on)."""

    def __init__(self, sizes: dict, period: float, at_initialization: bool):
        super().__init__()
        self.inputs = [self.DeclareVectorInputPort(name, size) for name, size in sizes.items()]
        self.groups = [self.DeclareDiscreteState(size) for size in sizes.values()]
        for name, group in zip(sizes, self.groups, strict=True):
            self.DeclareStateOutputPort(name, group)
        self.DeclarePeriodicUnrestrictedUpdateEvent(
            period,
            (1.0 - READ_AHEAD) * period,
            lambda c, s: self._take(c, s.get_mutable_discrete_state()),
        )
        if at_initialization:
            self.DeclareInitializationDiscreteUpdateEvent(self._take)

    def _take(self, context, discrete_state):
        for port, group in zip(self.inputs, self.groups, strict=True):
            discrete_state.get_mutable_vector(group).SetFromVector(port.Eval(context))


def _held_one_process_walk(scenario):
    """The walk in one diagram, the station's outputs and the controller's commands each
    held from READ_AHEAD before a tick: what the co-simulation promises to be."""
    robot = RobotDescription.load(scenario.robot)
    ports = StationPorts(robot.name)
    period = 1.0 / scenario.controller.rate
    builder = DiagramBuilder()
    station = builder.AddNamedSystem("station", MakeStation(scenario))
    controller = builder.AddNamedSystem("controller", MakeController(robot, scenario))
    sizes = {getattr(ports, q): size for q, size in measurement_sizes(robot.num_joints).items()}
    measured = builder.AddSystem(_HeldFromReadAhead(sizes, period, False))
    commands = {ports.joint_torque_commanded: 18, ports.joint_pd_commanded: 72}
    commanded = builder.AddSystem(_HeldFromReadAhead(commands, period, True))
    for name in sizes:
        builder.Connect(station.GetOutputPort(name), measured.GetInputPort(name))
    for i in range(controller.num_input_ports()):
        name = controller.get_input_port(i).get_name()
        builder.Connect(measured.GetOutputPort(name), controller.GetInputPort(name))
    for name in commands:
        builder.Connect(controller.GetOutputPort(name), commanded.GetInputPort(name))
        builder.Connect(commanded.GetOutputPort(name), station.GetInputPort(name))
    loggers = {
        name: LogVectorOutput(controller.GetOutputPort(name), builder, LOG_PERIOD)
        for name in CONTROLLER_LOGS
    }
    ground_truth = RunLoggers.add(builder, station, ports, LOG_PERIOD)
    diagram = builder.Build()
    simulator = make_simulator(diagram, scenario)
    root = simulator.get_mutable_context()
    # The robot's state at t = 0 as the robot process sends it, after its station's
    # initialization (the sensors take their first sample), before the controller's
    # initialization reads it.
    station.ExecuteInitializationEvents(station.GetMyMutableContextFromRoot(root))
    held = measured.GetMyMutableContextFromRoot(root)
    for name, group in zip(sizes, measured.groups, strict=True):
        value = station.GetOutputPort(name).Eval(station.GetMyContextFromRoot(root))
        held.get_mutable_discrete_state(group).SetFromVector(value)
    simulator.Initialize()
    simulator.AdvanceTo(scenario.duration)
    record = RunRecord.from_loggers(ground_truth, diagram, root)
    return record, read_logs(loggers, root)


def test_the_co_simulation_is_the_one_process_walk_held_a_tick(parallel_walk):
    """Each command drives the robot over the tick after the state it answers, from the
    controller's first command on; the seed's initial pose, to the last bit."""
    record, logs = _held_one_process_walk(_scenario())
    _same_logs(parallel_walk.record, parallel_walk.logs, record, logs)


def test_a_duration_of_part_ticks_is_refused():
    with pytest.raises(ScenarioError, match=r"duration = 1.001 s: .* control period 0.002 s"):
        run_walk(_scenario("duration: 1.001"), parallel=True)


def test_a_robot_process_killed_mid_walk_is_an_error_here_not_a_hang():
    def kill_the_robot():
        while not multiprocessing.active_children():
            time.sleep(0.01)
        time.sleep(4.0)  # its start-up (~2 s), then well into the walk
        for child in multiprocessing.active_children():
            os.kill(child.pid, signal.SIGKILL)

    threading.Thread(target=kill_the_robot, daemon=True).start()
    start = time.perf_counter()
    with pytest.raises(CosimulationError, match=r"the robot process ended \(killed by SIGKILL\)"):
        run_walk(_scenario("duration: 60.0"), parallel=True)
    assert time.perf_counter() - start < 20.0  # 60 s of walking would take a minute
    assert _no_children_left()


def test_the_robot_process_failing_reports_its_traceback_here():
    # A plant the robot's process cannot build (unvalidated: validation would refuse it,
    # and this process builds no plant from it).
    text = WALK + "\nplant_config: {discrete_contact_approximation: bogus}"
    bad = load_scenario(filename=SCENARIOS / "walk_forward.yaml", text=text, validate=False)
    with pytest.raises(CosimulationError, match=r"the robot process failed[\s\S]*bogus"):
        run_walk(bad, parallel=True)
    assert _no_children_left()
