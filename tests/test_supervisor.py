"""The supervisor's mode machine on its own, driven by scripted inputs: every hand-over on
a reported state, and the holes a fault-injection probe found in its predecessor."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from smartgait.control.supervisor import (
    HOLD_BEFORE_WALKING,
    ControllerMode,
    ModeCause,
    Supervisor,
)
from smartgait.hardware.link import LinkFault
from smartgait.joint_command import PD_BLOCKS, split_pd
from smartgait.messages import StandUpStatus, SupervisorStatus, WbcStatus
from smartgait.scenario import SafetyConfig, ScenarioError, load_scenario

N = 18
PERIOD = 0.002
WBC_TORQUE, STANDUP_TORQUE, STANDUP_KP, KD = 3.0, 7.0, 150.0, 2.5
Mode = ControllerMode
FLAGS = ("walk_enable", "stand", "wbc_active", "standup_active", "walking_reset")


@dataclasses.dataclass
class Inputs:
    """Each input as a function of time (defaults: a healthy robot, standing up at 0.3 s)."""

    fault: object = lambda t: 0.0
    fresh: object = lambda t: 1.0
    holding: object = lambda t: float(t >= 0.3)
    gyro: object = lambda t: 0.0
    wbc_solved: object = lambda t: 1.0
    wbc_torque: object = lambda t: WBC_TORQUE
    standup_torque: object = lambda t: STANDUP_TORQUE
    standup_kp: object = lambda t: STANDUP_KP


@dataclasses.dataclass
class Tick:
    t: float
    mode: ControllerMode
    torque: float
    kp: float
    kd: float
    status: SupervisorStatus
    flags: dict


def run(inputs: Inputs, duration: float, config: SafetyConfig | None = None) -> list[Tick]:
    """The supervisor alone, its inputs set before every control tick."""
    builder = DiagramBuilder()
    supervisor = builder.AddSystem(
        Supervisor(np.full(N, 20.0), PERIOD, config or SafetyConfig(), KD)
    )
    sizes = {
        "station_fault": 1,
        "command_fresh": 1,
        "imu_angular_velocity": 3,
        "wbc_torque": N,
        "wbc_status": len(WbcStatus.get_fields()),
        "standup_torque": N,
        "standup_pd": PD_BLOCKS * N,
        "standup_status": len(StandUpStatus.get_fields()),
    }
    sources = {}
    for name, size in sizes.items():
        sources[name] = builder.AddSystem(ConstantVectorSource(np.zeros(size)))
        builder.Connect(sources[name].get_output_port(), supervisor.GetInputPort(name))
    diagram = builder.Build()
    simulator = Simulator(diagram)
    root = simulator.get_mutable_context()
    own = supervisor.GetMyContextFromRoot(root)

    def set_inputs(t):
        wbc = WbcStatus.Zero()
        wbc.solved = inputs.wbc_solved(t)
        wbc.consecutive_failures = 0.0 if wbc.solved else failures[0] + 1
        failures[0] = wbc.consecutive_failures
        standup = StandUpStatus.Zero()
        standup.holding = inputs.holding(t)
        # The stand-up answers a restart the tick after the supervisor asks for it.
        standup.restarts_answered = restands[0]
        values = {
            "station_fault": [inputs.fault(t)],
            "command_fresh": [inputs.fresh(t)],
            "imu_angular_velocity": [0.0, 0.0, inputs.gyro(t)],
            "wbc_torque": np.full(N, inputs.wbc_torque(t)),
            "wbc_status": wbc[:],
            "standup_torque": np.full(N, inputs.standup_torque(t)),
            "standup_pd": np.concatenate(
                [np.zeros(2 * N), np.full(N, inputs.standup_kp(t)), np.full(N, 1.0)]
            ),
            "standup_status": standup[:],
        }
        for name, value in values.items():
            source = sources[name]
            source.get_mutable_source_value(source.GetMyMutableContextFromRoot(root)).set_value(
                np.asarray(value, float)
            )

    failures = [0.0]
    restands = [0.0]
    history = []
    t = 0.0
    while t < duration - 1e-9:
        set_inputs(t)
        simulator.AdvanceTo(t + PERIOD)
        t = root.get_time()
        torque = supervisor.GetOutputPort("joint_torque_commanded").Eval(own)
        _, _, kp, kd = split_pd(supervisor.GetOutputPort("joint_pd_commanded").Eval(own), N)
        status = SupervisorStatus(supervisor.GetOutputPort("status").Eval(own).copy())
        flags = {name: supervisor.GetOutputPort(name).Eval(own)[0] for name in FLAGS}
        mode = Mode(int(status.mode))
        restands[0] = status.restands
        history.append(Tick(t, mode, float(torque[0]), kp[0], kd[0], status, flags))
    return history


def first(history, mode, after=0.0):
    return next(tick.t for tick in history if tick.mode == mode and tick.t >= after)


def modes(history):
    return {tick.mode for tick in history}


def entries(history, mode):
    """How many times the machine entered ``mode``."""
    return sum(1 for a, b in zip(history, history[1:], strict=False) if b.mode == mode != a.mode)


def test_start_up_hands_over_when_the_stance_holds_and_walks_after_resume_delay():
    config = SafetyConfig()
    history = run(Inputs(), 1.5)
    assert history[0].mode == Mode.STANDING_UP and history[0].torque == STANDUP_TORQUE
    # Holding from 0.3 s, the body still and the WBC solving: hand-over 0.2 s later...
    assert first(history, Mode.STAND_STILL) == pytest.approx(0.3 + HOLD_BEFORE_WALKING, abs=0.005)
    # ...then walking once healthy for resume_delay, under the WBC's torques.
    walking = first(history, Mode.WALKING)
    assert walking == pytest.approx(0.5 + config.resume_delay, abs=0.005)
    assert history[-1].mode == Mode.WALKING and history[-1].torque == WBC_TORQUE
    assert history[-1].status.safety_events == 0  # a hand-over is not a safety event
    # Who works when: the WBC from the moment the stance holds (so it has solved before
    # it takes the joints), the stand-up until it has handed over; walking only walking.
    for tick in history:
        assert tick.flags["wbc_active"] == float(tick.t > 0.3 + PERIOD)
        assert tick.flags["standup_active"] == float(tick.mode == Mode.STANDING_UP)
        assert tick.flags["walk_enable"] == float(tick.mode == Mode.WALKING)
        assert tick.flags["stand"] == 1.0 - tick.flags["walk_enable"]
    assert history[-1].flags["walking_reset"] == 1.0  # odometry restarts at the hand-over


def test_a_late_stand_up_hands_over_late_and_a_moving_body_not_at_all():
    late = run(Inputs(holding=lambda t: float(t >= 2.0)), 3.0)
    assert first(late, Mode.STAND_STILL) == pytest.approx(2.2, abs=0.005)
    # The body still rocking (0.5 rad/s): no hand-over; at standup_timeout, damping.
    config = SafetyConfig(standup_timeout=1.0)
    rocking = run(Inputs(gyro=lambda t: 0.5), 1.5, config)
    assert Mode.STAND_STILL not in modes(rocking)
    assert first(rocking, Mode.DAMPING) == pytest.approx(1.0, abs=0.005)
    assert rocking[-1].status.cause == ModeCause.STANDUP_TIMEOUT
    # The WBC not solving: no hand-over either.
    unsolved = run(Inputs(wbc_solved=lambda t: 0.0), 1.5)
    assert modes(unsolved) == {Mode.STANDING_UP}


def test_fault_stands_still_then_damps_then_stands_up_again_and_walks():
    config = SafetyConfig()
    stale = LinkFault.STALE_STATE
    history = run(Inputs(fault=lambda t: stale if 2.0 <= t < 2.3 else 0.0), 4.5)
    assert first(history, Mode.STAND_STILL, after=2.0) == pytest.approx(2.0, abs=0.005)
    assert first(history, Mode.DAMPING) == pytest.approx(2.0 + config.damping_delay, abs=0.005)
    # Healthy from 2.3 s; resume_delay later the stand-up runs again...
    recovering = first(history, Mode.RECOVERING)
    assert recovering == pytest.approx(2.3 + config.resume_delay, abs=0.005)
    # ...and, the stance held (the input says so throughout) and still, back to walking.
    assert history[-1].mode == Mode.WALKING
    command = {tick.mode: (tick.torque, tick.kp, tick.kd) for tick in history}
    assert command[Mode.DAMPING] == (0.0, 0.0, KD)  # damping on the drives: no torque
    assert command[Mode.RECOVERING] == (STANDUP_TORQUE, STANDUP_KP, 1.0)  # the stand-up's
    assert command[Mode.STAND_STILL] == command[Mode.WALKING] == (WBC_TORQUE, 0.0, 0.0)
    status = history[-1].status
    assert status.restands == 1 and status.safety_events == 2  # STAND_STILL, DAMPING
    damping = next(tick for tick in history if tick.mode == Mode.DAMPING)
    assert damping.status.fault_code == stale
    assert damping.status.cause == ModeCause.STATION_FAULT


def test_short_fault_only_stands_still_flicker_adds_up_stale_command_never_damps():
    malformed = LinkFault.MALFORMED_STATE
    short = run(Inputs(fault=lambda t: malformed if 1.5 <= t < 1.55 else 0.0), 2.5)
    assert Mode.DAMPING not in modes(short) and short[-1].mode == Mode.WALKING
    # A noisy line: 20 ms of fault every 30 ms adds up to damping.
    flicker = run(Inputs(fault=lambda t: malformed if t > 1.5 and t % 0.03 < 0.02 else 0.0), 2.5)
    assert Mode.DAMPING in modes(flicker)
    stale = run(Inputs(fresh=lambda t: float(t < 1.5)), 3.0)
    assert Mode.DAMPING not in modes(stale)
    assert first(stale, Mode.STAND_STILL, after=1.5) == pytest.approx(1.5, abs=0.005)
    assert stale[-1].mode == Mode.STAND_STILL
    assert stale[-1].status.cause == ModeCause.STALE_COMMAND


def test_a_long_fault_is_not_remembered_after_it_ends():
    """Its predecessor counted a 3 s fault up to 3 s of fault time, then re-entered damping
    five times with the fault gone."""
    history = run(Inputs(fault=lambda t: LinkFault.STALE_STATE if 1.5 <= t < 4.5 else 0.0), 7.0)
    assert entries(history, Mode.DAMPING) == 1
    assert history[-1].mode == Mode.WALKING
    recovered = first(history, Mode.RECOVERING)
    assert recovered == pytest.approx(4.5 + SafetyConfig().resume_delay, abs=0.005)
    assert all(tick.mode != Mode.DAMPING for tick in history if tick.t >= recovered)


def test_damping_delay_of_zero_is_refused():
    with pytest.raises(ScenarioError, match=r"safety.damping_delay = 0.0: must be at least"):
        load_scenario(text="safety: {damping_delay: 0.0}")
    with pytest.raises(ValueError, match=r"safety.damping_delay = 0.0"):
        Supervisor(np.full(N, 20.0), PERIOD, SafetyConfig(damping_delay=0.0), KD)


@pytest.mark.parametrize(
    "source, after",
    [
        ("standup_torque", Mode.DAMPING),
        ("standup_kp", Mode.DAMPING),
        ("wbc_torque", Mode.WBC_FALLBACK),
    ],
)
def test_a_nonfinite_command_never_leaves_and_hands_the_joints_on(source, after):
    """NaN from the owner of the joints: damping goes out instead, and the joints pass
    on (from the stand-up to damping, from the WBC to the stand-up's hold)."""
    # (halfway between ticks: the first tick whose input is NaN is unambiguous)
    nan_from = 0.0 if source.startswith("standup") else 1.5 + 0.5 * PERIOD
    history = run(Inputs(**{source: lambda t: np.nan if t >= nan_from else 1.0}), 2.0)
    for tick in history:
        assert np.isfinite(tick.torque) and np.isfinite(tick.kp) and np.isfinite(tick.kd)
    first_bad = next(tick for tick in history if tick.t > nan_from + PERIOD)
    # From its first tick: damping, or already the next owner's command (this harness's
    # inputs reach the mode machine in the same tick; in the controller, a tick later).
    next_owner = (STANDUP_TORQUE, STANDUP_KP, 1.0) if after == Mode.WBC_FALLBACK else None
    assert (first_bad.torque, first_bad.kp, first_bad.kd) in ((0.0, 0.0, KD), next_owner)
    change = next(tick for tick in history if tick.mode == after)
    assert change.t <= first_bad.t + PERIOD
    assert change.status.cause == ModeCause.NONFINITE_COMMAND
    assert history[-1].status.nonfinite_torques > 0


def test_a_re_stand_damps_until_the_stand_up_has_begun_its_new_plan():
    """Until the stand-up sees the restart, its output is the old plan's (the stance, at
    full stiffness, for a robot lying on the ground): damping goes out instead."""
    history = run(Inputs(fault=lambda t: LinkFault.STALE_STATE if 1.5 <= t < 1.7 else 0.0), 3.0)
    recovering = [tick for tick in history if tick.mode == Mode.RECOVERING]
    assert (recovering[0].torque, recovering[0].kp, recovering[0].kd) == (0.0, 0.0, KD)
    assert all(tick.torque == STANDUP_TORQUE for tick in recovering[1:])
    assert recovering[0].status.nonfinite_torques == 0  # by design, not a bad command


def test_the_hand_over_needs_a_wbc_that_solved_every_tick_of_the_hold():
    flaky = run(Inputs(wbc_solved=lambda t: float(round(t / PERIOD) % 2 == 0)), 1.5)
    assert modes(flaky) == {Mode.STANDING_UP}


def test_failed_solves_fall_back_to_the_standup_hold_and_come_back_standing_still():
    config = SafetyConfig()
    failing = lambda t: 0.0 if 1.5 <= t < 1.7 else 1.0  # noqa: E731
    history = run(Inputs(wbc_solved=failing), 3.0)
    # One failed tick: still the WBC's (held) torques; two: the stand-up's hold.
    fallback = first(history, Mode.WBC_FALLBACK)
    assert fallback == pytest.approx(1.5 + PERIOD, abs=0.0025)
    assert all(t.torque == STANDUP_TORQUE for t in history if t.mode == Mode.WBC_FALLBACK)
    # The stand-up computes from the first failed solve on, so its hold is fresh.
    woken = next(tick.t for tick in history if tick.t > 1.0 and tick.flags["standup_active"])
    assert woken < fallback
    # Solving again: standing still under the WBC, then walking after resume_delay.
    back = first(history, Mode.STAND_STILL, after=fallback)
    assert back == pytest.approx(1.7, abs=0.005)
    assert first(history, Mode.WALKING, after=back) == pytest.approx(
        1.7 + config.resume_delay, abs=0.005
    )
    assert history[-1].status.safety_events == 1


def test_a_re_stand_that_never_holds_times_out_and_the_restands_are_bounded():
    config = SafetyConfig(standup_timeout=0.5, max_restands=2)
    history = run(
        Inputs(
            fault=lambda t: LinkFault.STALE_STATE if 1.5 <= t < 1.7 else 0.0,
            holding=lambda t: float(t < 1.5),
        ),
        6.0,
        config,
    )
    assert entries(history, Mode.RECOVERING) == 2
    assert history[-1].mode == Mode.DAMPING  # two re-stands failed: an operator's call
    assert history[-1].status.restands == 2
    assert history[-1].status.cause == ModeCause.STANDUP_TIMEOUT
