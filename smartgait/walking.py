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
from smartgait.control.standup import StandUpController
from smartgait.control.supervisor import ControllerMode, Supervisor
from smartgait.control.wbc import WholeBodyController
from smartgait.cycle.period_duty_schedule import PeriodDutySchedule
from smartgait.cycle.table import PeriodDutyTable
from smartgait.estimation.body_state import LINEAR_VELOCITY, POSITION
from smartgait.estimation.state_estimator import StateEstimator
from smartgait.gait.rhythm_vector import RhythmToVector
from smartgait.gait.scheduler import GaitScheduler
from smartgait.gait.swing_planner import OPTIMIZED, SwingPlanner
from smartgait.hardware.remote_command import RemoteCommandReceiver
from smartgait.messages import StandUpStatus, SupervisorStatus, WbcStatus, column
from smartgait.metrics import RunLoggers, RunRecord, compute_metrics
from smartgait.robot.description import RobotDescription
from smartgait.scenario import Scenario
from smartgait.simulation import make_simulator, simulate
from smartgait.station import MakeStation, StationPorts
from smartgait.swing.library import SwingLibrary
from smartgait.visualization.replay import MeshcatReplay

LOG_PERIOD = 0.002


def MakeController(robot: RobotDescription, scenario: Scenario) -> Diagram:
    """The controller Diagram, with the station's port names.

    ::

                 +---------------------------- controller ----------------------------+
                 | command_source --> body_planner ------------------------+          |
                 |        +----> period_duty_schedule (table) or fixed     |          |
                 |        |                  | T, duty                     v          |
      joint_* -->| state_estimator --> gait_scheduler --> swing_planner --> WBC ---+   |
      imu_*   -->|        ^                  |  rhythm     (swing library)        |   |
                 |        +------------------+                                    v   |
                 | standup_controller ----------------------------------> supervisor  |--> torque
      fault  --->|   (the one mode machine: stand-up, WBC or damping; gates walking)  |
                 +--------------------------------------------------------------------+

    The stand-up controller reads the joints and the IMU (it levels the body by the
    IMU's attitude and reports its stance held only while level and still). The
    supervisor (smartgait.control.supervisor) decides who drives the joints and
    when walking may start: it gates the command source (``enable``), the scheduler
    (``stand``), the WBC (``active``), restarts the stand-up and resets the estimator
    (whose ``resets`` re-anchor the body planner and scheduler).

    Exported: inputs ``{robot}.joint_position_measured``, ``joint_velocity_measured``,
    ``imu_orientation_measured``, ``imu_angular_velocity_measured``,
    ``imu_linear_acceleration_measured``, ``station_fault``; outputs
    ``{robot}.joint_torque_commanded``, ``{robot}.joint_pd_commanded``, ``command``,
    ``command_fresh``,
    ``body_state_estimate``, ``rhythm``, ``rhythm_vector``, ``wbc_status`` (WbcStatus),
    ``library_fallback``, ``standup_status`` (StandUpStatus), ``supervisor_status``
    (SupervisorStatus).
    """
    ports = StationPorts(robot.name)
    period = 1.0 / scenario.controller.rate
    gait = scenario.gait
    builder = DiagramBuilder()
    if scenario.command.kind == "remote":
        command = builder.AddSystem(
            RemoteCommandReceiver(scenario.command, scenario.hardware, period)
        )
    else:
        command = builder.AddSystem(
            VelocityCommandSource(scenario.command, scenario.duration, period, scenario.random_seed)
        )
    estimator = builder.AddSystem(StateEstimator(robot, period))
    offsets = dict(gait.offsets) or robot.params.gaits[gait.pattern]
    scheduler = builder.AddSystem(GaitScheduler(robot, offsets, period))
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
    supervisor = builder.AddSystem(
        Supervisor(robot.effort_limits, period, scenario.safety, scenario.hardware.damping_gain)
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
    )
    export_input(ports.station_fault, supervisor.GetInputPort("station_fault"))
    export_input(
        ports.imu_orientation_measured,
        estimator.GetInputPort("imu_orientation"),
        standup.GetInputPort("imu_orientation"),
    )
    export_input(
        ports.imu_angular_velocity_measured,
        estimator.GetInputPort("imu_angular_velocity"),
        supervisor.GetInputPort("imu_angular_velocity"),
        standup.GetInputPort("imu_angular_velocity"),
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
    for source, name in (
        (wbc.GetOutputPort("joint_torque_commanded"), "wbc_torque"),
        (wbc.GetOutputPort("status"), "wbc_status"),
        (standup.GetOutputPort("joint_torque_commanded"), "standup_torque"),
        (standup.GetOutputPort("joint_pd_commanded"), "standup_pd"),
        (standup.GetOutputPort("status"), "standup_status"),
        (command.GetOutputPort("command_fresh"), "command_fresh"),
    ):
        builder.Connect(source, supervisor.GetInputPort(name))
    builder.Connect(supervisor.GetOutputPort("walk_enable"), command.GetInputPort("enable"))
    builder.Connect(supervisor.GetOutputPort("stand"), scheduler.GetInputPort("stand"))
    builder.Connect(supervisor.GetOutputPort("wbc_active"), wbc.GetInputPort("active"))
    builder.Connect(supervisor.GetOutputPort("walking_reset"), estimator.GetInputPort("reset"))
    resets = estimator.GetOutputPort("resets")
    builder.Connect(resets, body_planner.GetInputPort("reset"))
    builder.Connect(resets, scheduler.GetInputPort("reset"))
    builder.Connect(supervisor.GetOutputPort("standup_restart"), standup.GetInputPort("restart"))
    builder.Connect(supervisor.GetOutputPort("standup_active"), standup.GetInputPort("active"))
    builder.ExportOutput(
        supervisor.GetOutputPort("joint_torque_commanded"), ports.joint_torque_commanded
    )
    builder.ExportOutput(supervisor.GetOutputPort("joint_pd_commanded"), ports.joint_pd_commanded)
    builder.ExportOutput(supervisor.GetOutputPort("status"), "supervisor_status")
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
    """Every controller input from the station output of the same name, and the joint
    commands (torque, PD) back: the same wiring for the sim and the hardware station."""
    for i in range(controller.num_input_ports()):
        name = controller.get_input_port(i).get_name()
        builder.Connect(station.GetOutputPort(name), controller.GetInputPort(name))
    for name in (ports.joint_torque_commanded, ports.joint_pd_commanded):
        builder.Connect(controller.GetOutputPort(name), station.GetInputPort(name))


CONTROLLER_LOGS = (
    "command",
    "body_state_estimate",
    "rhythm_vector",
    "wbc_status",
    "library_fallback",
    "standup_status",
    "supervisor_status",
)
"""The controller outputs every walk logs (every LOG_PERIOD)."""


def _station_and_controller(scenario: Scenario, station: Diagram):
    """A builder holding ``station`` and the scenario's controller, wired port by port,
    with loggers on the controller's outputs (CONTROLLER_LOGS)."""
    robot = RobotDescription.load(scenario.robot)
    ports = StationPorts(robot.name)
    builder = DiagramBuilder()
    station = builder.AddNamedSystem("station", station)
    controller = builder.AddNamedSystem("controller", MakeController(robot, scenario))
    connect_controller(builder, station, controller, ports)
    loggers = {
        name: LogVectorOutput(controller.GetOutputPort(name), builder, LOG_PERIOD)
        for name in CONTROLLER_LOGS
    }
    return builder, station, controller, robot, ports, loggers


def read_logs(loggers: dict, context) -> dict:
    """name -> (times, samples) of each logger, copied out of the context."""
    logs = {}
    for name, logger in loggers.items():
        log = logger.FindLog(context)
        logs[name] = (log.sample_times().copy(), log.data().T.copy())
    return logs


def build_walk_diagram(scenario: Scenario, meshcat=None):
    """station + controller, connected port by port, with loggers: (diagram, robot, the
    station's RunLoggers, the controller's loggers by output name)."""
    builder, station, _, robot, ports, loggers = _station_and_controller(
        scenario, MakeStation(scenario, meshcat=meshcat)
    )
    run_loggers = RunLoggers.add(builder, station, ports, LOG_PERIOD)
    diagram = builder.Build()
    diagram.set_name("walk")
    return diagram, robot, run_loggers, loggers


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
    builder, station, controller, _, ports, loggers = _station_and_controller(
        scenario, MakeStation(scenario, hardware=True)
    )
    for name in ("station_fault", "station_status"):
        loggers[name] = LogVectorOutput(
            station.GetOutputPort(getattr(ports, name)), builder, LOG_PERIOD
        )
    diagram = builder.Build()
    diagram.set_name("hardware_walk")
    return diagram, station, controller, loggers


@dataclasses.dataclass(frozen=True)
class Phases:
    """When a walk's phases began, from the supervisor's logged mode (simulation or
    robot time, s; None if the phase never came)."""

    standup_held: float | None
    """The stand-up first reported holding its stance."""
    handover: float | None
    """The walking controller first took the joints (STAND_STILL after the stand-up)."""
    walk_start: float | None
    """Walking first began (WALKING)."""

    @staticmethod
    def from_logs(logs: dict) -> Phases:
        times, status = logs["supervisor_status"]
        modes = column(status, SupervisorStatus, "mode").astype(int)
        standup_times, standup = logs["standup_status"]
        holding = column(standup, StandUpStatus, "holding") > 0.5

        def first(mask, at):
            return float(at[np.argmax(mask)]) if np.any(mask) else None

        return Phases(
            standup_held=first(holding, standup_times),
            handover=first(modes == ControllerMode.STAND_STILL, times),
            walk_start=first(modes == ControllerMode.WALKING, times),
        )

    def window_start(self, settle_time: float, end: float) -> float:
        """The metrics window opens ``settle_time`` after walking starts (at the run's
        last sample if it never did)."""
        if self.walk_start is None:
            return end
        return min(self.walk_start + settle_time, end)


@dataclasses.dataclass
class HardwareWalkRun:
    metrics: dict
    """The controller side's figures: safety mode, link, estimated velocity, QP failures."""
    logs: dict
    """name -> (times, samples): CONTROLLER_LOGS, station_fault, station_status."""
    phases: Phases


def run_walk_on_hardware(scenario: Scenario) -> HardwareWalkRun:
    """Runs the walk against the robot at ``scenario.hardware`` for ``scenario.duration``
    (robot-clock seconds)."""
    from smartgait.station.hardware_station import run_realtime
    from smartgait.station.ports import STATION_STATUS_FIELDS

    diagram, station, controller, loggers = build_hardware_walk_diagram(scenario)
    simulator = make_simulator(diagram, scenario)
    with remote_commands(controller):
        wall = run_realtime(simulator, station, scenario.duration)
    logs = read_logs(loggers, simulator.get_context())
    phases = Phases.from_logs(logs)
    times, estimate = logs["body_state_estimate"]
    window = times >= phases.window_start(default_settle_time(scenario), times[-1])
    status = logs["station_status"][1][-1]
    lag = logs["station_status"][1][:, STATION_STATUS_FIELDS.index("clock_lag")]
    metrics = {
        "wall_time_s": wall,
        "sim_time_s": float(times[-1]),
        "realtime_factor": float(times[-1]) / wall if wall > 0 else None,
        **phases_metrics(phases),
        "window_start_s": float(times[window][0]),
        "estimated_velocity_mps": estimate[window, LINEAR_VELOCITY].mean(axis=0).tolist(),
        "estimated_travel_m": float(
            np.linalg.norm(estimate[-1, POSITION][:2] - estimate[0, POSITION][:2])
        ),
        "command": logs["command"][1][window].mean(axis=0).tolist(),
        "safety": safety_metrics(*logs["supervisor_status"]),
        "station": {
            **{name: float(v) for name, v in zip(STATION_STATUS_FIELDS, status, strict=True)},
            "max_clock_lag_s": float(np.max(lag)),
            "fault_codes_seen": sorted({int(v) for v in logs["station_fault"][1][:, 0]}),
            "fault_log": [record.as_dict() for record in station.link.fault_log()],
        },
        "wbc": wbc_metrics(logs, phases),
    }
    return HardwareWalkRun(metrics, logs, phases)


@dataclasses.dataclass
class WalkRun:
    metrics: dict
    record: RunRecord
    phases: Phases
    logs: dict  # name -> (times, samples) arrays

    @property
    def walk_start(self) -> float:
        """When walking began (simulation time, s)."""
        if self.phases.walk_start is None:
            raise RuntimeError("the robot never started walking: " + str(self.metrics["safety"]))
        return self.phases.walk_start


def run_walk(
    scenario: Scenario, replay_path: Path | None = None, settle_time: float | None = None
) -> WalkRun:
    """Simulates the walk; metrics cover the time from ``settle_time`` after walking
    starts (default: once the command has had time to reach its first target)."""
    replay = MeshcatReplay() if replay_path else None
    diagram, robot, run_loggers, loggers = build_walk_diagram(
        scenario, meshcat=replay.meshcat if replay else None
    )
    simulator = make_simulator(diagram, scenario)
    context = simulator.get_mutable_context()
    with remote_commands(diagram.GetSubsystemByName("controller")):
        wall = simulate(simulator, scenario.duration, replay, replay_path)
    record = RunRecord.from_loggers(run_loggers, diagram, context)
    logs = read_logs(loggers, context)
    phases = Phases.from_logs(logs)
    n = len(record.time)
    n_legs = len(robot.leg_names)
    rhythm_times, rhythm = logs["rhythm_vector"]
    swing_mask = rhythm[:n, :n_legs] > 0.5
    if settle_time is None:
        settle_time = default_settle_time(scenario)
    window_start = phases.window_start(settle_time, float(record.time[-1]))
    window = record.time >= window_start
    mean_command = logs["command"][1][:n][window].mean(axis=0)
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
    walk_start = phases.walk_start if phases.walk_start is not None else np.inf
    walking_samples = rhythm_times >= walk_start
    metrics["walk"] = {
        **phases_metrics(phases),
        "gait": "custom" if scenario.gait.offsets else scenario.gait.pattern,
        "period_duty": scenario.gait.period_duty,
        # Period and duty in force while walking (the table's change with speed).
        "period_s": _range(rhythm[walking_samples, 2 * n_legs]),
        "duty": _range(rhythm[walking_samples, 2 * n_legs + 1]),
        "swing_trajectory": scenario.gait.swing_trajectory,
        # Share of swinging samples that the swing library did not cover (cycloid used).
        "library_fallback_share": float(
            np.sum(logs["library_fallback"][1][:n] > 0.5) / max(np.sum(swing_mask), 1)
        ),
    }
    metrics["wbc"] = wbc_metrics(logs, phases)
    metrics["safety"] = safety_metrics(*logs["supervisor_status"])
    metrics["gait_events"] = gait_events(robot.leg_names, record.time, swing_mask)
    metrics["estimator"] = estimator_errors(record, logs["body_state_estimate"][1][:n], window)
    return WalkRun(metrics, record, phases, logs)


def phases_metrics(phases: Phases) -> dict:
    return {
        "standup_end_s": phases.standup_held,
        "handover_s": phases.handover,
        "walk_start_s": phases.walk_start,
    }


def wbc_metrics(logs: dict, phases: Phases) -> dict:
    """Failed solves, and control ticks the stand-up's hold drove after the hand-over."""
    _, wbc = logs["wbc_status"]
    times, status = logs["supervisor_status"]
    modes = column(status, SupervisorStatus, "mode").astype(int)
    after = times >= (phases.handover if phases.handover is not None else np.inf)
    return {
        "failed_solves": int(WbcStatus(wbc[-1]).failed_solves) if len(wbc) else 0,
        "fallback_ticks": int(np.count_nonzero(after & (modes == ControllerMode.WBC_FALLBACK))),
    }


def safety_metrics(times: np.ndarray, supervisor_status: np.ndarray) -> dict:
    """The supervisor's modes over a run, from its logged ``status``: safety events,
    the final mode, time in and first entry into each mode, and every change of mode
    (time, mode, cause)."""
    from smartgait.control.supervisor import ModeCause

    modes = column(supervisor_status, SupervisorStatus, "mode").astype(int)
    causes = column(supervisor_status, SupervisorStatus, "cause").astype(int)
    dt = np.diff(times, append=times[-1])
    changes = np.flatnonzero(np.diff(modes, prepend=-1) != 0)
    last = SupervisorStatus(supervisor_status[-1])
    return {
        "events": int(last.safety_events),
        "final_mode": ControllerMode(modes[-1]).name,
        "seconds_in_mode": {m.name: float(np.sum(dt[modes == m])) for m in ControllerMode},
        "first_entry_s": {
            m.name: float(times[np.argmax(modes == m)]) if np.any(modes == m) else None
            for m in ControllerMode
        },
        "transitions": [
            {
                "t": float(times[k]),
                "mode": ControllerMode(modes[k]).name,
                "cause": ModeCause(causes[k]).name,
            }
            for k in changes
        ],
        "nonfinite_torques": int(last.nonfinite_torques),
        "restands": int(last.restands),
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
