"""The body's walking height beside known forbidden ground: lowered so the legs stride
across it.

At LittleStrong's nominal height (0.33 m) a leg's foot reaches 0.16 m ahead of and behind
its nominal foothold (1 cm inside the workspace): a stride spans 0.32 m, less than the
0.35 m forbidden strip of a 0.25 m trench with its 0.05 m margins, and the 0.40 m one of
a 0.30 m trench; only the body's travel during the swing makes up the difference, with
no time to spare. Lower, the legs are less upright and reach further: 0.42 m at 0.30 m,
0.51 m at 0.26 m. So where the controller knows forbidden ground near the body it walks
at the robot's ``poses.standing.crossing_height``, and at the nominal height elsewhere.

The height is a function of the body's horizontal position and the map alone, so the
body planner (which commands it), the scheduler's foothold rule and the Gait Adaptor
(which plan with the legs' reach at it) agree on it without a port between them: each
evaluates it where it needs it (the planner at its reference, the foothold rule at the
body's predicted position at touch-down, the adaptor at the estimate).
"""

from __future__ import annotations

import math

from smartgait.gait.foothold_map import FootholdMap
from smartgait.robot.description import RobotDescription

LOWERING_DISTANCE = 0.3
"""[m] The body goes from the nominal height to the crossing height over this much of its
travel toward forbidden ground (LittleStrong: 7 cm over 0.3 m, a vertical speed of 0.12
m/s at 0.5 m/s), and back up over as much beyond it."""
FEET_AHEAD = 0.25
"""[m] How far beyond the farthest nominal foothold from the body centre a foot may be
planned (half a stance stroke and the velocity correction; LittleStrong's longest half
stroke at the crossing height is 0.25 m): the body is at the crossing height wherever
forbidden ground is closer than the footprint's extent plus this."""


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
