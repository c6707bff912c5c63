"""Online use of module B: the period and duty for the commanded speed."""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import BasicVector

from smartgait.cycle.table import PeriodDutyTable
from smartgait.cycle.walking_cost import STANCE_MARGIN
from smartgait.robot.description import RobotDescription
from smartgait.timing import TimedLeafSystem

STROKE_DIRECTIONS = 72
STROKE_MARGIN = STANCE_MARGIN
"""The stroke keeps the same margin inside the reach as the walking cost that made the
table, so straight walking at the table's own pairs is never capped."""


def stance_stroke_limits(
    robot: RobotDescription, body_height: float | None = None
) -> dict[str, np.ndarray]:
    """leg -> the longest stance stroke [m] centred on the nominal foothold, for each of
    STROKE_DIRECTIONS horizontal directions of the foot's motion (in the BCS), the body at
    ``body_height`` [m] (default: the nominal standing height)."""
    limits = {}
    nominal = robot.standing_feet_lcs(body_height)
    for leg in robot.leg_names:
        kin, p0 = robot.legs[leg], nominal[leg]
        strokes = np.zeros(STROKE_DIRECTIONS)
        for k, angle in enumerate(np.linspace(0, 2 * np.pi, STROKE_DIRECTIONS, endpoint=False)):
            u = np.array([np.cos(angle), np.sin(angle), 0.0])
            low, high = 0.0, 1.0
            for _ in range(30):  # bisection on the stroke length
                mid = 0.5 * (low + high)
                ends = (p0 + 0.5 * mid * u, p0 - 0.5 * mid * u)
                if all(kin.in_workspace(e, STROKE_MARGIN) for e in ends):
                    low = mid
                else:
                    high = mid
            strokes[k] = low
        limits[leg] = strokes
    return limits


def turning_radius(robot: RobotDescription) -> float:
    """Mean distance of the nominal footholds from the body centre: a yaw rate w moves
    the feet like a translation of w times this (the paper's equivalent translation)."""
    return float(np.mean([np.hypot(*xy) for xy in robot.params.standing.footprint.values()]))


class PeriodDutySchedule(TimedLeafSystem):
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
    smoothly, and the scheduler changes rates only. Last, the stance time is capped so that
    every foot's stroke (its speed over the ground, turning included, times the stance
    time) fits its leg's reach in that direction (``max_stance_time``); a cap shortens
    the period, keeps the duty, and raises ``clamped``.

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
        self._strokes = stance_stroke_limits(robot)
        self._footholds = robot.params.standing.footprint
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

    def max_stance_time(self, command) -> float:
        """The longest stance whose stroke fits every leg at this command: the table's
        pairs are for straight walking, and a command that also turns or goes diagonally
        moves some feet faster or in a shorter-reaching direction."""
        vx, vy, wz = np.nan_to_num(np.asarray(command, float))
        longest = np.inf
        for leg, strokes in self._strokes.items():
            x, y = self._footholds[leg]
            foot = np.array([vx - wz * y, vy + wz * x])  # the foot's speed over the ground
            speed = float(np.hypot(*foot))
            if speed < 1e-6:
                continue
            angle = np.arctan2(foot[1], foot[0]) % (2 * np.pi)
            k = angle / (2 * np.pi) * len(strokes)
            i = int(k) % len(strokes)
            frac = k - int(k)
            stroke = (1 - frac) * strokes[i] + frac * strokes[(i + 1) % len(strokes)]
            longest = min(longest, stroke / speed)
        return longest

    def _lookup(self, context):
        command = self._command.Eval(context)
        target = self._target.Eval(context)
        current = self.equivalent_speed(command)
        aimed = self.equivalent_speed(target)
        speed, share = max(current, aimed)
        period, duty, clamped = self._table.at(speed, share)
        longest = min(self.max_stance_time(command), self.max_stance_time(target))
        if duty * period > longest:  # shorten the period, keep the duty
            period, clamped = longest / duty, True
        return period, duty, clamped

    def _calc(self, context, output) -> None:
        period, duty, _ = self._lookup(context)
        output.SetFromVector([period, duty])

    def _calc_clamped(self, context, output) -> None:
        output.SetFromVector([float(self._lookup(context)[2])])
