"""The two-segment quartic Bezier swing curve of the paper's eq. (1).

Nine control nodes N1..N9 (here rows 0..8 of a 9x3 array); the first segment uses
N1..N5, the second N5..N9, so the junction node N5 is shared. Both segments run on the
same time scaling: r = 2t/T_sw on the first half, 2t/T_sw - 1 on the second.

Position, velocity and acceleration at any t are linear in the nodes: each is
``weights(t, order) @ nodes`` with a 9-vector of weights, which is what makes the
boundary and continuity conditions of eq. (8) linear constraints. The weights are plain
numpy; the nodes may be floats or AutoDiffXd.
"""

from __future__ import annotations

import math

import numpy as np

NUM_NODES = 9
DEGREE = 4
JUNCTION = 4  # index of the shared node N5


def _bernstein(n: int, k: int, r: float) -> float:
    if k < 0 or k > n:
        return 0.0
    return math.comb(n, k) * (1.0 - r) ** (n - k) * r**k


def _bernstein_derivative(n: int, k: int, r: float, order: int) -> float:
    """d^order/dr^order of the Bernstein basis polynomial B_{k,n}(r)."""
    if order == 0:
        return _bernstein(n, k, r)
    return n * (
        _bernstein_derivative(n - 1, k - 1, r, order - 1)
        - _bernstein_derivative(n - 1, k, r, order - 1)
    )


def _power_coefficients(order: int) -> np.ndarray:
    """C with d^order B_{k,4}/dr^order (r) = (C @ [1, r, r^2, r^3, r^4])[k]: the
    Bernstein derivatives as polynomials in r, for evaluation without recursion."""
    n = DEGREE + 1
    # Sample each derivative at n points and solve for its power coefficients (exact for
    # polynomials of degree <= 4).
    r = np.linspace(0.0, 1.0, n)
    vandermonde = np.vander(r, n, increasing=True)
    values = np.array([[_bernstein_derivative(DEGREE, k, ri, order) for ri in r] for k in range(n)])
    return np.linalg.solve(vandermonde, values.T).T


_COEFFICIENTS = tuple(_power_coefficients(order) for order in range(3))
"""The power coefficients of position, velocity and acceleration weights (r units)."""


def segment_and_rhythm(t: float, duration: float) -> tuple[int, float]:
    """(sigma, r): the segment (0 or 1) and its rhythm r in [0, 1] at time t, eq. (1)."""
    s = min(max(t / duration, 0.0), 1.0)
    if s < 0.5:
        return 0, 2.0 * s
    return 1, 2.0 * s - 1.0


def weights(t: float, duration: float, order: int = 0) -> np.ndarray:
    """w such that d^order p / dt^order (t) = w @ nodes, for the 9 nodes."""
    sigma, r = segment_and_rhythm(t, duration)
    first = JUNCTION * sigma
    w = np.zeros(NUM_NODES)
    scale = (2.0 / duration) ** order  # dr/dt = 2 / T_sw on both segments
    if order < len(_COEFFICIENTS):
        powers = np.array([1.0, r, r * r, r * r * r, r * r * r * r])
        w[first : first + DEGREE + 1] = (_COEFFICIENTS[order] @ powers) * scale
        return w
    for k in range(DEGREE + 1):
        w[first + k] = _bernstein_derivative(DEGREE, k, r, order) * scale
    return w


def weights_at_junction(duration: float, order: int, side: int) -> np.ndarray:
    """Weights at t = T_sw/2 from the first (side 0, r = 1) or second (side 1, r = 0)
    segment: used for the continuity condition at the junction."""
    w = np.zeros(NUM_NODES)
    first, r = (0, 1.0) if side == 0 else (JUNCTION, 0.0)
    scale = (2.0 / duration) ** order
    for k in range(DEGREE + 1):
        w[first + k] = _bernstein_derivative(DEGREE, k, r, order) * scale
    return w


class TwoSegmentBezier:
    """A swing curve: nodes (9 x 3, LCS) over the swing time ``duration``."""

    def __init__(self, nodes, duration: float):
        nodes = np.asarray(nodes)
        if nodes.shape != (NUM_NODES, 3):
            raise ValueError(f"a two-segment quartic Bezier needs 9 x 3 nodes, got {nodes.shape}")
        if not duration > 0:
            raise ValueError(f"swing time {duration} must be > 0")
        self.nodes = nodes
        self.duration = float(duration)
        # Per segment, the power-basis coefficients of position, velocity and
        # acceleration side by side (5 x 9, time derivatives scaled in): evaluate() is
        # then one small product per tick, the swing planner's hot path.
        self._power = []
        for sigma in (0, 1):
            segment = nodes[JUNCTION * sigma : JUNCTION * sigma + DEGREE + 1]
            blocks = [
                _COEFFICIENTS[order].T @ segment * (2.0 / self.duration) ** order
                for order in range(3)
            ]
            self._power.append(np.hstack(blocks))
        self.start = self.position(0.0)
        self.end = self.position(self.duration)

    def position(self, t: float):
        return weights(t, self.duration, 0) @ self.nodes

    def velocity(self, t: float):
        return weights(t, self.duration, 1) @ self.nodes

    def acceleration(self, t: float):
        return weights(t, self.duration, 2) @ self.nodes

    def evaluate(self, t: float):
        """(position, velocity, acceleration) at t."""
        sigma, r = segment_and_rhythm(t, self.duration)
        r2 = r * r
        values = np.array([1.0, r, r2, r2 * r, r2 * r2]) @ self._power[sigma]
        return values[0:3], values[3:6], values[6:9]
