"""The gait rhythm: where every leg is in the gait (the Gait Scheduler's output, read by
the estimator, the swing planner and the WBC), and its plain-vector form for logs."""

from __future__ import annotations

import dataclasses

import numpy as np
from pydrake.common.containers import namedview


def _shallow_copy(obj):
    """A new instance of ``obj``'s class with the same attributes (copy.copy goes through
    the pickling protocol, about ten times slower; the scheduler copies every tick)."""
    copied = object.__new__(type(obj))
    copied.__dict__.update(obj.__dict__)
    return copied


@dataclasses.dataclass
class LegRhythm:
    """One leg's place in the gait.

    Attributes:
        swinging: the leg is in the air.
        progress: swing progress r in [0, 1] (0 in stance).
        swing_duration: T_sw of the current (or last) swing [s].
        lift_off_time: when the current (or last) swing began [s].
        lift_off_position: foot centre at lift-off, WCS [m].
        touch_down_position: planned foot centre at touch-down, WCS [m] (updated every
            tick of a swing from the body's motion; the stance foothold after landing).
        touch_down_time: when the last swing ended [s].
        lift_off_velocity: commanded body (vx, vy) in the heading frame at lift-off.
        lift_off_yaw: body heading at lift-off [rad].
        precise_landing: the swing lands beside known forbidden ground, decided at
            lift-off (False again at touch-down): a library swing finishes its
            horizontal motion earlier, so the foot comes down on its foothold even a
            little low (SwingPlanner; the baseline curves take no notice).
    """

    swinging: bool = False
    progress: float = 0.0
    swing_duration: float = 0.0
    lift_off_time: float = -np.inf
    lift_off_position: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(3))
    touch_down_position: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(3))
    touch_down_time: float = -np.inf
    lift_off_velocity: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(2))
    lift_off_yaw: float = 0.0
    precise_landing: bool = False

    def copy(self) -> LegRhythm:
        copied = _shallow_copy(self)
        copied.lift_off_position = self.lift_off_position.copy()
        copied.touch_down_position = self.touch_down_position.copy()
        copied.lift_off_velocity = self.lift_off_velocity.copy()
        return copied


@dataclasses.dataclass
class GaitRhythm:
    """The gait rhythm: the Gait Scheduler's output, never changed once output (readers
    share it; the scheduler edits a ``copy()``).

    Attributes:
        time: when it was computed [s].
        phase: periodic gait phase in [0, 1).
        period, duty: the gait period [s] and duty in force.
        legs: leg name -> LegRhythm, in the robot's leg order.
        clamped_footholds: footholds pulled back into the leg workspace so far.
        lift_offs: lift-off events so far.
        touch_downs: touch-down events so far.
        refused_lifts: lifts refused because too few legs would have stayed down.
        blocked_lifts: lifts refused because no allowed foothold was in reach (the
            foothold map: known forbidden terrain).
    """

    time: float = 0.0
    phase: float = 0.0
    period: float = 0.7
    duty: float = 0.5
    legs: dict[str, LegRhythm] = dataclasses.field(default_factory=dict)
    clamped_footholds: int = 0
    lift_offs: int = 0
    touch_downs: int = 0
    refused_lifts: int = 0
    blocked_lifts: int = 0
    resets: float = 0.0
    """The estimator resets the footholds were last taken again at."""
    _shared: set = dataclasses.field(default_factory=set, repr=False, compare=False)
    """Legs whose LegRhythm is still the one of the rhythm this was copied from."""

    def copy(self) -> GaitRhythm:
        """A copy to edit (the scheduler's, once per tick). Its legs stay those of this
        rhythm until :meth:`edit_leg` gives one a copy of its own: most legs do not
        change in a tick, and copying all six every tick cost more than the rest."""
        copied = _shallow_copy(self)
        copied.legs = dict(self.legs)
        copied._shared = set(self.legs)
        self._shared = set(self.legs)  # this one must not edit them in place either
        return copied

    def edit_leg(self, leg: str) -> LegRhythm:
        """``leg``'s LegRhythm, made this rhythm's own to change."""
        if leg in self._shared:
            self.legs[leg] = self.legs[leg].copy()
            self._shared.discard(leg)
        return self.legs[leg]

    def __deepcopy__(self, memo) -> GaitRhythm:
        # A rhythm is never changed once the scheduler has stored it (it edits a copy),
        # so the contexts Drake copies every tick may share it: a real deep copy here
        # was a tenth of the controller's time.
        return self

    def stance_mask(self, leg_names) -> np.ndarray:
        return np.array([not self.legs[leg].swinging for leg in leg_names])


RHYTHM_COUNTERS = ("lift_offs", "refused_lifts", "blocked_lifts", "clamped_footholds")
"""The rhythm's event counters, at the end of its plain-vector form."""


def rhythm_vector_view(leg_names):
    """The namedview of the rhythm as a plain vector (the GaitScheduler's ``rhythm_vector``
    output, and its log): ``swinging_<leg>`` (1.0 in the air) per leg, ``progress_<leg>``
    per leg, ``period`` [s] and ``duty``, then the RHYTHM_COUNTERS."""
    legs = tuple(leg_names)
    return namedview(
        "RhythmVector",
        [f"swinging_{leg}" for leg in legs]
        + [f"progress_{leg}" for leg in legs]
        + ["period", "duty", *RHYTHM_COUNTERS],
    )
