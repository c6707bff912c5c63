"""J_sw of each leg's next swing, from module A's library, for all legs in one pass.

``SwingLibrary.swing_cost`` interpolates one leg in a Python loop over the 16 corners of
its cell (about 0.3 ms a leg); the adaptor needs all six every decision, so the same
multilinear interpolation runs here on (legs, corners) arrays. As there, corners whose
optimization failed are left out and the rest renormalized. A query outside the
library's grid is clamped to it, and the call says so (the adaptor counts it): the
cost of a swing a little outside the grid is near its edge's, and the decision must go
on.
"""

from __future__ import annotations

import itertools

import numpy as np


class SwingCostTable:
    """Vectorized J_sw(vx, vy, T_sw, duty) per leg.

    Args:
        axes: the four grid axes (vx, vy, swing_time, duty), increasing.
        cost: (solved legs, *grid) J_sw per cell.
        success: same shape, bool: the cell's optimization succeeded.
        rows: (legs,) the solved leg whose cells each leg uses.
        mirrored: (legs,) bool: that leg is the solved one mirrored (vy flips sign).

    Raises:
        ValueError: shapes that do not agree, naming them.
    """

    def __init__(self, axes, cost, success, rows, mirrored):
        self.axes = [np.asarray(a, float) for a in axes]
        self.cost = np.asarray(cost, float)
        self.success = np.asarray(success, bool)
        grid = tuple(len(a) for a in self.axes)
        if len(self.axes) != 4 or any(n < 2 for n in grid):
            raise ValueError(f"axes of lengths {grid}: need 4 axes of >= 2 values")
        if self.cost.shape[1:] != grid or self.success.shape != self.cost.shape:
            raise ValueError(
                f"cost {self.cost.shape} and success {self.success.shape} must be "
                f"(solved legs, {', '.join(map(str, grid))})"
            )
        self.rows = np.asarray(rows, int)
        self.flip = np.where(np.asarray(mirrored, bool), -1.0, 1.0)
        self._lower = np.array([a[0] for a in self.axes])
        self._upper = np.array([a[-1] for a in self.axes])
        self._corners = np.array(list(itertools.product((0, 1), repeat=4)))  # (16, 4)
        # A leg whose every neighbouring cell failed: the median of its solved cells.
        self._fallback = np.array(
            [
                np.median(self.cost[r][self.success[r]]) if self.success[r].any() else 0.0
                for r in self.rows
            ]
        )

    @staticmethod
    def from_library(library, leg_names) -> SwingCostTable:
        """From a loaded ``smartgait.swing.library.SwingLibrary``."""
        solved = list(library.metadata["solved_legs"])
        source = dict(library.metadata["leg_source"])
        rows = [solved.index(source[leg]) for leg in leg_names]
        mirrored = [source[leg] != leg for leg in leg_names]
        return SwingCostTable(library.axes, library.cost, library.success, rows, mirrored)

    def __call__(self, vx: float, vy: float, swing_time, duty: float):
        """((legs,) J_sw, clamped): each leg's swing cost at its swing time, and whether
        any query left the grid (it was clamped to it)."""
        swing_time = np.asarray(swing_time, float)
        legs = len(self.rows)
        query = np.empty((legs, 4))
        query[:, 0] = vx
        query[:, 1] = vy * self.flip
        query[:, 2] = swing_time
        query[:, 3] = duty
        clipped = np.clip(query, self._lower, self._upper)
        clamped = bool(np.any(np.abs(clipped - query) > 1e-9))
        index = np.empty((legs, 4), int)
        fraction = np.empty((legs, 4))
        for k, axis in enumerate(self.axes):  # four axes, not a loop over legs
            i = np.clip(np.searchsorted(axis, clipped[:, k]) - 1, 0, len(axis) - 2)
            index[:, k] = i
            fraction[:, k] = (clipped[:, k] - axis[i]) / (axis[i + 1] - axis[i])
        corner = index[:, None, :] + self._corners[None]  # (legs, 16, 4)
        weight = np.prod(
            np.where(self._corners[None] == 1, fraction[:, None, :], 1.0 - fraction[:, None, :]),
            axis=2,
        )
        key = (self.rows[:, None], corner[..., 0], corner[..., 1], corner[..., 2], corner[..., 3])
        weight = weight * self.success[key]
        covered = weight.sum(axis=1)
        total = (weight * np.where(self.success[key], self.cost[key], 0.0)).sum(axis=1)
        value = np.where(covered > 1e-9, total / np.maximum(covered, 1e-12), self._fallback)
        return value, clamped
