"""The gait rhythm as a plain vector, for loggers and plots."""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector

from smartgait.messages import GaitRhythm, rhythm_vector_view
from smartgait.timing import TimedLeafSystem


class RhythmToVector(TimedLeafSystem):
    """The rhythm as the vector ``rhythm_vector_view(leg_names)`` names: the swinging flag
    and the swing progress of each leg, the period and the duty.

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
        self._view = rhythm_vector_view(self._legs)
        self.DeclareVectorOutputPort(
            "rhythm_vector", BasicVector(len(self._view.get_fields())), self._calc
        )

    def _calc(self, context, output) -> None:
        rhythm: GaitRhythm = self._rhythm.Eval(context)
        swinging = [float(rhythm.legs[leg].swinging) if rhythm.legs else 0.0 for leg in self._legs]
        progress = [rhythm.legs[leg].progress if rhythm.legs else 0.0 for leg in self._legs]
        output.SetFromVector(np.array([*swinging, *progress, rhythm.period, rhythm.duty]))
