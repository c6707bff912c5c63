"""The benchmark's per-system tick timers: self time per system, nothing when inactive."""

from __future__ import annotations

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import BasicVector, DiagramBuilder, LeafSystem

from smartgait import timing
from smartgait.timing import SystemTimers, TimedLeafSystem

PERIOD = 0.002


class FakeClock:
    """Stands in for time.perf_counter: the systems below advance it by fixed costs."""

    now = 0.0

    def __call__(self) -> float:
        return self.now


class Upstream(TimedLeafSystem):
    """An output that costs 2 'ms' to compute."""

    def __init__(self, clock):
        super().__init__()
        self.set_name("upstream")

        def calc(context, output):
            clock.now += 0.002
            output.SetFromVector([1.0])

        self.DeclareVectorOutputPort("y", BasicVector(1), calc)


class Downstream(TimedLeafSystem):
    """A periodic update that costs 1 'ms' itself and evaluates the upstream output."""

    def __init__(self, clock):
        super().__init__()
        self.set_name("downstream")
        self._u = self.DeclareVectorInputPort("u", 1)
        self.DeclareDiscreteState(1)

        def update(context, state):
            clock.now += 0.001
            self._u.Eval(context)

        self.DeclarePeriodicDiscreteUpdateEvent(PERIOD, 0.0, update)


def build(clock):
    builder = DiagramBuilder()
    up = builder.AddSystem(Upstream(clock))
    down = builder.AddSystem(Downstream(clock))
    builder.Connect(up.get_output_port(), down.get_input_port())
    return builder.Build()


def test_each_system_gets_its_own_time_per_tick(monkeypatch):
    clock = FakeClock()
    monkeypatch.setattr(timing.time, "perf_counter", clock)
    with SystemTimers(PERIOD) as timers:
        diagram = build(clock)
    Simulator(diagram).AdvanceTo(10 * PERIOD - 1e-9)
    per_tick = timers.per_tick()
    assert len(per_tick["downstream"]) == 10
    # Downstream's update pays for the upstream calculation inside it, but is charged
    # only its own millisecond; the controller's total is both.
    np.testing.assert_allclose(per_tick["downstream"], 0.001)
    np.testing.assert_allclose(per_tick["upstream"], 0.002)
    np.testing.assert_allclose(per_tick["controller"], 0.003)
    assert timers.per_tick(start_time=5 * PERIOD)["controller"].size == 5


class Sensor(LeafSystem):
    """An untimed output (a simulated sensor of the station) that costs 3 'ms'."""

    def __init__(self, clock):
        super().__init__()

        def calc(context, output):
            clock.now += 0.003
            output.SetFromVector([1.0])

        self.DeclareVectorOutputPort("y", BasicVector(1), calc)


def test_inputs_computed_outside_the_timed_systems_count_for_nobody(monkeypatch):
    clock = FakeClock()
    monkeypatch.setattr(timing.time, "perf_counter", clock)
    with SystemTimers(PERIOD) as timers:
        builder = DiagramBuilder()
        sensor = builder.AddSystem(Sensor(clock))
        down = builder.AddSystem(Downstream(clock))
        builder.Connect(sensor.get_output_port(), down.get_input_port())
        Simulator(builder.Build()).AdvanceTo(10 * PERIOD - 1e-9)
    per_tick = timers.per_tick()
    np.testing.assert_allclose(per_tick["downstream"], 0.001)
    np.testing.assert_allclose(per_tick["controller"], 0.001)


def test_nothing_is_timed_outside_an_active_block(monkeypatch):
    calls = []
    monkeypatch.setattr(timing.time, "perf_counter", lambda: calls.append(1) or 0.0)
    diagram = build(FakeClock())
    Simulator(diagram).AdvanceTo(5 * PERIOD)
    assert calls == []  # no wrapper was installed: no cost in normal runs
