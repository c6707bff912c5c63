"""Each controller system's own compute time per control tick (for diagrams/benchmark.py).

Controller systems derive from ``TimedLeafSystem``. While a ``SystemTimers`` is active
(``with SystemTimers(period) as timers:`` around building and running the diagram), every
periodic event and output calculation a system declares is wrapped by a timer that adds
its *self* time to that system's total for the current tick. Self time leaves out the
evaluation of the system's inputs: whatever computes an input counts it (another timed
system, its own; the simulated station's sensor models, nobody: on the robot they are
the link's message decoding). Outside such a block nothing is wrapped: no cost in
normal runs.
"""

from __future__ import annotations

import collections
import time

import numpy as np
from pydrake.systems.framework import InputPort, LeafSystem

_active: SystemTimers | None = None


class SystemTimers:
    """Per-system compute time of every control tick of a run [s]."""

    def __init__(self, period: float):
        self.period = period
        self.ticks: dict[str, collections.defaultdict] = {}
        self._nested: list[float] = []

    def __enter__(self) -> SystemTimers:
        global _active
        if getattr(self, "_restore", None) is not None:
            raise RuntimeError("a SystemTimers is active already; use a new one")
        self._restore = (_active, InputPort.Eval)
        _active = self
        InputPort.Eval = self._timed_eval(self._restore[1])
        return self

    def __exit__(self, *exc) -> None:
        global _active
        _active, InputPort.Eval = self._restore
        self._restore = None

    def _timed_eval(self, evaluate):
        """InputPort.Eval, its time taken out of the timed calculation it runs in."""
        nested = self._nested

        def timed_eval(port, context):
            if not nested:
                return evaluate(port, context)
            start = time.perf_counter()
            nested.append(0.0)
            try:
                return evaluate(port, context)
            finally:
                nested.pop()  # timed systems upstream counted their own time
                nested[-1] += time.perf_counter() - start

        return timed_eval

    def wrap(self, system: str, callback):
        """``callback`` (whose first argument is a Context) timed for ``system``."""
        ticks = self.ticks.setdefault(system, collections.defaultdict(float))
        nested, period = self._nested, self.period

        def timed(context, *args):
            start = time.perf_counter()
            nested.append(0.0)
            try:
                return callback(context, *args)
            finally:
                elapsed = time.perf_counter() - start
                inner = nested.pop()
                if nested:
                    nested[-1] += elapsed
                ticks[round(context.get_time() / period)] += elapsed - inner

        return timed

    def per_tick(self, start_time: float = 0.0) -> dict[str, np.ndarray]:
        """System name -> its time in each control tick from ``start_time`` on [s], and
        ``controller``: all of them together, per tick."""
        first = round(start_time / self.period)
        ticks = sorted({k for times in self.ticks.values() for k in times if k >= first})
        table = {
            name: np.array([times.get(k, 0.0) for k in ticks]) for name, times in self.ticks.items()
        }
        table["controller"] = np.sum(list(table.values()), axis=0) if table else np.zeros(0)
        return table


class TimedLeafSystem(LeafSystem):
    """A LeafSystem whose periodic events and output calculations are timed while a
    SystemTimers is active at its construction (see the module's docstring)."""

    def _timed(self, callback):
        if _active is None:
            return callback
        return _active.wrap(self.get_name() or type(self).__name__, callback)

    def DeclarePeriodicDiscreteUpdateEvent(self, period, offset, update):  # noqa: N802
        return super().DeclarePeriodicDiscreteUpdateEvent(period, offset, self._timed(update))

    def DeclarePeriodicUnrestrictedUpdateEvent(self, period, offset, update):  # noqa: N802
        return super().DeclarePeriodicUnrestrictedUpdateEvent(period, offset, self._timed(update))

    def DeclarePeriodicPublishEvent(self, period, offset, publish):  # noqa: N802
        return super().DeclarePeriodicPublishEvent(period, offset, self._timed(publish))

    def DeclareVectorOutputPort(self, name, model, calc, **kwargs):  # noqa: N802
        return super().DeclareVectorOutputPort(name, model, self._timed(calc), **kwargs)

    def DeclareAbstractOutputPort(self, name, alloc, calc, **kwargs):  # noqa: N802
        return super().DeclareAbstractOutputPort(name, alloc, self._timed(calc), **kwargs)
