"""Where a swinging foot touches down: the scheduler's foothold rule, shared with the Gait
Adaptor so that it predicts the footholds the scheduler will plan."""

from __future__ import annotations

import math

import numpy as np

from smartgait.gait.crossing_height import CrossingHeight
from smartgait.gait.foothold_map import EXIT_CLEARANCES, FootholdMap
from smartgait.robot.description import RobotDescription

FOOTHOLD_VELOCITY_GAIN = 0.08
"""Raibert-style correction [s]: a foothold moves this far per m/s of velocity error."""
WORKSPACE_MARGIN = 0.01
"""Planned footholds keep this much [m] inside the leg's reach at both ends of stance."""
TOUCH_DOWN_DEPTH = 0.005
"""Swings aim this far below the ground [m], so the foot meets the ground by the end of
its swing even when it lags its reference, instead of hovering when stance begins."""
CLAMP_SCALES = (1.0, 0.8, 0.6, 0.4, 0.2, 0.0)
"""Shares of the stroke-and-correction offset tried, in order, until the foothold is in
reach (0: the nominal foothold under the hip)."""

SHORT_STEP_STROKES = (1.0, 0.5, 0.0)
"""Shares of the stance stroke an exit from forbidden terrain must stay in reach for,
tried in order, when short steps are allowed (the adaptive gait: it lifts a leg again
when it must; a periodic gait's stance lasts its whole share of the cycle)."""


class FootholdPlanner:
    """A Raibert-style touch-down: the nominal foothold under the hip's predicted position
    at touch-down, plus half the stance stroke, plus a correction proportional to the
    velocity error; then pulled back, if needed, so that the foot stays in the leg's
    workspace over the whole coming stance. With a ``foothold_map`` (the terrain the
    controller knows), a touch-down the map forbids moves straight across the forbidden
    region: to an exit LANDING_CLEARANCE past an edge if the leg reaches one (in reach
    over the whole stance first, then over each of the short steps' shares; at each, the
    nearer edge first), else to one less far past, down to one on an edge
    (EXIT_CLEARANCES), in the same order. The clearance comes first: a 2 cm exit that
    holds only a short step, or lies across the region, wins over a nearer one that
    holds the whole stance. If there is none, the plan says it is not allowed (the
    scheduler then keeps the leg down, or its last plan). The workspace is the leg's at
    the body height the body planner will command at touch-down (``crossing``,
    CrossingHeight.planned: lower beside forbidden ground, where the legs reach further).
    """

    def __init__(
        self,
        robot: RobotDescription,
        foothold_map: FootholdMap | None = None,
        short_steps: bool = False,
    ):
        self.robot = robot
        self.map = foothold_map or FootholdMap()
        self.crossing = CrossingHeight(robot, self.map)
        self.short_step_strokes = SHORT_STEP_STROKES if short_steps else (1.0,)

    def plan(
        self,
        leg: str,
        position: np.ndarray,
        yaw: float,
        velocity: np.ndarray,
        command: np.ndarray,
        remaining: float,
        stance: float,
        height_now: float | None = None,
    ) -> tuple[np.ndarray, bool, bool]:
        """(foothold, clamped, allowed): the touch-down foot centre (WCS) of ``leg`` for
        a body at ``position`` (WCS) heading ``yaw`` [rad] moving at ``velocity`` (WCS,
        estimated), under ``command`` (vx, vy, wz; heading frame), ``remaining`` [s]
        before touch-down and a coming stance of ``stance`` [s]; whether it had to be
        clamped into the workspace; whether the foothold map allows it. The workspace
        is the leg's at the body height the body planner will command at touch-down
        (CrossingHeight.planned from ``height_now``, its target now [m]; None: the height
        at the body's position then).

        Every vector here is horizontal but the body's position, so the arithmetic is on
        scalars (it runs for each swinging leg every tick)."""
        cx, cy, wz = float(command[0]), float(command[1]), float(command[2])
        yaw_td = yaw + wz * remaining
        c, s = math.cos(yaw), math.sin(yaw)
        vcx, vcy = c * cx - s * cy, s * cx + c * cy  # commanded velocity, WCS
        # The hip's foothold at touch-down (the footprint about the predicted body).
        fx, fy = self.robot.params.standing.footprint[leg]
        ct, st = math.cos(yaw_td), math.sin(yaw_td)
        rx, ry = ct * fx - st * fy, st * fx + ct * fy
        nominal_x = float(position[0]) + vcx * remaining + rx
        nominal_y = float(position[1]) + vcy * remaining + ry
        # The foot's ground velocity over the coming stance, and the velocity error.
        vfx, vfy = vcx - wz * ry, vcy + wz * rx
        ox = 0.5 * stance * vfx + FOOTHOLD_VELOCITY_GAIN * (float(velocity[0]) - vcx)
        oy = 0.5 * stance * vfy + FOOTHOLD_VELOCITY_GAIN * (float(velocity[1]) - vcy)
        # Keep the foot reachable at touch-down and at the end of its stance stroke (in
        # the LCS of the body at touch-down, at the height commanded there).
        kin = self.robot.legs[leg]
        hx, hy, hz = self.robot.hip_positions[leg]
        height = self.crossing.planned(nominal_x - rx, nominal_y - ry, height_now, remaining)
        foot_z = self.robot.params.foot_radius - height - hz
        sx = ct * vfx * stance + st * vfy * stance
        sy = -st * vfx * stance + ct * vfy * stance

        def reachable(a: float, b: float, stroke: float = 1.0) -> bool:
            """A foothold (a, b) from the predicted body centre, WCS axes, stays in reach
            at touch-down and at the end of ``stroke`` of the stance stroke."""
            px, py = ct * a + st * b - hx, -st * a + ct * b - hy
            return kin.in_workspace((px, py, foot_z), WORKSPACE_MARGIN) and kin.in_workspace(
                (px - stroke * sx, py - stroke * sy, foot_z), WORKSPACE_MARGIN
            )

        clamped = False
        for scale in CLAMP_SCALES:
            if reachable(rx + scale * ox, ry + scale * oy):
                break
            clamped = True
        x, y = nominal_x + scale * ox, nominal_y + scale * oy
        allowed = math.isfinite(x) and math.isfinite(y)  # a NaN estimate plans nothing
        if allowed and self.map and not self.map.allowed(x, y):
            moved = self._exit(
                x, y, lambda ex, ey, s: reachable(rx + ex - nominal_x, ry + ey - nominal_y, s)
            )
            allowed = moved is not None
            if allowed:
                x, y = moved
        foothold = np.array([x, y, self.robot.params.foot_radius - TOUCH_DOWN_DEPTH])
        return foothold, clamped, allowed

    def _exit(self, x: float, y: float, reachable) -> tuple[float, float] | None:
        """The first exit from the forbidden ground at (x, y) that ``reachable(ex, ey,
        stroke)`` accepts, None if none: at the largest of EXIT_CLEARANCES the leg reaches
        (the landing clearance first, the edge last). At each: one that stays in reach
        over the whole stance; else one that does over the first part of it (a short
        step: the leg steps again sooner, across the region, rather than staying down
        until its far side comes in reach while the foot it stands on leaves its
        reach)."""
        for clearance in EXIT_CLEARANCES:
            exits = self.map.nearest_allowed(x, y, clearance)
            for stroke in self.short_step_strokes:
                for ex, ey in exits:
                    if reachable(ex, ey, stroke):
                        return ex, ey
        return None
