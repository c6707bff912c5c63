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

    The speed is |(vx, vy)| plus |yaw rate| x turning_radius, taken as the larger of the
    current command's and the target's; the forward and sideways pairs of the table are
    blended by the command's sideways share |vy| / (|vx| + |vy|) (turning counts as
    forward). The table's pairs assume a constant speed; its
    long stances at low speed would let a leg run out of reach while the robot speeds
    up, so when accelerating the pair for the speed being accelerated to is used (its
    stance is shorter); when slowing down the current speed's pair is used, whose stroke
    only shrinks as the robot slows. Outside the table's speeds the nearest end's pair is
    used (``clamped`` output = 1). The command is rate-limited, so the pair changes
    smoothly, and the scheduler changes rates only.

    ::

                          +--------------------+--> period_duty (2)
        command (3) ----->|                    |
        target (3) ------>| PeriodDutySchedule |
                          +--------------------+--> clamped (1)
    """

    def __init__(self, robot: RobotDescription, table: PeriodDutyTable):
        super().__init__()
        self.set_name("period_duty_schedule")
        self._table = table
        self._radius = turning_radius(robot)
        self._command = self.DeclareVectorInputPort("command", 3)
        self._target = self.DeclareVectorInputPort("target", 3)
        self.DeclareVectorOutputPort("period_duty", BasicVector(2), self._calc)
        self.DeclareVectorOutputPort("clamped", BasicVector(1), self._calc_clamped)

    def equivalent_speed(self, command) -> tuple[float, float]:
        """(speed, sideways share) of a command: |(vx, vy)| + |yaw rate| x radius."""
        vx, vy, wz = np.nan_to_num(np.asarray(command, float))
        speed = float(np.hypot(vx, vy) + abs(wz) * self._radius)
        share = float(abs(vy) / (abs(vx) + abs(vy))) if abs(vx) + abs(vy) > 1e-9 else 0.0
        return speed, share

    def _lookup(self, context):
        current = self.equivalent_speed(self._command.Eval(context))
        target = self.equivalent_speed(self._target.Eval(context))
        speed, share = max(current, target)
        return self._table.at(speed, share)

    def _calc(self, context, output) -> None:
        period, duty, _ = self._lookup(context)
        output.SetFromVector([period, duty])

    def _calc_clamped(self, context, output) -> None:
        output.SetFromVector([float(self._lookup(context)[2])])
