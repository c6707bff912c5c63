"""The walking job: stand up, then walk the scenario's velocity command.

``MakeController`` builds the controller Diagram (it sees only station ports);
``build_walk_diagram`` wires it to a station with loggers; ``run_walk`` simulates and
computes the metrics. ``diagrams/walk.py`` is the command line.
"""

from __future__ import annotations

import contextlib
import dataclasses
from pathlib import Path

import numpy as np
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput

from smartgait.control.body_planner import BodyTrajectoryPlanner
from smartgait.control.commands import VelocityCommandSource
from smartgait.control.safety import SafetySupervisor
from smartgait.control.standup import StandUpController
from smartgait.control.standup_plan import planned_standup_duration
from smartgait.control.torque_switch import TorqueSwitch
from smartgait.control.wbc import WholeBodyController
from smartgait.cycle.period_duty_schedule import PeriodDutySchedule
from smartgait.cycle.table import PeriodDutyTable
from smartgait.estimation.state_estimator import StateEstimator
from smartgait.gait.rhythm_vector import RhythmToVector
from smartgait.gait.scheduler import GaitScheduler
from smartgait.gait.swing_planner import OPTIMIZED, SwingPlanner
from smartgait.hardware.remote_command import RemoteCommandReceiver
from smartgait.metrics import RunLoggers, RunRecord, compute_metrics
from smartgait.robot.description import RobotDescription
from smartgait.scenario import Scenario
from smartgait.simulation import make_simulator, simulate
from smartgait.station import MakeStation, StationPorts
from smartgait.swing.library import SwingLibrary
from smartgait.visualization.replay import MeshcatReplay

HANDOVER_DELAY = 0.1
"""The walking controller takes the joints this long after the stand-up ends [s]..."""
WALK_DELAY = 0.5
"""...and starts walking this long after the stand-up ends [s]."""
LOG_PERIOD = 0.002


@dataclasses.dataclass(frozen=True)
class WalkTiming:
    """When the phases of a walk begin (simulation time, s)."""

    standup_end: float
    handover: float
    walk_start: float

    @staticmethod
    def for_scenario(robot: RobotDescription, scenario: Scenario) -> WalkTiming:
        end = planned_standup_duration(robot, scenario.initial_pose.kind)
        return WalkTiming(end, end + HANDOVER_DELAY, end + WALK_DELAY)


def MakeController(robot: RobotDescription, scenario: Scenario, timing: WalkTiming) -> Diagram:
    """The controller Diagram, with the station's port names.

    ::

                 +--------------------------- controller ---------------------------+
                 | command_source --> body_planner -----------------------+          |
                 |        +----> period_duty_schedule (table) or fixed    |          |
                 |        |                  | T, duty                    v          |
      joint_* -->| state_estimator --> gait_scheduler --> swing_planner --> WBC ---+  |
      imu_*   -->|        ^                  |  rhythm     (swing library)        |  |
                 |        +------------------+                                     v  |
                 | standup_controller -------------------------------> torque_switch |
                 |                                                          |        |
      fault  --->| safety_supervisor <--------------------------------------+        |--> torque
                 +-------------------------------------------------------------------+

    The safety supervisor has the last word on the torques; it gates the command source
    (``enable``), the scheduler (``stand``), the WBC (``active``), restarts the stand-up and
    resets the estimator (whose ``resets`` re-anchor the body planner and scheduler).

    Exported: inputs ``{robot}.joint_position_measured``, ``joint_velocity_measured``,
    ``imu_orientation_measured``, ``imu_angular_velocity_measured``,
    ``imu_linear_acceleration_measured``, ``station_fault``; outputs
    ``{robot}.joint_torque_commanded``, ``command``, ``command_fresh``,
    ``body_state_estimate``, ``rhythm``, ``rhythm_vector``, ``wbc_status``,
    ``library_fallback``, ``standup_status``, ``safety_status``.
    """
    ports = StationPorts(robot.name)
    period = 1.0 / scenario.controller.rate
    gait = scenario.gait
    builder = DiagramBuilder()
    if scenario.command.kind == "remote":
        command = builder.AddSystem(
            RemoteCommandReceiver(scenario.command, scenario.hardware, timing.walk_start, period)
        )
    else:
        command = builder.AddSystem(
            VelocityCommandSource(
                scenario.command, timing.walk_start, scenario.duration, period, scenario.random_seed
            )
        )
    estimator = builder.AddSystem(StateEstimator(robot, period))
    offsets = dict(gait.offsets) or robot.params.gaits[gait.pattern]
    scheduler = builder.AddSystem(GaitScheduler(robot, offsets, period, timing.walk_start))
    library = None
    if gait.swing_trajectory == OPTIMIZED or gait.period_duty == "table":
        library = SwingLibrary.load(robot, gait.swing_library or None)
    swing = builder.AddSystem(
        SwingPlanner(robot.leg_names, gait.swing_trajectory, gait.step_height, library)
    )
    body_planner = builder.AddSystem(
        BodyTrajectoryPlanner(
            robot.params.standing.body_height, scenario.controller.max_position_error, period
        )
    )
    wbc = builder.AddSystem(
        WholeBodyController(robot, scenario.controller, scenario.terrain.friction)
    )
    standup = builder.AddSystem(StandUpController(robot))
    switch = builder.AddSystem(TorqueSwitch(robot.num_joints, timing.handover))
    safety = builder.AddSystem(
        SafetySupervisor(
            robot.effort_limits, period, scenario.safety, scenario.hardware.damping_gain
        )
    )
    if gait.period_duty == "table":
        table = PeriodDutyTable.load(robot, gait.period_duty_table or None, library)
        period_duty = builder.AddSystem(PeriodDutySchedule(robot, table))
        builder.Connect(command.GetOutputPort("command"), period_duty.GetInputPort("command"))
        builder.Connect(command.GetOutputPort("target"), period_duty.GetInputPort("target"))
        period_duty_port = period_duty.GetOutputPort("period_duty")
    else:
        period_duty = builder.AddNamedSystem(
            "period_duty", ConstantVectorSource(np.array([gait.period, gait.duty]))
        )
        period_duty_port = period_duty.get_output_port()
    n_legs = len(robot.leg_names)
    no_lifts = builder.AddNamedSystem("no_lift_requests", ConstantVectorSource(np.zeros(n_legs)))
    rhythm_vector = builder.AddSystem(RhythmToVector(robot.leg_names))

    def export_input(name, *destinations):
        port = builder.ExportInput(destinations[0], name)
        for destination in destinations[1:]:
            builder.ConnectInput(port, destination)

    export_input(
        ports.joint_position_measured,
        estimator.GetInputPort("joint_position"),
        scheduler.GetInputPort("joint_position"),
        wbc.GetInputPort("joint_position"),
        standup.GetInputPort("joint_position_measured"),
    )
    export_input(
        ports.joint_velocity_measured,
        estimator.GetInputPort("joint_velocity"),
        wbc.GetInputPort("joint_velocity"),
        standup.GetInputPort("joint_velocity_measured"),
        safety.GetInputPort("joint_velocity"),
    )
    export_input(ports.station_fault, safety.GetInputPort("station_fault"))
    export_input(ports.imu_orientation_measured, estimator.GetInputPort("imu_orientation"))
    export_input(
        ports.imu_angular_velocity_measured,
        estimator.GetInputPort("imu_angular_velocity"),
        safety.GetInputPort("imu_angular_velocity"),
    )
    export_input(ports.imu_linear_acceleration_measured, estimator.GetInputPort("imu_acceleration"))

    body_state = estimator.GetOutputPort("body_state")
    rhythm = scheduler.GetOutputPort("rhythm")
    for system in (scheduler, body_planner, wbc):
        builder.Connect(body_state, system.GetInputPort("body_state"))
    for system in (estimator, swing, wbc, rhythm_vector):
        builder.Connect(rhythm, system.GetInputPort("rhythm"))
    builder.Connect(command.GetOutputPort("command"), scheduler.GetInputPort("command"))
    builder.Connect(command.GetOutputPort("command"), body_planner.GetInputPort("command"))
    builder.Connect(period_duty_port, scheduler.GetInputPort("period_duty"))
    builder.Connect(no_lifts.get_output_port(), scheduler.GetInputPort("lift_request"))
    builder.Connect(no_lifts.get_output_port(), scheduler.GetInputPort("swing_time"))
    builder.Connect(body_planner.get_output_port(), wbc.GetInputPort("body_reference"))
    builder.Connect(swing.GetOutputPort("foot_reference"), wbc.GetInputPort("foot_reference"))
    builder.Connect(
        standup.GetOutputPort("joint_torque_commanded"), switch.GetInputPort("startup_torque")
    )
    builder.Connect(
        wbc.GetOutputPort("joint_torque_commanded"), switch.GetInputPort("walking_torque")
    )
    builder.Connect(switch.get_output_port(), safety.GetInputPort("torque"))
    builder.Connect(
        standup.GetOutputPort("joint_torque_commanded"), safety.GetInputPort("standup_torque")
    )
    builder.Connect(standup.GetOutputPort("status"), safety.GetInputPort("standup_status"))
    builder.Connect(command.GetOutputPort("command_fresh"), safety.GetInputPort("command_fresh"))
    builder.Connect(safety.GetOutputPort("walk_enable"), command.GetInputPort("enable"))
    builder.Connect(safety.GetOutputPort("stand"), scheduler.GetInputPort("stand"))
    builder.Connect(safety.GetOutputPort("wbc_active"), wbc.GetInputPort("active"))
    builder.Connect(safety.GetOutputPort("walking_reset"), estimator.GetInputPort("reset"))
    resets = estimator.GetOutputPort("resets")
    builder.Connect(resets, body_planner.GetInputPort("reset"))
    builder.Connect(resets, scheduler.GetInputPort("reset"))
    builder.Connect(safety.GetOutputPort("standup_restart"), standup.GetInputPort("restart"))
    builder.ExportOutput(
        safety.GetOutputPort("joint_torque_commanded"), ports.joint_torque_commanded
    )
    builder.ExportOutput(safety.GetOutputPort("safety_status"), "safety_status")
    builder.ExportOutput(command.GetOutputPort("command_fresh"), "command_fresh")
    builder.ExportOutput(command.GetOutputPort("command"), "command")
    builder.ExportOutput(body_state, "body_state_estimate")
    builder.ExportOutput(rhythm, "rhythm")
    builder.ExportOutput(rhythm_vector.get_output_port(), "rhythm_vector")
    builder.ExportOutput(wbc.GetOutputPort("status"), "wbc_status")
    builder.ExportOutput(swing.GetOutputPort("library_fallback"), "library_fallback")
    builder.ExportOutput(standup.GetOutputPort("status"), "standup_status")
    diagram = builder.Build()
    diagram.set_name("controller")
    return diagram


def connect_controller(builder: DiagramBuilder, station, controller, ports: StationPorts):
    """Every controller input from the station output of the same name, and the torque
    command back: the same wiring for the sim and the hardware station."""
    for i in range(controller.num_input_ports()):
        name = controller.get_input_port(i).get_name()
        builder.Connect(station.GetOutputPort(name), controller.GetInputPort(name))
    builder.Connect(
        controller.GetOutputPort(ports.joint_torque_commanded),
        station.GetInputPort(ports.joint_torque_commanded),
    )


@dataclasses.dataclass
class WalkLoggers:
    run: RunLoggers
    command: object
    estimate: object
    rhythm: object
    wbc_status: object
    library_fallback: object
    safety_status: object


def _station_and_controller(scenario: Scenario, station: Diagram):
    """A builder holding ``station`` and the scenario's controller, wired port by port."""
    robot = RobotDescription.load(scenario.robot)
    timing = WalkTiming.for_scenario(robot, scenario)
    ports = StationPorts(robot.name)
    builder = DiagramBuilder()
    station = builder.AddNamedSystem("station", station)
    controller = builder.AddNamedSystem("controller", MakeController(robot, scenario, timing))
    connect_controller(builder, station, controller, ports)
    return builder, station, controller, robot, timing, ports


def build_walk_diagram(scenario: Scenario, meshcat=None):
    """station + controller, connected port by port, with loggers."""
    builder, station, controller, robot, timing, ports = _station_and_controller(
        scenario, MakeStation(scenario, meshcat=meshcat)
    )
    loggers = WalkLoggers(
        run=RunLoggers.add(builder, station, ports, LOG_PERIOD),
        command=LogVectorOutput(controller.GetOutputPort("command"), builder, LOG_PERIOD),
        estimate=LogVectorOutput(
            controller.GetOutputPort("body_state_estimate"), builder, LOG_PERIOD
        ),
        rhythm=LogVectorOutput(controller.GetOutputPort("rhythm_vector"), builder, LOG_PERIOD),
        wbc_status=LogVectorOutput(controller.GetOutputPort("wbc_status"), builder, LOG_PERIOD),
        library_fallback=LogVectorOutput(
            controller.GetOutputPort("library_fallback"), builder, LOG_PERIOD
        ),
        safety_status=LogVectorOutput(
            controller.GetOutputPort("safety_status"), builder, LOG_PERIOD
        ),
    )
    diagram = builder.Build()
    diagram.set_name("walk")
    return diagram, robot, timing, loggers


def default_settle_time(scenario: Scenario) -> float:
    """How long after walking starts the metrics window opens: time for the command to
    reach its first target, plus one gait period."""
    first = np.abs(np.asarray(scenario.command.velocity, float))
    ramp = float(np.max(first / np.asarray(scenario.command.max_acceleration, float)))
    return ramp + scenario.gait.period


@contextlib.contextmanager
def remote_commands(controller: Diagram):
    """Opens the controller's remote command socket (``command.kind: remote``) before a
    run, so a bad endpoint fails before the robot moves, and closes it after."""
    source = controller.GetSubsystemByName("command_source")
    if not isinstance(source, RemoteCommandReceiver):
        yield
        return
    source.open()
    try:
        yield
    finally:
        source.close()


def build_hardware_walk_diagram(scenario: Scenario):
    """The controller on the hardware station (the real robot or smartgait-bridge), with
    loggers on what the controller side knows (no ground truth here)."""
    builder, station, controller, _, timing, ports = _station_and_controller(
        scenario, MakeStation(scenario, hardware=True)
    )
    logs = {
        name: LogVectorOutput(port, builder, LOG_PERIOD)
        for name, port in (
            ("command", controller.GetOutputPort("command")),
            ("estimate", controller.GetOutputPort("body_state_estimate")),
            ("safety_status", controller.GetOutputPort("safety_status")),
            ("wbc_status", controller.GetOutputPort("wbc_status")),
            ("standup_status", controller.GetOutputPort("standup_status")),
            ("station_fault", station.GetOutputPort(ports.station_fault)),
            ("station_status", station.GetOutputPort(ports.station_status)),
        )
    }
    diagram = builder.Build()
    diagram.set_name("hardware_walk")
    return diagram, station, controller, timing, logs


@dataclasses.dataclass
class HardwareWalkRun:
    metrics: dict
    """The controller side's figures: safety mode, link, estimated velocity, QP failures."""
    logs: dict
    """name -> (times, samples): command, estimate, safety_status, wbc_status,
    standup_status, station_fault, station_status."""


def run_walk_on_hardware(scenario: Scenario) -> HardwareWalkRun:
    """Runs the walk against the robot at ``scenario.hardware`` for ``scenario.duration``
    (robot-clock seconds)."""
    from smartgait.station.hardware_station import run_realtime
    from smartgait.station.ports import STATION_STATUS_FIELDS

    diagram, station, controller, timing, loggers = build_hardware_walk_diagram(scenario)
    simulator = make_simulator(diagram, scenario)
    with remote_commands(controller):
        wall = run_realtime(simulator, station, scenario.duration)
    context = simulator.get_context()
    logs = {}
    for name, logger in loggers.items():
        log = logger.FindLog(context)
        logs[name] = (log.sample_times().copy(), log.data().T.copy())
    times, estimate = logs["estimate"]
    window = times >= min(timing.walk_start + default_settle_time(scenario), times[-1])
    status = logs["station_status"][1][-1]
    lag = logs["station_status"][1][:, STATION_STATUS_FIELDS.index("clock_lag")]
    metrics = {
        "wall_time_s": wall,
        "sim_time_s": float(times[-1]),
        "realtime_factor": float(times[-1]) / wall if wall > 0 else None,
        "walk_start_s": timing.walk_start,
        "window_start_s": float(times[window][0]),
        "estimated_velocity_mps": estimate[window, 7:10].mean(axis=0).tolist(),
        "estimated_travel_m": float(np.linalg.norm(estimate[-1, 0:2] - estimate[0, 0:2])),
        "command": logs["command"][1][window].mean(axis=0).tolist(),
        "safety": safety_metrics(*logs["safety_status"]),
        "station": {
            **{name: float(v) for name, v in zip(STATION_STATUS_FIELDS, status, strict=True)},
            "max_clock_lag_s": float(np.max(lag)),
            "fault_codes_seen": sorted({int(v) for v in logs["station_fault"][1][:, 0]}),
            "fault_log": [record.as_dict() for record in station.link.fault_log()],
        },
        "wbc": {"failed_solves": int(logs["wbc_status"][1][-1, 1])},
    }
    return HardwareWalkRun(metrics, logs)


@dataclasses.dataclass
class WalkRun:
    metrics: dict
    record: RunRecord
    timing: WalkTiming
    logs: dict  # name -> (times, samples) arrays


def run_walk(
    scenario: Scenario, replay_path: Path | None = None, settle_time: float | None = None
) -> WalkRun:
    """Simulates the walk; metrics cover the time from ``settle_time`` after walking
    starts (default: once the command has had time to reach its first target)."""
    replay = MeshcatReplay() if replay_path else None
    diagram, robot, timing, loggers = build_walk_diagram(
        scenario, meshcat=replay.meshcat if replay else None
    )
    simulator = make_simulator(diagram, scenario)
    context = simulator.get_mutable_context()
    with remote_commands(diagram.GetSubsystemByName("controller")):
        wall = simulate(simulator, scenario.duration, replay, replay_path)
    record = RunRecord.from_loggers(loggers.run, diagram, context)
    logs = {}
    for name in (
        "command",
        "estimate",
        "rhythm",
        "wbc_status",
        "library_fallback",
        "safety_status",
    ):
        log = getattr(loggers, name).FindLog(context)
        logs[name] = (log.sample_times().copy(), log.data().T.copy())
    n = len(record.time)
    n_legs = len(robot.leg_names)
    swing_mask = logs["rhythm"][1][:n, :n_legs] > 0.5
    if settle_time is None:
        settle_time = default_settle_time(scenario)
    window_start = min(timing.walk_start + settle_time, scenario.duration - LOG_PERIOD)
    window = record.time >= window_start
    command_log = logs["command"][1][:n]
    mean_command = command_log[window].mean(axis=0)
    station = diagram.GetSubsystemByName("station")
    plant = station.GetSubsystemByName("plant")
    metrics = compute_metrics(
        robot,
        plant,
        record,
        window_start=window_start,
        wall_time_s=wall,
        command=tuple(mean_command),
        swing_mask=swing_mask,
    )
    walking_samples = logs["rhythm"][0] >= timing.walk_start
    metrics["walk"] = {
        "standup_end_s": timing.standup_end,
        "walk_start_s": timing.walk_start,
        "gait": "custom" if scenario.gait.offsets else scenario.gait.pattern,
        "period_duty": scenario.gait.period_duty,
        # Period and duty in force while walking (the table's change with speed).
        "period_s": _range(logs["rhythm"][1][walking_samples, 2 * n_legs]),
        "duty": _range(logs["rhythm"][1][walking_samples, 2 * n_legs + 1]),
        "swing_trajectory": scenario.gait.swing_trajectory,
        # Share of swinging samples that the swing library did not cover (cycloid used).
        "library_fallback_share": float(
            np.sum(logs["library_fallback"][1][:n] > 0.5) / max(np.sum(swing_mask), 1)
        ),
    }
    status = logs["wbc_status"][1]
    after = logs["wbc_status"][0] >= timing.handover
    metrics["wbc"] = {
        "failed_solves": int(status[-1, 1]) if len(status) else 0,
        "fallback_ticks": int(np.count_nonzero(status[after, 3] > 0.5)),
    }
    metrics["safety"] = safety_metrics(*logs["safety_status"])
    metrics["gait_events"] = gait_events(robot.leg_names, record.time, swing_mask)
    metrics["estimator"] = estimator_errors(record, logs["estimate"][1][:n], window)
    return WalkRun(metrics, record, timing, logs)


def safety_metrics(times: np.ndarray, safety_status: np.ndarray) -> dict:
    """The safety mode over a run, from the logged ``safety_status``."""
    from smartgait.control.safety import SafetyMode

    modes = safety_status[:, 0].astype(int)
    dt = np.diff(times, append=times[-1])
    return {
        "events": int(safety_status[-1, 2]),
        "final_mode": SafetyMode(modes[-1]).name,
        "seconds_in_mode": {m.name: float(np.sum(dt[modes == m])) for m in SafetyMode},
        "first_entry_s": {
            m.name: float(times[np.argmax(modes == m)]) if np.any(modes == m) else None
            for m in SafetyMode
        },
    }


def _range(values: np.ndarray) -> dict:
    values = np.asarray(values, float)
    if not len(values):
        return {"mean": None, "min": None, "max": None}
    return {"mean": float(values.mean()), "min": float(values.min()), "max": float(values.max())}


def gait_events(leg_names, times, swing_mask) -> dict:
    """Lift-off and touch-down times per leg from the logged swing flags."""
    events = {}
    for i, leg in enumerate(leg_names):
        flags = swing_mask[:, i].astype(int)
        change = np.diff(flags)
        events[leg] = {
            "lift_off_s": [float(times[k + 1]) for k in np.flatnonzero(change == 1)],
            "touch_down_s": [float(times[k + 1]) for k in np.flatnonzero(change == -1)],
        }
    return events


def estimator_errors(record: RunRecord, estimate: np.ndarray, window: np.ndarray) -> dict:
    """RMS errors of the estimated body velocity, height and tilt against ground truth."""
    from smartgait.estimation.body_state import BodyState

    truth = [BodyState.from_plant_state(x) for x in record.state[window]]
    est = [BodyState.from_vector(x) for x in estimate[window]]
    v_err = np.array(
        [e.linear_velocity - t.linear_velocity for e, t in zip(est, truth, strict=True)]
    )
    z_err = np.array([e.position[2] - t.position[2] for e, t in zip(est, truth, strict=True)])
    w_err = np.array(
        [e.angular_velocity - t.angular_velocity for e, t in zip(est, truth, strict=True)]
    )
    return {
        "velocity_rms_mps": float(np.sqrt(np.mean(np.sum(v_err[:, :2] ** 2, axis=1)))),
        "velocity_rms_per_axis_mps": np.sqrt(np.mean(v_err**2, axis=0)).tolist(),
        "height_rms_m": float(np.sqrt(np.mean(z_err**2))),
        "angular_velocity_rms_radps": float(np.sqrt(np.mean(np.sum(w_err**2, axis=1)))),
    }
