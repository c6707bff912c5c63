"""The controller's terrain knowledge: where a foot may not land.

The scenario declares which terrain the controller knows (``terrain.trench.known``); the
map is built from that declaration alone, the same way in simulation and on the robot,
and it is all the scheduler and the Gait Adaptor learn of the terrain. A known trench
becomes a forbidden strip: its gap widened by ``GaitConfig.foothold_margin`` on each side
(the paper's virtual safety margin, 0.05 m), over the platforms' length. The ground
beyond the platforms' far edges (``extent`` away) is not mapped: no walk reaches it.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from smartgait.scenario import Terrain

EDGE_CLEARANCE = 1e-4
"""A foothold moved out of a forbidden strip lands at least this far [m] past its edge,
so that rounding never puts it back on the line."""
LANDING_CLEARANCE = 0.02
"""[m] How far past a forbidden strip's edge a foothold moved out of it lands where the
leg reaches that far (else as far as it reaches: EXIT_CLEARANCES). A foot lands within
about 1 cm of its plan in the body estimate's frame, and that frame drifts from the
ground's by 1-2 cm over a few metres of walking (leg odometry): with exits on the edge,
each forward crossing of the 0.25 m trench put 4-9 feet inside its virtual margins, all
within 11 mm of the edge; with 2 cm, 0-4 per clean crossing over 16 seeded starts. An
earlier 1 cm with no fall-back to the edge crossed from fewer starts and left as many in
the margins; 3 cm with the fall-back did not lower them further (README, Module C)."""
EXIT_CLEARANCES = (LANDING_CLEARANCE, 0.015, 0.01, 0.005, EDGE_CLEARANCE)
"""The clearances a planner tries exits at, in order: every exit at the first, in every
way it may step, before any at the next (FootholdPlanner). So an exit lands as far past
the edge as the leg reaches, up to LANDING_CLEARANCE, in 5 mm steps. With only
LANDING_CLEARANCE and then the edge, an exit the leg could not reach 2 cm past went on
the edge even where it reached 1.5 cm, and the estimate's drift put the foot inside.
Over 16 seeded starts each way of the 0.25 m trench the touch-downs in the virtual
margins of the runs that neither fell nor failed a solve fell from 19 to 10 backing (16
such runs each) and from 30 to 11 forward (12 each); from no start that both ran
cleanly were there more (README, Module C)."""


@dataclasses.dataclass(frozen=True)
class ForbiddenStrip:
    """A rectangle of the ground (WCS, horizontal) no foot may land in: ``half_width``
    [m] either side of the line through ``center`` along ``heading`` + pi/2 (so
    ``heading`` is the direction one crosses it in, as a trench's), ``half_length`` [m]
    along that line."""

    center: tuple[float, float]
    heading: float
    half_width: float
    half_length: float

    def __post_init__(self):
        for name in ("half_width", "half_length"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"ForbiddenStrip.{name} = {value}: must be finite and > 0 [m]")
        if not (len(self.center) == 2 and all(math.isfinite(v) for v in self.center)):
            raise ValueError(f"ForbiddenStrip.center = {self.center}: must be 2 finite values")
        if not math.isfinite(self.heading):
            raise ValueError(f"ForbiddenStrip.heading = {self.heading}: must be finite [rad]")

    def local(self, x: float, y: float) -> tuple[float, float]:
        """(across, along): the point's coordinates in the strip's frame [m]."""
        c, s = math.cos(self.heading), math.sin(self.heading)
        dx, dy = x - self.center[0], y - self.center[1]
        return c * dx + s * dy, -s * dx + c * dy

    def contains(self, x: float, y: float) -> bool:
        across, along = self.local(x, y)
        return abs(across) < self.half_width and abs(along) < self.half_length

    def distance(self, x: float, y: float) -> float:
        """[m] From (x, y) to the nearest point of the strip (0 inside it)."""
        across, along = self.local(x, y)
        return math.hypot(
            max(abs(across) - self.half_width, 0.0), max(abs(along) - self.half_length, 0.0)
        )

    def exits(
        self, x: float, y: float, clearance: float = EDGE_CLEARANCE
    ) -> list[tuple[float, float]]:
        """The two points ``clearance`` [m] outside the strip straight across it from
        (x, y), the nearer edge's first."""
        across, along = self.local(x, y)
        c, s = math.cos(self.heading), math.sin(self.heading)
        side = 1.0 if across >= 0.0 else -1.0  # the nearer edge's side
        targets = (side * (self.half_width + clearance), -side * (self.half_width + clearance))
        return [(x + (target - across) * c, y + (target - across) * s) for target in targets]


class FootholdMap:
    """Forbidden foothold regions (WCS, horizontal): a foot's centre may not touch down
    inside any of them.

    ``allowed`` is the scalar test the scheduler runs per planned foothold; ``allowed_xy``
    the same over an array of points (the adaptor's batch of predicted footholds).
    """

    def __init__(self, strips: tuple[ForbiddenStrip, ...] = ()):
        self.strips = tuple(strips)
        # Every strip as arrays, for the batch test.
        self._centers = np.array([s.center for s in self.strips], float).reshape(-1, 2)
        self._axes = np.array(
            [(math.cos(s.heading), math.sin(s.heading)) for s in self.strips], float
        ).reshape(-1, 2)
        self._half = np.array([(s.half_width, s.half_length) for s in self.strips], float).reshape(
            -1, 2
        )

    @staticmethod
    def from_terrain(terrain: Terrain, margin: float) -> FootholdMap:
        """The map of the terrain the scenario declares as known to the controller, each
        forbidden region widened by ``margin`` [m] on each side."""
        if not (math.isfinite(margin) and margin >= 0):
            raise ValueError(f"foothold margin = {margin}: must be finite and >= 0 [m]")
        strips = []
        trench = terrain.trench
        if trench is not None and trench.known:
            strips.append(
                ForbiddenStrip(
                    center=(float(trench.center[0]), float(trench.center[1])),
                    heading=float(trench.heading),
                    half_width=0.5 * trench.width + margin,
                    half_length=0.5 * trench.extent,
                )
            )
        return FootholdMap(tuple(strips))

    def __bool__(self) -> bool:
        return bool(self.strips)

    def allowed(self, x: float, y: float) -> bool:
        """Whether (x, y) may be a foothold: never a point that is not finite."""
        if not (math.isfinite(x) and math.isfinite(y)):
            return False
        return not any(strip.contains(x, y) for strip in self.strips)

    def allowed_xy(self, xy: np.ndarray) -> np.ndarray:
        """Whether each point of ``xy`` (..., 2) may be a foothold: bool array (...)."""
        xy = np.asarray(xy, float)
        finite = np.isfinite(xy).all(axis=-1)
        if not self.strips:
            return finite
        d = xy[..., None, :] - self._centers  # (..., strips, 2)
        across = d[..., 0] * self._axes[:, 0] + d[..., 1] * self._axes[:, 1]
        along = -d[..., 0] * self._axes[:, 1] + d[..., 1] * self._axes[:, 0]
        inside = (np.abs(across) < self._half[:, 0]) & (np.abs(along) < self._half[:, 1])
        return ~inside.any(axis=-1) & finite

    def distance(self, x: float, y: float) -> float:
        """[m] From (x, y) to the nearest forbidden region (0 inside one, infinite with
        none; a point that is not finite: infinite)."""
        if not (math.isfinite(x) and math.isfinite(y)):
            return math.inf
        return min((strip.distance(x, y) for strip in self.strips), default=math.inf)

    def nearest_allowed(
        self, x: float, y: float, clearance: float = EDGE_CLEARANCE
    ) -> list[tuple[float, float]]:
        """Allowed points near (x, y), the nearest first: (x, y) itself if allowed, else
        the exits ``clearance`` [m] across every strip that holds it (those that land in
        no other)."""
        if not (math.isfinite(x) and math.isfinite(y)):
            return []
        if self.allowed(x, y):
            return [(x, y)]
        candidates = [
            p for strip in self.strips if strip.contains(x, y) for p in strip.exits(x, y, clearance)
        ]
        candidates.sort(key=lambda p: (p[0] - x) ** 2 + (p[1] - y) ** 2)
        return [p for p in candidates if self.allowed(*p)]
