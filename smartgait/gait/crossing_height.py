"""The body's walking height beside known forbidden ground: lowered so the legs stride
across it.

At LittleStrong's nominal height (0.33 m) a leg's stride spans 0.32 m, 1 cm inside its
workspace (a middle foot reaches 0.16 m ahead of and behind its nominal foothold, a
front one 0.10 m ahead and 0.22 m behind): less than the 0.35 m forbidden strip of a
0.25 m trench with its 0.05 m margins, and the 0.40 m one of a 0.30 m trench; only the
body's travel during the swing makes up the difference, with no time to spare. Lower,
the legs are less upright and reach further: 0.42 m at 0.30 m, 0.51 m at 0.26 m. So
where the controller knows forbidden ground near the body it walks at the robot's
``poses.standing.crossing_height``, and at the nominal height elsewhere.

The height is a function of the body's horizontal position and the map, which the body
planner commands at its reference's position, its target moving at most MAX_HEIGHT_RATE
(a walk that starts beside forbidden ground lowers the body from the stand-up's height;
faster than about 0.64 m/s the blend asks for more). The scheduler's foothold rule and
the Gait Adaptor plan with the legs' reach at the height the planner will command: from
its target now (the scheduler reads the planner's ``body_height``, the adaptor its
``body_reference``), toward the height at the body's position then, at most
MAX_HEIGHT_RATE (``planned``).
"""

from __future__ import annotations

import math

from smartgait.gait.foothold_map import FootholdMap
from smartgait.robot.description import RobotDescription

MAX_HEIGHT_RATE = 0.15
"""[m/s] The body planner's height target moves at most this fast."""
LOWERING_DISTANCE = 0.3
"""[m] The body goes from the nominal height to the crossing height over this much of its
travel toward forbidden ground (LittleStrong: 7 cm over 0.3 m, a vertical speed of 0.12
m/s at 0.5 m/s), and back up over as much beyond it."""
FEET_AHEAD = 0.25
"""[m] How far beyond the farthest nominal foothold from the body centre a foot may be
planned: the body is at the crossing height wherever forbidden ground is closer than the
footprint's extent plus this. (LittleStrong at the crossing height: a middle foot
reaches 0.25 m ahead of or behind its nominal foothold, a front foot 0.19 m ahead and
0.31 m behind, 1 cm inside the workspace; the farthest of them is 0.53 m from the body
centre, inside the 0.60 m this gives.)"""


class CrossingHeight:
    """The commanded body height [m] at a horizontal body position (WCS): the nominal
    standing height far from the map's forbidden regions, the robot's crossing height
    while one lies within the feet's reach of the body centre, and a linear blend over
    LOWERING_DISTANCE in between. With an empty map it is the nominal height everywhere.
    """

    def __init__(self, robot: RobotDescription, foothold_map: FootholdMap | None = None):
        standing = robot.params.standing
        self.nominal = float(standing.body_height)
        self.crossing = float(standing.crossing_height)
        self.map = foothold_map or FootholdMap()
        if self.crossing != self.nominal:
            feet = robot.standing_feet_lcs(self.crossing)
            out = [leg for leg in robot.leg_names if not robot.legs[leg].in_workspace(feet[leg])]
            if out:
                raise ValueError(
                    f"poses.standing.crossing_height = {self.crossing} m: the nominal "
                    f"footholds of {', '.join(out)} are out of reach there"
                )
        extent = max(math.hypot(float(x), float(y)) for x, y in standing.footprint.values())
        self.near = extent + FEET_AHEAD
        """[m] Forbidden ground this close to the body centre: the crossing height."""
        self.far = self.near + LOWERING_DISTANCE
        """[m] ...and at least this far away: the nominal height."""

    def __bool__(self) -> bool:
        """Whether the height ever leaves the nominal one."""
        return bool(self.map) and self.crossing != self.nominal

    def share(self, x: float, y: float) -> float:
        """How far lowered the body is at (x, y): 0 at the nominal height, 1 at the
        crossing height (a position that is not finite: 0)."""
        if not self or not (math.isfinite(x) and math.isfinite(y)):
            return 0.0
        distance = self.map.distance(x, y)
        return min(max((self.far - distance) / (self.far - self.near), 0.0), 1.0)

    def height(self, x: float, y: float) -> float:
        """The body height [m] at (x, y)."""
        return self.nominal + self.share(x, y) * (self.crossing - self.nominal)

    def planned(self, x: float, y: float, now: float | None, ahead: float) -> float:
        """The height [m] the body planner will command ``ahead`` [s] from now, the body
        then at (x, y), its target now ``now`` [m]: the height there, within
        MAX_HEIGHT_RATE of ``now`` (None, not finite or not positive: no target yet, the
        height there)."""
        target = self.height(x, y)
        if now is None or not (math.isfinite(now) and now > 0.0):
            return target
        step = MAX_HEIGHT_RATE * max(ahead, 0.0)
        return min(max(target, now - step), now + step)

    def share_of(self, height: float) -> float:
        """How far lowered a body at ``height`` [m] is: 0 at the nominal height, 1 at the
        crossing height, clipped (not finite: 0)."""
        if not self or not math.isfinite(height):
            return 0.0
        share = (self.nominal - height) / (self.nominal - self.crossing)
        return min(max(share, 0.0), 1.0)
