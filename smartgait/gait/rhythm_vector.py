"""The gait rhythm as a plain vector, for loggers and plots."""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector

from smartgait.gait.scheduler import GaitRhythm
from smartgait.timing import TimedLeafSystem


class RhythmToVector(TimedLeafSystem):
    """[swinging flag per leg, swing progress per leg, period, duty].

    ::

                      +----------------+
        rhythm ------>| RhythmToVector |--> rhythm_vector (2 x legs + 2)
                      +----------------+
    """

    def __init__(self, leg_names):
        super().__init__()
        self.set_name("rhythm_to_vector")
        self._legs = tuple(leg_names)
        self._rhythm = self.DeclareAbstractInputPort("rhythm", AbstractValue.Make(GaitRhythm()))
        self.DeclareVectorOutputPort(
            "rhythm_vector", BasicVector(2 * len(self._legs) + 2), self._calc
        )

    def _calc(self, context, output) -> None:
        rhythm: GaitRhythm = self._rhythm.Eval(context)
        swinging = [float(rhythm.legs[leg].swinging) if rhythm.legs else 0.0 for leg in self._legs]
        progress = [rhythm.legs[leg].progress if rhythm.legs else 0.0 for leg in self._legs]
        output.SetFromVector(np.array([*swinging, *progress, rhythm.period, rhythm.duty]))
