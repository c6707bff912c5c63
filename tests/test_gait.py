"""Gait scheduler, swing curves and the WBC's safe fallback, as unit tests."""

import numpy as np
import pytest
from pydrake.common.value import AbstractValue
from pydrake.math import RotationMatrix
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput, TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from smartgait.control.wbc import WholeBodyController
from smartgait.gait.scheduler import GaitScheduler
from smartgait.gait.swing_planner import (
    HORIZONTAL_ARRIVAL,
    PRECISE_HORIZONTAL_ARRIVAL,
    SwingPlanner,
    library_swing_reference,
)
from smartgait.messages import BodyState, GaitRhythm, LegRhythm, WbcStatus
from smartgait.scenario import ControllerConfig
from smartgait.swing.baseline_curves import swing_reference
from smartgait.swing.library import SwingLibrary


@pytest.mark.parametrize("kind", ["cycloid", "polynomial"])
def test_swing_curves_join_the_stance_at_rest(kind):
    p0, p1, T, h = np.array([0.1, 0.2, 0.02]), np.array([0.3, 0.25, 0.015]), 0.3, 0.06
    start, v0, _ = swing_reference(kind, p0, p1, T, 0.0, h)
    end, v1, _ = swing_reference(kind, p0, p1, T, 1.0, h)
    mid, _, _ = swing_reference(kind, p0, p1, T, 0.5, h)
    np.testing.assert_allclose(start, p0, atol=1e-12)
    np.testing.assert_allclose(end, p1, atol=1e-12)
    np.testing.assert_allclose(v0, 0, atol=1e-12)
    np.testing.assert_allclose(v1, 0, atol=1e-12)
    assert mid[2] == pytest.approx(0.5 * (p0[2] + p1[2]) + h)
    # Velocity is the derivative of position (finite difference).
    ds = 1e-6
    a, _, _ = swing_reference(kind, p0, p1, T, 0.3, h)
    b, v, _ = swing_reference(kind, p0, p1, T, 0.3 + ds, h)
    np.testing.assert_allclose((b - a) / (ds * T), v, rtol=1e-4, atol=1e-6)


@pytest.mark.parametrize("leg, step", [("FR", 0.25), ("BL", 0.4), ("ML", 0.12)])
def test_a_library_swing_is_done_moving_across_before_it_comes_down(robot, leg, step):
    """A library swing placed between its lift-off and touch-down: it starts and ends
    there at rest, its velocity and acceleration are its position's derivatives, and its
    horizontal motion is over by HORIZONTAL_ARRIVAL of the swing, with the foot still
    above its foothold (so it comes down onto it rather than sliding into it)."""
    duration, duty = 0.21, 0.65
    # At 0.1 m/s, a speed of the library's grid: its curves end at rest in the WCS.
    nodes, _ = SwingLibrary.load(robot).lookup(leg, 0.1, 0.0, duration, duty)
    rhythm = LegRhythm(
        swinging=True,
        swing_duration=duration,
        lift_off_position=np.array([0.1, -0.2, 0.02]),
        touch_down_position=np.array([0.1 + step, -0.19, 0.015]),
        lift_off_velocity=np.array([0.1, 0.0]),
        lift_off_yaw=0.3,
    )

    def at(s):
        return library_swing_reference(nodes, rhythm, duration, s)

    start, end = at(0.0), at(1.0)
    np.testing.assert_allclose(start[0], rhythm.lift_off_position, atol=1e-9)
    np.testing.assert_allclose(end[0], rhythm.touch_down_position, atol=1e-9)
    for _, velocity, _ in (start, end):
        np.testing.assert_allclose(velocity, 0.0, atol=1e-9)
    arrived = at(HORIZONTAL_ARRIVAL)
    np.testing.assert_allclose(arrived[0][:2], rhythm.touch_down_position[:2], atol=1e-9)
    assert arrived[0][2] > rhythm.touch_down_position[2] + 1e-3
    # Coming to rest across as it arrives (no velocity jump after; the acceleration's
    # feed-forward does drop to zero there, as a library swing's did at touch-down).
    just_before = at(HORIZONTAL_ARRIVAL - 1e-9)
    np.testing.assert_allclose(just_before[1][:2], 0.0, atol=1e-6)
    ds = 1e-6
    for s in (0.2, 0.5, 0.85, 0.95):
        (p0, v0, a0), (p1, v1, _) = at(s), at(s + ds)
        np.testing.assert_allclose((p1 - p0) / (ds * duration), v0, rtol=1e-4, atol=1e-4)
        np.testing.assert_allclose((v1 - v0) / (ds * duration), a0, rtol=1e-3, atol=1e-2)


def test_a_precise_landing_is_done_moving_across_earlier_and_well_above_the_ground(robot):
    """A swing marked ``precise_landing`` (beside known forbidden ground) finishes its
    horizontal motion by PRECISE_HORIZONTAL_ARRIVAL, with the foot still centimetres
    above its foothold (a foot running a centimetre or two below its reference comes
    down on the foothold, not short of it); the swing planner picks it by the flag."""
    duration, duty = 0.21, 0.65
    nodes, _ = SwingLibrary.load(robot).lookup("FL", 0.4, 0.0, duration, duty)
    rhythm = LegRhythm(
        swinging=True,
        swing_duration=duration,
        lift_off_position=np.array([0.8, 0.2, 0.02]),
        touch_down_position=np.array([1.22, 0.2, 0.015]),
        lift_off_velocity=np.array([0.4, 0.0]),
    )
    precise = PRECISE_HORIZONTAL_ARRIVAL
    arrived = library_swing_reference(nodes, rhythm, duration, precise, precise)
    np.testing.assert_allclose(arrived[0][:2], rhythm.touch_down_position[:2], atol=1e-9)
    assert arrived[0][2] > rhythm.touch_down_position[2] + 0.015
    # The usual swing is 3 cm and more short of its foothold by then, and lower.
    usual = library_swing_reference(nodes, rhythm, duration, precise)
    assert rhythm.touch_down_position[0] - usual[0][0] > 0.03
    for s in (0.0, 1.0):  # the same ends, at rest
        np.testing.assert_allclose(
            library_swing_reference(nodes, rhythm, duration, s, precise)[0],
            library_swing_reference(nodes, rhythm, duration, s)[0],
            atol=1e-9,
        )
    with pytest.raises(ValueError, match="arrival = 0.0"):
        library_swing_reference(nodes, rhythm, duration, 0.5, 0.0)
    with pytest.raises(ValueError, match="arrival = nan"):
        library_swing_reference(nodes, rhythm, duration, 0.5, float("nan"))

    # The planner: the flag picks the share.
    planner = SwingPlanner(robot.leg_names, "optimized", 0.06, SwingLibrary.load(robot))
    context = planner.CreateDefaultContext()
    for precise, arrival in ((False, HORIZONTAL_ARRIVAL), (True, PRECISE_HORIZONTAL_ARRIVAL)):
        leg = LegRhythm(
            swinging=True,
            progress=0.75,
            swing_duration=duration,
            lift_off_position=rhythm.lift_off_position,
            touch_down_position=rhythm.touch_down_position,
            lift_off_velocity=rhythm.lift_off_velocity,
            precise_landing=precise,
        )
        gait = GaitRhythm(legs={name: LegRhythm() for name in robot.leg_names}, duty=duty)
        gait.legs["FL"] = leg
        planner.get_input_port().FixValue(context, AbstractValue.Make(gait))
        reference = planner.GetOutputPort("foot_reference").Eval(context)
        i = robot.leg_names.index("FL")
        expected = library_swing_reference(nodes, leg, duration, 0.75, arrival)[0]
        np.testing.assert_allclose(reference[9 * i : 9 * i + 3], expected, atol=1e-9)


def scheduler_run(robot, period_schedule, duration=3.0):
    """Runs the scheduler alone on a standing robot whose period changes at given times."""
    dt = 0.002
    builder = DiagramBuilder()
    scheduler = builder.AddSystem(GaitScheduler(robot, robot.params.gaits["tripod"], dt))
    body = BodyState(np.array([0, 0, 0.33]), RotationMatrix(), np.zeros(3), np.zeros(3))
    for name, value in (
        ("command", np.zeros(3)),
        ("body_state", body.to_vector()),
        ("joint_position", robot.standing_joint_positions()),
        ("lift_request", np.zeros(6)),
        ("swing_time", np.zeros(6)),
    ):
        source = builder.AddSystem(ConstantVectorSource(value))
        builder.Connect(source.get_output_port(), scheduler.GetInputPort(name))
    times = [t for t, _ in period_schedule] + [duration + 1]
    values = [p for _, p in period_schedule] + [period_schedule[-1][1]]
    traj = PiecewisePolynomial.ZeroOrderHold(times, np.array([[v, 0.55] for v in values]).T)
    period_source = builder.AddSystem(TrajectorySource(traj))
    builder.Connect(period_source.get_output_port(), scheduler.GetInputPort("period_duty"))
    log = LogVectorOutput(scheduler.GetOutputPort("rhythm_vector"), builder, dt)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    simulator.AdvanceTo(duration)
    data = log.FindLog(simulator.get_context()).data().T
    return data


def test_period_change_keeps_every_leg_phase_continuous(robot):
    data = scheduler_run(robot, [(0.0, 0.7), (1.23, 0.45), (2.1, 0.9)])
    progress = data[:, 6:12]
    swinging = data[:, :6] > 0.5
    steps = np.diff(progress, axis=0)
    in_swing = swinging[1:] & swinging[:-1]
    # While a leg swings its progress only advances by one tick's worth: no jumps.
    max_step = 0.002 / ((1 - 0.55) * 0.45)
    assert np.all(steps[in_swing] > 0)
    assert np.all(steps[in_swing] <= max_step + 1e-9)
    # Tripods alternate: the legs of one tripod never swing with the other's.
    a = [robot.leg_index(leg) for leg in robot.tripod("A")]
    b = [robot.leg_index(leg) for leg in robot.tripod("B")]
    assert not np.any(swinging[:, a].any(axis=1) & swinging[:, b].any(axis=1))
    assert np.all(swinging[:, a] == swinging[:, [a[0]]])


class FailingSolver:
    """Stands in for the WBC's QP solver workspace: every solve fails."""

    def solve(self, *args):
        return None


def test_failed_solves_hold_the_last_good_torques_and_are_counted(robot):
    wbc = WholeBodyController(robot, ControllerConfig(), friction=0.8)
    context = wbc.CreateDefaultContext()
    body = BodyState(np.array([0, 0, 0.33]), RotationMatrix(), np.zeros(3), np.zeros(3))
    q = robot.standing_joint_positions()
    wbc.GetInputPort("body_state").FixValue(context, body.to_vector())
    wbc.GetInputPort("body_reference").FixValue(context, np.r_[0, 0, 0.33, np.zeros(9)])
    wbc.GetInputPort("joint_position").FixValue(context, q)
    wbc.GetInputPort("joint_velocity").FixValue(context, np.zeros(18))
    wbc.GetInputPort("foot_reference").FixValue(context, np.zeros(54))
    rhythm = GaitRhythm(legs={leg: LegRhythm() for leg in robot.leg_names})
    wbc.GetInputPort("rhythm").FixValue(context, AbstractValue.Make(rhythm))

    # A healthy solve first: the robot standing on six feet.
    good = wbc.EvalUniquePeriodicDiscreteUpdate(context)
    tau_good = good.get_vector(0).get_value().copy()
    assert WbcStatus(good.get_vector(1).get_value()).solved == 1.0
    context.SetDiscreteState(good)
    # Torques hold the robot: they match the static stance feed-forward's scale.
    assert 1.0 < np.abs(tau_good).max() < 20.0

    wbc._solvers = [FailingSolver()] * (len(robot.leg_names) + 1)
    first = wbc.EvalUniquePeriodicDiscreteUpdate(context)
    np.testing.assert_allclose(first.get_vector(0).get_value(), tau_good)  # held
    status = WbcStatus(first.get_vector(1).get_value())
    assert status.solved == 0 and status.failed_solves == 1 and status.consecutive_failures == 1
    context.SetDiscreteState(first)
    second = wbc.EvalUniquePeriodicDiscreteUpdate(context)
    status = WbcStatus(second.get_vector(1).get_value())
    # Still the last good torques: what to do about it is the supervisor's call.
    assert status.failed_solves == 2 and status.consecutive_failures == 2
    np.testing.assert_allclose(second.get_vector(0).get_value(), tau_good)

    # A NaN input is a failed tick too, never an exception.
    wbc._solvers = [FailingSolver()] * (len(robot.leg_names) + 1)
    wbc.GetInputPort("joint_velocity").FixValue(context, np.full(18, np.nan))
    third = wbc.EvalUniquePeriodicDiscreteUpdate(context)
    assert np.all(np.isfinite(third.get_vector(0).get_value()))


def test_rhythm_copies_share_no_leg_either_may_edit():
    """GaitRhythm.copy is copy-on-write: an edit through edit_leg never reaches another
    rhythm, whichever of the two is edited."""
    legs = ("FR", "BL")
    a = GaitRhythm(legs={leg: LegRhythm() for leg in legs})
    b = a.copy()
    b.edit_leg("FR").progress = 0.1
    assert a.legs["FR"].progress == 0.0
    c = b.copy()
    b.edit_leg("FR").progress = 0.9
    assert c.legs["FR"].progress == 0.1 and a.legs["FR"].progress == 0.0
    assert b.legs["BL"] is a.legs["BL"]  # unedited legs stay shared
