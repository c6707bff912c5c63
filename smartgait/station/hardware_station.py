"""The hardware station: the real robot behind the sim station's ports, over ZeroMQ.

``MakeStation(scenario, hardware=True)`` returns a HardwareStation. The controller sees
the same port names as in simulation (the sim-only ground truth aside); inside, a
RobotStateReceiver reads the RobotLink's newest state and a JointCommandSender sends the
torques. The link's thread watches the state's age and sends damping on a fault, by
itself (smartgait.hardware.link).
"""

from __future__ import annotations

import contextlib
import gc
import time

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import Diagram, DiagramBuilder

from smartgait.hardware.link import LinkFault, LinkSnapshot, RobotLink
from smartgait.joint_command import PD_BLOCKS
from smartgait.messages import (
    MEASURED_QUANTITIES,
    STATION_STATUS_FIELDS,
    StationPorts,
    measured_sizes,
)
from smartgait.robot.description import RobotDescription
from smartgait.scenario import Scenario
from smartgait.timing import TimedLeafSystem

READ_AHEAD = 0.05
"""The receiver reads the link this share of a control period before each tick."""
SEND_AFTER = 0.01
"""The sender sends this share of a control period after each tick: a publish event at
the tick itself runs before the tick's updates (Drake publishes at the end of the step
that reaches a time, before the updates at it) and would send the previous tick's
command, a whole period late; this soon after it, the simulator is still catching up
with the tick's own compute time and sends at once."""


class RobotStateReceiver(TimedLeafSystem):
    """The robot's newest state from the link, as the station's measured outputs.

    Every ``period``, READ_AHEAD of a period before each control tick (after the
    simulator's wait for the wall clock), an unrestricted update takes the link's newest
    state into the context, so every controller update at the tick uses a state a tenth
    of a millisecond old. ``prime`` (before the run) and initialization read the link the
    same way, waiting for the first state up to ``connect_timeout`` (ConnectionError
    after). The same update measures how far the diagram's clock is behind its
    real-time schedule (the wall clock times ``real_time_rate``, from the best it has
    been): a controller more than ``max_clock_lag`` behind is a fault (CLOCK_LAG).

    Each output is a discrete state group the update writes: Drake copies it out without
    calling back into Python (an output computed in Python per read cost about as much
    per tick as the update itself).

    ::

                               +--------------------+--> joint_position_measured (n)
                               |                    |--> joint_velocity_measured (n)
                               |                    |--> joint_torque_measured (n)
        (link: robot state) -->| RobotStateReceiver |--> imu_orientation_measured (4)
                               |                    |--> imu_angular_velocity_measured (3)
                               |                    |--> imu_linear_acceleration_measured (3)
                               |                    |--> station_fault (1)
                               |                    |--> station_status
                               +--------------------+--> state_seq (1)
    """

    def __init__(self, link: RobotLink, num_joints: int, period: float):
        super().__init__()
        self.set_name("state_receiver")
        self._link = link
        # (the least lag of the diagram's clock behind its real-time schedule seen,).
        self._clock = self.DeclareAbstractState(AbstractValue.Make((np.inf,)))
        self._rate = link.config.real_time_rate
        # Read just before each control tick, not at it: updates at the same time all see
        # the state from before any of them, so a read at the tick would reach the
        # controller's own updates a tick late.
        self.DeclarePeriodicUnrestrictedUpdateEvent(
            period, (1.0 - READ_AHEAD) * period, self._update
        )
        self.DeclareInitializationUnrestrictedUpdateEvent(self._initialize)
        n = num_joints
        self._outputs = {}
        for name, size in (
            *measured_sizes(n).items(),
            ("station_fault", 1),
            ("state_seq", 1),
            ("station_status", len(STATION_STATUS_FIELDS)),
        ):
            self._outputs[name] = self.DeclareDiscreteState(size)
            self.DeclareStateOutputPort(name, self._outputs[name])

    def _read_link(self, timed: bool) -> LinkSnapshot:
        snapshot = self._link.snapshot(timed)
        if snapshot.state is None:
            self._link.wait_for_first_state()
            snapshot = self._link.snapshot(timed)
        return snapshot

    def _read(self, context, pacing: bool):
        """(the least schedule lag, each output's value) from the link's newest state;
        ``pacing``: the simulator is pacing the diagram (the periodic reads), so the lag
        is measured."""
        snapshot = self._read_link(timed=pacing)
        robot = snapshot.state
        # The least lag seen, from the first paced read on (a new run starts afresh).
        least_behind, lag = np.inf, 0.0
        if pacing:
            (least_behind,) = context.get_abstract_state(self._clock).get_value()
            # How far the diagram is behind its real-time schedule (wall clock x rate),
            # from the best it has been. Not against the robot's stamps: a state that
            # arrives late (a network hiccup, a simulated robot catching up after a
            # stall) would lower the best forever, and every tick after would read the
            # delay as the controller's lag. Not from before the pacing starts either:
            # the initialization's own time is no lag.
            behind = time.monotonic() * self._rate - context.get_time()
            least_behind = min(least_behind, behind)
            lag = behind - least_behind
            self._link.set_clock_lag(lag)
        values = (
            robot.q,
            robot.v,
            robot.tau,
            robot.imu_orientation,
            robot.imu_angular_velocity,
            robot.imu_linear_acceleration,
            (float(snapshot.fault),),
            (float(robot.seq),),
            (snapshot.age, *snapshot.counters.as_list(), lag),
        )
        return (least_behind,), zip(self._outputs.values(), values, strict=True)

    def _update(self, context, state) -> None:
        self._write(context, state, pacing=True)

    def _initialize(self, context, state) -> None:
        self._write(context, state, pacing=False)

    def _write(self, context, state, pacing: bool) -> None:
        clock, outputs = self._read(context, pacing)
        state.get_mutable_abstract_state(self._clock).set_value(clock)
        for index, value in outputs:
            state.get_mutable_discrete_state(index).set_value(value)

    def prime(self, context) -> None:
        """Writes the link's newest state (waiting for the first) into this system's
        ``context``, so that whatever reads the outputs as the run initializes (the
        stand-up's and the scheduler's initialization events, which run in the same
        batch as this system's own) sees the robot, not zeros. run_realtime calls it."""
        clock, outputs = self._read(context, pacing=False)
        context.SetAbstractState(self._clock, clock)
        for index, value in outputs:
            context.SetDiscreteState(index, value)


class JointCommandSender(TimedLeafSystem):
    """Sends the commanded torques, and the PD law for the drives when one is commanded
    (the protocol's ``pd`` mode), to the robot every ``period`` (a publish event
    SEND_AFTER of a period after each tick, once the tick's updates have made them),
    with the sequence number of the state they were computed from.

    The link refuses a NaN or out-of-limit command, and any command while it is at
    fault, and sends the damping command instead.

    ::

                                      +--------------------+
        joint_torque_commanded (n) -->| JointCommandSender |--> (link: joint command)
        joint_pd_commanded (4n) ----->|                    |
        state_seq (1) --------------->|                    |
                                      +--------------------+

    ``joint_pd_commanded`` is optional (unconnected: torque commands).
    """

    def __init__(self, link: RobotLink, num_joints: int, period: float):
        super().__init__()
        self.set_name("command_sender")
        self._link = link
        self._torque = self.DeclareVectorInputPort("joint_torque_commanded", num_joints)
        self._pd = self.DeclareVectorInputPort("joint_pd_commanded", PD_BLOCKS * num_joints)
        self._state_seq = self.DeclareVectorInputPort("state_seq", 1)
        self.DeclarePeriodicPublishEvent(period, SEND_AFTER * period, self._send)

    def _send(self, context) -> None:
        pd = self._pd.Eval(context) if self._pd.HasValue(context) else None
        self._link.send_command(
            self._torque.Eval(context), int(self._state_seq.Eval(context)[0]), pd
        )


class HardwareStation(Diagram):
    """The real robot (or smartgait-bridge) behind the station's ports.

    ::

                                    +-----------------+
        joint_pd_commanded -------->|                 |--> joint_position_measured
          (optional)                |                 |--> joint_velocity_measured
                                    |                 |--> joint_torque_measured
        joint_torque_commanded ---->| HardwareStation |--> imu_orientation_measured
                                    |  (ZeroMQ link)  |--> imu_angular_velocity_measured
                                    |                 |--> imu_linear_acceleration_measured
                                    |                 |--> station_fault
                                    |                 |--> station_status
                                    +-----------------+

    Every name is prefixed with ``{robot}.``, as in MakeStation (StationPorts).

    A context manager: ``with MakeStation(scenario, hardware=True) as station:`` opens the
    link (sockets, the watchdog thread and the guard process) and closes it after,
    sending a last damping command. Run it with ``run_realtime`` so the diagram keeps the
    robot's clock.
    """

    def __init__(self, scenario: Scenario):
        super().__init__()
        robot = RobotDescription.load(scenario.robot)
        self.robot = robot
        self.config = scenario.hardware
        self.diagram_cpu_s = 0.0
        """CPU time [s] the diagram's thread used over the last run_realtime."""
        period = 1.0 / scenario.controller.rate
        n = robot.num_joints
        self.link = RobotLink(
            scenario.hardware,
            n,
            robot.effort_limits,
            period,
            robot.joint_names,
            safe_damping=robot.params.safe_damping,
        )
        ports = StationPorts(robot.name)
        builder = DiagramBuilder()
        receiver = builder.AddSystem(RobotStateReceiver(self.link, n, period))
        sender = builder.AddSystem(JointCommandSender(self.link, n, period))
        builder.ExportInput(
            sender.GetInputPort("joint_torque_commanded"), ports.joint_torque_commanded
        )
        builder.ExportInput(sender.GetInputPort("joint_pd_commanded"), ports.joint_pd_commanded)
        builder.Connect(receiver.GetOutputPort("state_seq"), sender.GetInputPort("state_seq"))
        for quantity in (*MEASURED_QUANTITIES, "station_fault", "station_status"):
            builder.ExportOutput(receiver.GetOutputPort(quantity), getattr(ports, quantity))
        builder.BuildInto(self)
        self.set_name("station")

    def __enter__(self) -> HardwareStation:
        self.link.start()
        return self

    def __exit__(self, *exc) -> None:
        self.link.close()


def run_realtime(simulator: Simulator, station: HardwareStation, duration: float) -> float:
    """Runs a diagram holding ``station`` on the robot's clock for ``duration`` seconds
    and returns the wall time. Opens the station's link if it is not open (and then
    closes it at the end, with its last damping command). The first state is awaited
    before the clock starts, so the wait is not time the diagram must catch up on."""
    # Python's cyclic collector walks every object it tracks: with the plants, libraries
    # and contexts built, a full collection holds the interpreter for tens to hundreds of
    # milliseconds, during which neither of the link's readers can read a state. Collect
    # and freeze what exists now (never collected again) before the link opens (when it
    # is not open yet: run_realtime opens it), so no state stream is running, and
    # collections during the run only see the run's own garbage.
    gc.collect()
    gc.freeze()
    with contextlib.ExitStack() as stack:
        stack.callback(gc.unfreeze)
        if not station.link.running:
            stack.enter_context(station)
        station.link.wait_for_first_state()
        receiver = station.GetSubsystemByName("state_receiver")
        receiver.prime(receiver.GetMyMutableContextFromRoot(simulator.get_mutable_context()))
        simulator.set_target_realtime_rate(station.config.real_time_rate)
        start = time.perf_counter()
        simulator.Initialize()
        simulator.ResetStatistics()  # the pacing starts now, not before the connection
        cpu = time.thread_time()
        simulator.AdvanceTo(duration)
        station.diagram_cpu_s = time.thread_time() - cpu
        return time.perf_counter() - start


__all__ = ["HardwareStation", "JointCommandSender", "LinkFault", "RobotStateReceiver"]
