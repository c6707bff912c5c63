"""Online use of module B: the period and duty for the commanded speed."""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from smartgait.cycle.table import PeriodDutyTable
from smartgait.robot.description import RobotDescription


def turning_radius(robot: RobotDescription) -> float:
    """Mean distance of the nominal footholds from the body centre: a yaw rate w moves
    the feet like a translation of w times this (the paper's equivalent translation)."""
    return float(np.mean([np.hypot(*xy) for xy in robot.params.standing.footprint.values()]))


class PeriodDutySchedule(LeafSystem):
    """Period and duty from the table at the commanded speed.

    The speed is |(vx, vy)| plus |yaw rate| x turning_radius. Outside the table's speeds
    the nearest end's pair is used (``clamped`` output = 1). The command is already
    rate-limited, so the pair changes smoothly, and the scheduler changes rates only.

    ::

                          +--------------------+--> period_duty (2)
        command (3) ----->| PeriodDutySchedule |
                          +--------------------+--> clamped (1)
    """

    def __init__(self, robot: RobotDescription, table: PeriodDutyTable):
        super().__init__()
        self.set_name("period_duty_schedule")
        self._table = table
        self._radius = turning_radius(robot)
        self._command = self.DeclareVectorInputPort("command", 3)
        self.DeclareVectorOutputPort("period_duty", BasicVector(2), self._calc)
        self.DeclareVectorOutputPort("clamped", BasicVector(1), self._calc_clamped)

    def _lookup(self, context):
        vx, vy, wz = np.nan_to_num(self._command.Eval(context))
        return self._table.at_speed(float(np.hypot(vx, vy) + abs(wz) * self._radius))

    def _calc(self, context, output) -> None:
        period, duty, _ = self._lookup(context)
        output.SetFromVector([period, duty])

    def _calc_clamped(self, context, output) -> None:
        output.SetFromVector([float(self._lookup(context)[2])])
