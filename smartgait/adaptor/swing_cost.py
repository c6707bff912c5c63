"""J_sw of each leg's next swing, from module A's library, for all legs in one pass.

``SwingLibrary.swing_cost`` interpolates one leg in a Python loop over the 16 corners of
its cell (about 0.3 ms a leg); the adaptor needs all six every decision, so the same
multilinear interpolation runs here compiled (numba), all legs in one call. As there,
corners whose optimization failed are left out and the rest renormalized. A query
outside the library's grid is clamped to it, and the call says so (the adaptor counts
it): the cost of a swing a little outside the grid is near its edge's, and the decision
must go on.
"""

from __future__ import annotations

import itertools

import numpy as np

from smartgait.adaptor.compiled import compiled
from smartgait.adaptor.pairwise_sum import pairwise_sum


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
        # Every axis padded to one length with +inf: one comparison finds all four cells.
        longest = max(grid)
        self._padded = np.full((4, longest + 1), np.inf)
        for k, axis in enumerate(self.axes):
            self._padded[k, : len(axis)] = axis
        self._last_cell = np.array(grid) - 2
        # The table flattened: a corner is one index, a cell's 16 corners fixed offsets.
        strides = np.array(self.cost.strides[1:]) // self.cost.itemsize
        self._leg_offset = self.rows * (self.cost.strides[0] // self.cost.itemsize)
        corners = np.array(list(itertools.product((0, 1), repeat=4)))  # (16, 4)
        self._corner_offset = corners @ strides
        self._strides = strides
        self._corners = corners.astype(bool)
        self._flat_cost = np.where(self.success, self.cost, 0.0).ravel()
        self._flat_success = self.success.astype(float).ravel()
        # A leg whose every neighbouring cell failed: the median of its solved cells.
        self._fallback = np.array(
            [
                np.median(self.cost[r][self.success[r]]) if self.success[r].any() else 0.0
                for r in self.rows
            ]
        )
        # Compiled (or loaded from the cache) now, so no decision waits on the compiler.
        self(*self._lower[:2], np.full(len(self.rows), self._lower[2]), self._lower[3])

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
        legs = len(self.rows)
        query = np.empty((legs, 4))
        query[:, 0] = vx
        query[:, 1] = vy * self.flip
        query[:, 2] = swing_time
        query[:, 3] = duty
        value = np.empty(legs)
        clamped = _interpolate(
            query,
            self._lower,
            self._upper,
            self._padded,
            self._last_cell,
            self._leg_offset,
            self._strides,
            self._corners,
            self._corner_offset,
            self._flat_cost,
            self._flat_success,
            self._fallback,
            value,
        )
        return value, bool(clamped)


@compiled
def _interpolate(
    query,
    lower,
    upper,
    padded,
    last_cell,
    leg_offset,
    strides,
    corners,
    corner_offset,
    flat_cost,
    flat_success,
    fallback,
    out,
):
    """The multilinear interpolation of every query row (legs, 4) into ``out`` (legs,);
    returns whether any was clamped to the grid. Compiled: as numpy arrays over the legs
    and corners it took about 20 array operations, a sixth of a decision's sample; the
    arithmetic and numpy's summation order are kept, so the values are the same."""
    legs, axes = query.shape
    corner_count = corners.shape[0]
    fraction = np.empty(axes)
    weight = np.empty(corner_count)
    weighted = np.empty(corner_count)
    clamped = False
    for leg in range(legs):
        base = leg_offset[leg]
        for axis in range(axes):
            value = query[leg, axis]
            clipped = min(max(value, lower[axis]), upper[axis])
            clamped = clamped or abs(clipped - value) > 1e-9
            # The cell: the interior knots at or below the query (the padding is +inf).
            cell = 0
            for knot in range(1, padded.shape[1]):
                cell += clipped >= padded[axis, knot]
            cell = min(cell, last_cell[axis])
            low, high = padded[axis, cell], padded[axis, cell + 1]
            fraction[axis] = (clipped - low) / (high - low)
            base += cell * strides[axis]
        # Corner weights: the product over the axes of f or 1 - f; failed corners out.
        for corner in range(corner_count):
            product = 1.0
            for axis in range(axes):
                f = fraction[axis]
                product *= f if corners[corner, axis] else 1.0 - f
            index = base + corner_offset[corner]
            weight[corner] = product * flat_success[index]
            weighted[corner] = weight[corner] * flat_cost[index]
        covered = pairwise_sum(weight)
        total = pairwise_sum(weighted)
        out[leg] = total / max(covered, 1e-12) if covered > 1e-9 else fallback[leg]
    return clamped
