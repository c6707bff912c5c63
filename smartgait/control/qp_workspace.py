"""A persistent OSQP workspace for a QP whose sparsity never changes, only its values.

    minimize 1/2 x' P x + q' x   subject to   lower <= A x <= upper

OSQP is set up once, with the union of every nonzero the problem can have; each solve
writes the new values in place (``update``), so it repeats neither the allocation nor
the symbolic analysis of the KKT system, and warm-starts from the previous solution.
Through MathematicalProgram every solve did both, which was most of a 2 ms control tick.
"""

from __future__ import annotations

import numpy as np
import osqp
import scipy.sparse as sparse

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
