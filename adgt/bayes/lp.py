"""The linear programs of the typed game's bounds: one sparse form, three backends.

``"simplex"`` (default) is HiGHS's dual simplex through highspy, with no modelling layer;
``"clarabel"`` and ``"highs"`` are the same LP as a cvxpy problem. Every answer goes through
the certificates of :mod:`adgt.bayes.bounds` and :mod:`adgt.bayes.backup`, which accept any
solution, optimal or not, so the backends agree to the LP solvers' accuracy and are all proved.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from ..errors import OptionError

__all__ = ["BACKENDS", "LinearProgram", "LPBuilder", "solve_lp"]

#: Linear-program backends of the backups.
BACKENDS = ("simplex", "clarabel", "highs")
#: HiGHS's dual simplex with tight tolerances first; where it reports an error (degenerate or
#: badly scaled LPs), its default choice and then its interior point method: the certificates
#: accept any solution, optimal or not.
_HIGHS_TRIES = (
    {"solver": "simplex", "simplex_strategy": 1, "primal_feasibility_tolerance": 1e-10,
     "dual_feasibility_tolerance": 1e-10},
    {"solver": "choose"},
    {"solver": "ipm"},
)


def _highs(lp: LinearProgram) -> tuple[NDArray[np.float64], NDArray[np.float64]] | None:
    """``lp`` by HiGHS (highspy, no modelling layer): the primal solution and the
    multipliers (>= 0) of the inequality rows, or None."""
    import highspy

    A = sp.vstack([lp.A_ub, lp.A_eq], format="csr")
    model = highspy.HighsLp()
    model.num_col_, model.num_row_ = lp.c.size, A.shape[0]
    model.col_cost_ = lp.c
    model.col_lower_ = np.where(np.isinf(lp.lb), -highspy.kHighsInf, lp.lb)
    model.col_upper_ = np.full(lp.c.size, highspy.kHighsInf)
    m_ub = lp.A_ub.shape[0]
    model.row_lower_ = np.concatenate([np.full(m_ub, -highspy.kHighsInf), lp.b_eq])
    model.row_upper_ = np.concatenate([lp.b_ub, lp.b_eq])
    model.a_matrix_.format_ = highspy.MatrixFormat.kRowwise
    model.a_matrix_.start_ = A.indptr.astype(np.int32)
    model.a_matrix_.index_ = A.indices.astype(np.int32)
    model.a_matrix_.value_ = A.data
    for options in _HIGHS_TRIES:
        h = highspy.Highs()
        h.setOptionValue("output_flag", False)
        for key, value in options.items():
            h.setOptionValue(key, value)
        h.passModel(model)
        h.run()
        if h.getModelStatus() == highspy.HighsModelStatus.kOptimal:
            sol = h.getSolution()
            x = np.asarray(sol.col_value, dtype=np.float64)
            duals = -np.asarray(sol.row_dual, dtype=np.float64)[:m_ub]
            return x, np.maximum(duals, 0.0)
    return None


@dataclass
class LinearProgram:
    """min c.x subject to A_ub x <= b_ub, A_eq x = b_eq, x >= lb."""

    c: NDArray[np.float64]
    A_ub: sp.csr_matrix
    b_ub: NDArray[np.float64]
    A_eq: sp.csr_matrix
    b_eq: NDArray[np.float64]
    lb: NDArray[np.float64]


def solve_lp(lp: LinearProgram, backend: str
             ) -> tuple[NDArray[np.float64], NDArray[np.float64]] | None:
    """A primal solution of ``lp`` and the multipliers (>= 0) of its inequality rows, with the
    named backend, or None if it failed."""
    if backend == "simplex":
        return _highs(lp)
    if backend in ("clarabel", "highs"):
        import cvxpy as cp

        x = cp.Variable(lp.c.size)
        cons = []
        ub = None
        if lp.A_ub.shape[0]:
            ub = lp.A_ub @ x <= lp.b_ub
            cons.append(ub)
        if lp.A_eq.shape[0]:
            cons.append(lp.A_eq @ x == lp.b_eq)
        fin = np.isfinite(lp.lb)
        if fin.any():
            cons.append(x[np.flatnonzero(fin)] >= lp.lb[fin])
        prob = cp.Problem(cp.Minimize(lp.c @ x), cons)
        try:
            prob.solve(solver=cp.CLARABEL if backend == "clarabel" else cp.HIGHS)
        except cp.error.SolverError:
            return None
        if prob.status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) or x.value is None:
            return None
        duals = np.zeros(0) if ub is None else np.maximum(np.asarray(ub.dual_value), 0.0)
        return np.asarray(x.value, dtype=np.float64), duals
    raise OptionError(f"backend: unknown {backend!r} (choose from {', '.join(BACKENDS)})")


class LPBuilder:
    """Columns and rows of a sparse LP, appended as they are made (rows as index and value
    arrays, each row's pieces concatenated when the LP is made)."""

    def __init__(self) -> None:
        self.n = 0
        self.lb: list[NDArray[np.float64]] = []
        self.ub: list[tuple[list, list, float]] = []
        self.eq: list[tuple[list, list, float]] = []

    def var(self, count: int = 1, lb: float = 0.0) -> int:
        start = self.n
        self.n += count
        self.lb.append(np.full(count, lb))
        return start

    def row(self, rows: list, cols, vals, rhs: float) -> int:
        """Append a row (its pieces: lists of index and value arrays); returns its index."""
        rows.append((list(cols), list(vals), rhs))
        return len(rows) - 1

    def lp(self, c: NDArray[np.float64]) -> LinearProgram:
        def mat(rows):
            if not rows:
                return sp.csr_matrix((0, self.n)), np.zeros(0)
            cols = [np.concatenate([np.atleast_1d(np.asarray(x, dtype=np.int64)) for x in r[0]])
                    for r in rows]
            vals = [np.concatenate([np.atleast_1d(np.asarray(x, dtype=np.float64))
                                    for x in r[1]]) for r in rows]
            lens = np.array([x.size for x in cols])
            ptr = np.concatenate([[0], np.cumsum(lens)])
            A = sp.csr_matrix((np.concatenate(vals), np.concatenate(cols), ptr),
                              shape=(len(rows), self.n))
            A.sum_duplicates()
            return A, np.array([r[2] for r in rows], dtype=np.float64)

        A_ub, b_ub = mat(self.ub)
        A_eq, b_eq = mat(self.eq)
        return LinearProgram(c, A_ub, b_ub, A_eq, b_eq, np.concatenate(self.lb))


