"""Persistent QP workspaces: set up once, updated in place through the solver's own API.

``DaqpWorkspace`` (the whole-body controller's): a small dense strictly convex QP with a
fixed number of variables and constraints, solved by DAQP's dual active-set method,
warm-started from the previous solve's active set. ``QpWorkspace``: a sparse QP in OSQP
(the solver before; the reference in tests and diagrams/wbc_solver_benchmark.py).
"""

from __future__ import annotations

import math

import daqp
import numpy as np
import osqp
import scipy.sparse as sparse

DAQP_SOLVED = 1
"""DAQP's exit flag for an optimal solution (others: infeasible, cycling, iteration
limit, ...; 2 is 'optimal with soft constraints violated', which this QP has none of)."""
DAQP_EQUALITY = 5
"""DAQP's constraint sense for an equality (active and immutable)."""


class DaqpWorkspace:
    """minimize 1/2 x' H x + g' x  subject to  lower <= [I; A] x <= upper, the first
    ``n_eq`` rows of A equalities (lower = upper there).

    ``lower`` and ``upper`` hold the n variable bounds first, then A's m rows (DAQP's
    layout); +-inf marks a missing bound. Every array is read in place at each
    ``solve``: the caller keeps them and overwrites their values between solves.

    DAQP eliminates the equalities before its active-set iterations (``eq_reduction``
    forced on: left to itself it does so only when set up, not after an update, and
    forming the full problem first took 40% longer on the WBC's QPs). Each solve starts
    from the equalities alone (``warm_start=False``: the solution is a function of this
    solve's data only) or from the previous solve's active set.

    The solver is set up here, on a placeholder problem of the same size (H = I, the
    arrays' other values as they are): every solve is then an update of its data, the
    first one too, not a set-up and its allocations in the middle of a run (on the WBC's
    QPs a set-up and solve from cold took 45 us, an update and solve from cold 29 us).
    """

    SETTINGS = {"eq_reduction": 1, "eps_prox": 0.0}
    """eps_prox 0: no proximal iterations, H is positive definite."""

    def __init__(self, H, g, A, lower, upper, n_eq: int, warm_start: bool = False, settings=None):
        self.n, self.m = A.shape[1], A.shape[0]
        for name, array in (("H", H), ("g", g), ("A", A), ("lower", lower), ("upper", upper)):
            if array.dtype != np.float64 or not array.flags.c_contiguous:
                raise ValueError(f"DaqpWorkspace: {name} must be C-contiguous float64")
        bounds = (self.n + self.m,)
        if H.shape != (self.n, self.n) or lower.shape != bounds or upper.shape != bounds:
            raise ValueError(
                f"DaqpWorkspace: H {H.shape}, A {A.shape}, bounds {lower.shape}; need n x n, "
                f"m x n and n + m"
            )
        self._data = (H, g, A, upper, lower)
        self._cold_sense = np.zeros(self.n + self.m, np.intc)
        self._cold_sense[self.n : self.n + n_eq] = DAQP_EQUALITY
        self._model = daqp.Model()
        flag, _ = self._model.setup(np.eye(self.n), g, A, upper, lower, self._cold_sense)
        if flag < 0:
            raise ValueError(f"DaqpWorkspace: DAQP refused the set-up (exit flag {flag})")
        self._model.settings = {**self.SETTINGS, **(settings or {})}
        self.warm_start = warm_start
        self._cold = True

    def solve(self) -> np.ndarray | None:
        """The solution of the problem the arrays hold now, or None if DAQP found none."""
        H, g, A, upper, lower = self._data
        # Without ``sense`` DAQP keeps the previous solve's active set.
        sense = self._cold_sense if self._cold or not self.warm_start else None
        if self._model.update(H=H, f=g, A=A, bupper=upper, blower=lower, sense=sense) < 0:
            self._cold = True  # a singular H or bad data
            return None
        x, _, flag, _ = self._model.solve()
        # A finite sum: every entry finite (or entries too large to be a solution).
        self._cold = flag != DAQP_SOLVED or not math.isfinite(x.sum())
        return None if self._cold else x


DEFAULT_SETTINGS = {
    "eps_abs": 1e-5,
    "eps_rel": 1e-5,
    "max_iter": 4000,
    "polishing": True,
    "verbose": False,
}


class QpWorkspace:
    """The QP with P's and A's nonzeros confined to ``p_pattern`` (n x n, only its upper
    triangle is used) and ``a_pattern`` (m x n); P's diagonal is always in the pattern.

    ``solve`` takes dense P and A (entries outside the patterns must be zero: they are not
    read) and returns the solution, or None when OSQP does not report it solved.
    """

    def __init__(self, p_pattern: np.ndarray, a_pattern: np.ndarray, settings: dict | None = None):
        p_pattern = np.triu(np.asarray(p_pattern, bool) | np.eye(len(p_pattern), dtype=bool))
        a_pattern = np.asarray(a_pattern, bool)
        self.n = p_pattern.shape[0]
        self.m = a_pattern.shape[0]
        if p_pattern.shape != (self.n, self.n) or a_pattern.shape[1] != self.n:
            raise ValueError(
                f"QP patterns: P is {p_pattern.shape}, A is {a_pattern.shape}; need n x n and m x n"
            )
        # Column-major (CSC) order of each pattern's entries: the order OSQP keeps them.
        self._p_index = _csc_order(p_pattern)
        self._a_index = _csc_order(a_pattern)
        # A well-posed placeholder problem for the set-up's factorization; every entry of
        # the patterns is stored explicitly (a zero value keeps its place).
        p_values = np.where(self._p_index[0] == self._p_index[1], 1.0, 0.0)
        self._solver = osqp.OSQP()
        self._solver.setup(
            _csc(p_values, self._p_index, self.n, self.n),
            np.zeros(self.n),
            _csc(np.ones(len(self._a_index[0])), self._a_index, self.m, self.n),
            np.full(self.m, -np.inf),
            np.full(self.m, np.inf),
            **{**DEFAULT_SETTINGS, **(settings or {})},
        )

    def solve(
        self,
        P: np.ndarray,
        q: np.ndarray,
        A: np.ndarray,
        lower: np.ndarray,
        upper: np.ndarray,
        warm_start: np.ndarray | None = None,
    ) -> np.ndarray | None:
        self._solver.update(
            Px=P[self._p_index],
            q=q,
            Ax=A[self._a_index],
            l=lower,
            u=upper,
        )
        if warm_start is not None and np.all(np.isfinite(warm_start)):
            self._solver.warm_start(x=warm_start)
        result = self._solver.solve(raise_error=False)
        if result.info.status_val != osqp.SolverStatus.OSQP_SOLVED:
            return None
        x = np.array(result.x)
        return x if np.all(np.isfinite(x)) else None


def _csc_order(pattern: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(rows, columns) of a pattern's entries, column by column, rows ascending."""
    columns, rows = np.nonzero(pattern.T)
    return rows, columns


def _csc(values, index, m: int, n: int) -> sparse.csc_matrix:
    rows, columns = index
    indptr = np.searchsorted(columns, np.arange(n + 1))
    return sparse.csc_matrix((values, rows, indptr), shape=(m, n))
