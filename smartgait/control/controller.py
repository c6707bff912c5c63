"""The walking controller: every online system of the framework in one Diagram.

``smartgait.runs`` wires it to a station (simulated or the real robot's) and runs it.
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from smartgait.adaptor.gait_adaptor import GaitAdaptor, decision_timing
from smartgait.control.body_planner import BodyTrajectoryPlanner
from smartgait.control.commands import VelocityCommandSource
from smartgait.control.standup import StandUpController
from smartgait.control.supervisor import Supervisor
from smartgait.control.wbc import WholeBodyController
from smartgait.cycle.period_duty_schedule import PeriodDutySchedule
from smartgait.cycle.table import PeriodDutyTable
from smartgait.estimation.state_estimator import StateEstimator
from smartgait.gait.crossing_height import CrossingHeight
from smartgait.gait.foothold_map import FootholdMap
from smartgait.gait.scheduler import GaitScheduler
from smartgait.gait.swing_planner import SwingPlanner
from smartgait.hardware.remote_command import RemoteCommandReceiver
from smartgait.messages import StationPorts
from smartgait.robot.description import RobotDescription
from smartgait.scenario import Adaptive, Optimized, Remote, Scenario, Table, variant_name
from smartgait.swing.library import SwingLibrary


def MakeController(robot: RobotDescription, scenario: Scenario) -> Diagram:
    """The controller Diagram, with the station's port names (it sees nothing else of the
    station, so the sim and the hardware station take it alike).

    ::

                 +---------------------------- controller ----------------------------+
                 | command_source --> body_planner ------------------------+          |
                 |        +----> period_duty_schedule (table) or fixed     |          |
                 |        |                  | T, duty                     v          |
                 |        |   gait_adaptor (!Adaptive: lift requests, T_sw)|          |
                 |        |                  v                             |          |
      joint_* -->| state_estimator --> gait_scheduler --> swing_planner --> WBC ---+   |
      imu_*   -->|        ^                  |  rhythm     (swing library)        |   |
                 |        +------------------+ (and to the adaptor)               v   |
                 | joints, IMU --> standup_controller ------------------> supervisor  |--> tau, PD
      fault  --->|   (the one mode machine: stand-up, WBC or damping; gates walking)  |
                 +--------------------------------------------------------------------+

    The stand-up controller reads the joints and the IMU (it levels the body by the
    IMU's attitude and reports its stance held only while level and still). The
    supervisor (smartgait.control.supervisor) decides who drives the joints and
    when walking may start: it gates the command source (``enable``), the scheduler
    (``stand``), the WBC (``active``), restarts the stand-up and resets the estimator.
    The body planner and scheduler re-anchor on the estimator's ``resets`` count rather
    than on the supervisor's request: they must take the pose the estimator output
    *after* its reset, and its count changes in the same update as that pose.

    Exported: inputs ``{robot}.joint_position_measured``, ``joint_velocity_measured``,
    ``joint_torque_measured`` (with ``controller.foot_force_estimate``: the WBC
    estimates the feet's forces from it), ``imu_orientation_measured``,
    ``imu_angular_velocity_measured``, ``imu_linear_acceleration_measured``,
    ``station_fault``; outputs ``{robot}.joint_torque_commanded``,
    ``{robot}.joint_pd_commanded``, ``command``, ``command_fresh``,
    ``body_state_estimate``, ``rhythm``, ``rhythm_vector``, ``wbc_status`` (WbcStatus),
    ``foot_force_estimate`` (3 per leg, WCS [N]), ``library_fallback``,
    ``standup_status`` (StandUpStatus), ``supervisor_status`` (SupervisorStatus).

    ``gait: {mode: !Adaptive {}}``: the gait comes from the Gait Adaptor (module C)
    instead of the periodic pattern: the scheduler runs in event mode on the adaptor's
    ``lift_request`` and ``swing_time``, and ``adaptor_status`` (AdaptorStatus) is
    exported too. The scheduler plans its footholds around the terrain the scenario
    declares as known (FootholdMap), in either mode.
    """
    ports = StationPorts(robot.name)
    period = 1.0 / scenario.controller.rate
    gait = scenario.gait
    gait_adaptor = isinstance(gait.mode, Adaptive)
    builder = DiagramBuilder()
    if isinstance(scenario.command, Remote):
        command = builder.AddSystem(
            RemoteCommandReceiver(scenario.command, scenario.hardware, period, robot.params.walking)
        )
    else:
        command = builder.AddSystem(
            VelocityCommandSource(
                scenario.command,
                scenario.duration,
                period,
                scenario.random_seed,
                robot.params.walking,
            )
        )
    estimator = builder.AddSystem(StateEstimator(robot, period))
    offsets = dict(gait.offsets) or robot.params.gaits[gait.pattern]
    foothold_map = FootholdMap.from_terrain(scenario.terrain, gait.foothold_margin)
    scheduler = builder.AddSystem(
        GaitScheduler(robot, None if gait_adaptor else offsets, period, foothold_map)
    )
    library = None
    if isinstance(gait.swing_trajectory, Optimized) or isinstance(gait.period_duty, Table):
        # The table's walking costs come from the library's swings, so it needs it too.
        library_file = (
            gait.swing_trajectory.library if isinstance(gait.swing_trajectory, Optimized) else ""
        )
        library = SwingLibrary.load(robot, library_file or None)
    swing = builder.AddSystem(
        SwingPlanner(
            robot.leg_names, variant_name(gait.swing_trajectory), gait.step_height, library
        )
    )
    body_planner = builder.AddSystem(
        BodyTrajectoryPlanner(
            robot.params.standing.body_height,
            scenario.controller.max_position_error,
            period,
            CrossingHeight(robot, foothold_map),
        )
    )
    wbc = builder.AddSystem(
        WholeBodyController(robot, scenario.controller, scenario.terrain.friction)
    )
    standup = builder.AddSystem(StandUpController(robot))
    supervisor = builder.AddSystem(
        Supervisor(robot.effort_limits, period, scenario.safety, robot.params.safe_damping)
    )
    if isinstance(gait.period_duty, Table):
        table = PeriodDutyTable.load(robot, gait.period_duty.file or None, library)
        period_duty = builder.AddSystem(PeriodDutySchedule(robot, table))
        builder.Connect(command.GetOutputPort("command"), period_duty.GetInputPort("command"))
        builder.Connect(command.GetOutputPort("target"), period_duty.GetInputPort("target"))
        period_duty_port = period_duty.GetOutputPort("period_duty")
    else:
        period_duty = builder.AddNamedSystem(
            "period_duty",
            ConstantVectorSource(np.array([gait.period_duty.period, gait.period_duty.duty])),
        )
        period_duty_port = period_duty.get_output_port()
    n_legs = len(robot.leg_names)
    if gait_adaptor:
        decision_period, deadline_ticks = decision_timing(period)
        adaptor = builder.AddSystem(
            GaitAdaptor(
                robot,
                library,
                decision_period=decision_period,
                foothold_map=foothold_map,
                command_acceleration=scenario.command.max_acceleration,
                control_period=period,
                deadline_ticks=deadline_ticks,
            )
        )
        lift_request = adaptor.GetOutputPort("lift_request")
        swing_time = adaptor.GetOutputPort("swing_time")
    else:
        no_lifts = builder.AddNamedSystem(
            "no_lift_requests", ConstantVectorSource(np.zeros(n_legs))
        )
        lift_request = swing_time = no_lifts.get_output_port()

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
        *([adaptor.GetInputPort("joint_position")] if gait_adaptor else []),
    )
    export_input(
        ports.joint_velocity_measured,
        estimator.GetInputPort("joint_velocity"),
        wbc.GetInputPort("joint_velocity"),
        standup.GetInputPort("joint_velocity_measured"),
    )
    if scenario.controller.foot_force_estimate:
        export_input(ports.joint_torque_measured, wbc.GetInputPort("joint_torque_measured"))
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
    for system in (estimator, swing, wbc):
        builder.Connect(rhythm, system.GetInputPort("rhythm"))
    builder.Connect(command.GetOutputPort("command"), scheduler.GetInputPort("command"))
    builder.Connect(command.GetOutputPort("command"), body_planner.GetInputPort("command"))
    builder.Connect(period_duty_port, scheduler.GetInputPort("period_duty"))
    builder.Connect(lift_request, scheduler.GetInputPort("lift_request"))
    builder.Connect(swing_time, scheduler.GetInputPort("swing_time"))
    if gait_adaptor:
        builder.Connect(body_state, adaptor.GetInputPort("body_state"))
        builder.Connect(rhythm, adaptor.GetInputPort("rhythm"))
        builder.Connect(
            body_planner.GetOutputPort("body_reference"), adaptor.GetInputPort("body_reference")
        )
        builder.Connect(command.GetOutputPort("command"), adaptor.GetInputPort("command"))
        builder.Connect(command.GetOutputPort("target"), adaptor.GetInputPort("command_target"))
        builder.Connect(period_duty_port, adaptor.GetInputPort("period_duty"))
        builder.ExportOutput(adaptor.GetOutputPort("status"), "adaptor_status")
    builder.Connect(
        body_planner.GetOutputPort("body_reference"), wbc.GetInputPort("body_reference")
    )
    builder.Connect(
        body_planner.GetOutputPort("body_height"), scheduler.GetInputPort("body_height")
    )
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
    builder.ExportOutput(scheduler.GetOutputPort("rhythm_vector"), "rhythm_vector")
    builder.ExportOutput(wbc.GetOutputPort("status"), "wbc_status")
    builder.ExportOutput(wbc.GetOutputPort("foot_force_estimate"), "foot_force_estimate")
    builder.ExportOutput(swing.GetOutputPort("library_fallback"), "library_fallback")
    builder.ExportOutput(standup.GetOutputPort("status"), "standup_status")
    diagram = builder.Build()
    diagram.set_name("controller")
    return diagram
