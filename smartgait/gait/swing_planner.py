"""The Swing Planner: reference position, velocity and acceleration of every foot."""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem

from smartgait.gait.scheduler import GaitRhythm
from smartgait.gait.swing_trajectories import SWING_FAMILIES, swing_reference

FOOT_REFERENCE_SIZE = 9
"""Per leg: position (3), velocity (3), acceleration (3), WCS."""


class SwingPlanner(LeafSystem):
    """Foot references from the gait rhythm and a swing-curve family.

    A swinging leg follows the family's curve from its lift-off point to its planned
    touch-down point (paper eq. 10 maps LCS curves to the WCS; the baseline families are
    defined directly in the WCS, see swing_trajectories). A stance leg's reference is its
    foothold, at rest. Output: legs in the robot's order, 9 numbers each.

    ::

                        +--------------+
        rhythm -------->| SwingPlanner |--> foot_reference (9 x legs)
                        +--------------+
    """

    def __init__(self, leg_names, kind: str, step_height: float):
        super().__init__()
        self.set_name("swing_planner")
        if kind not in SWING_FAMILIES:
            raise ValueError(
                f"swing trajectory {kind!r} is unknown (known: {', '.join(SWING_FAMILIES)})"
            )
        self._legs = tuple(leg_names)
        self._kind = kind
        self._height = step_height
        self._rhythm = self.DeclareAbstractInputPort("rhythm", AbstractValue.Make(GaitRhythm()))
        self.DeclareVectorOutputPort(
            "foot_reference", BasicVector(FOOT_REFERENCE_SIZE * len(self._legs)), self._calc
        )

    def _calc(self, context, output) -> None:
        rhythm: GaitRhythm = self._rhythm.Eval(context)
        out = np.zeros(FOOT_REFERENCE_SIZE * len(self._legs))
        for i, leg in enumerate(self._legs):
            leg_rhythm = rhythm.legs[leg]
            block = slice(FOOT_REFERENCE_SIZE * i, FOOT_REFERENCE_SIZE * (i + 1))
            if leg_rhythm.swinging:
                p, v, a = swing_reference(
                    self._kind,
                    leg_rhythm.lift_off_position,
                    leg_rhythm.touch_down_position,
                    leg_rhythm.swing_duration,
                    leg_rhythm.progress,
                    self._height,
                )
                out[block] = np.concatenate([p, v, a])
            else:
                out[block] = np.concatenate([leg_rhythm.touch_down_position, np.zeros(6)])
        output.SetFromVector(out)
