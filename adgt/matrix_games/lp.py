"""The cvxpy backends: each matrix game as one LP, solved by Clarabel or HiGHS.

Blue's LP for a payoff matrix :math:`\\mathcal Q \\in \\mathbb R^{m \\times n}` is

.. math:: \\min_{v, y} v \\quad\\text{s.t.}\\quad \\mathcal Q y \\le v\\mathbf 1,\\;
          \\mathbf 1^T y = 1,\\; y \\ge 0,

and red's strategy x is the dual of the first constraint (no second LP). Each LP is a cvxpy
problem with a DPP parameter for the payoffs, compiled once per shape and re-solved with
Clarabel (tight tolerances) or HiGHS. When a backend fails or reports an inaccurate solution
the game is retried with the other one (:func:`solve_with_fallback`) before a
:class:`~adgt.errors.SolverError` naming the state is raised.
"""

from __future__ import annotations

import warnings

import numpy as np
from numpy.typing import NDArray

from ..errors import OptionError, SolverError
from .solution import CVXPY_SOLVERS, OPTIMAL, OPTIMAL_INACCURATE, MatrixGameSolution, certify

__all__ = ["CvxpyGameSolver", "solve_with_fallback", "CLARABEL_OPTIONS", "HIGHS_OPTIONS"]

#: Clarabel's default tolerances (1e-8) leave stage errors of ~5e-7 on n ~ 1000 games;
#: these let the value bracket close at 1e-7 relative and below.
CLARABEL_OPTIONS = {"tol_gap_abs": 1e-11, "tol_gap_rel": 1e-11, "tol_feas": 1e-11,
                    "tol_ktratio": 1e-9, "max_iter": 400}
HIGHS_OPTIONS: dict = {}

_PROB_TOL = 1e-9  # entries below this are dropped from reported supports
_HIGHS_QUIET = False


def _silence_highs_banner() -> None:
    """HiGHS prints a copyright banner on stdout when first created; it would corrupt
    ``--json`` output, so the first instance is created with stdout closed at the fd level."""
    global _HIGHS_QUIET
    if _HIGHS_QUIET:
        return
    import os
    import sys

    import highspy

    sys.stdout.flush()
    saved = os.dup(1)
    null = os.open(os.devnull, os.O_WRONLY)
    os.dup2(null, 1)
    try:
        highspy.Highs()
    finally:
        sys.stdout.flush()
        os.dup2(saved, 1)
        os.close(saved)
        os.close(null)
    _HIGHS_QUIET = True


def _clean_simplex(p: NDArray[np.float64]) -> NDArray[np.float64]:
    """Clip round-off negatives and renormalise; raise if ``p`` is not near a distribution."""
    p = np.asarray(p, dtype=np.float64)
    if not np.all(np.isfinite(p)) or p.min(initial=0.0) < -1e-6 or abs(p.sum() - 1.0) > 1e-6:
        raise SolverError(f"solver returned a non-probability vector (min {p.min():.3g}, "
                          f"sum {p.sum():.9g})")
    p = np.where(p < _PROB_TOL * 1e-3, 0.0, p)
    return p / p.sum()


def _bucket(n: int) -> int:
    b = 4
    while b < n:
        b *= 2
    return b


class CvxpyGameSolver:
    """Solve matrix games as cvxpy problems, compiled once per (padded) shape.

    Columns are padded to a power of two by repeating the first column; duplicate columns do not
    change the value, and their probability mass is folded back. This keeps the number of
    compiled problems small (a 4-robot game has hundreds of distinct action counts).

    Parameters
    ----------
    solver : {"clarabel", "highs"}
    """

    def __init__(self, solver: str = "clarabel") -> None:
        import cvxpy as cp

        if solver not in CVXPY_SOLVERS:
            raise OptionError(f"solver: unknown cvxpy solver {solver!r}; choose one of "
                              f"{', '.join(CVXPY_SOLVERS)}")
        name = {"clarabel": "CLARABEL", "highs": "HIGHS"}[solver]
        if name not in cp.installed_solvers():
            raise OptionError(f"solver: {name} is not installed (installed: "
                              f"{', '.join(cp.installed_solvers())})")
        if solver == "highs":
            _silence_highs_banner()
        self.solver = solver
        self._cp = cp
        self._name = name
        self._options = CLARABEL_OPTIONS if solver == "clarabel" else HIGHS_OPTIONS
        self._cache: dict[tuple[int, int], tuple] = {}
        self.num_solves = 0

    def _problem(self, m: int, n: int):
        key = (m, n)
        if key not in self._cache:
            cp = self._cp
            A = cp.Parameter((m, n))
            y = cp.Variable(n)
            v = cp.Variable()
            cons = [A @ y <= v, cp.sum(y) == 1, y >= 0]
            self._cache[key] = (cp.Problem(cp.Minimize(v), cons), A, y, cons[0])
        return self._cache[key]

    def solve(self, Q: NDArray[np.float64]) -> MatrixGameSolution:
        """Solve one game; the strategies are cleaned to the simplex and certified."""
        Q = np.asarray(Q, dtype=np.float64)
        m, n = Q.shape
        if m == 1 or n == 1:
            return _trivial(Q)
        nb = _bucket(n)
        # shift/scale for conditioning: the game is invariant (affinely) under this map
        lo, hi = float(Q.min()), float(Q.max())
        scale = hi - lo if hi > lo else 1.0
        Qs = (Q - lo) / scale
        if nb > n:
            Qs = np.concatenate([Qs, np.repeat(Qs[:, :1], nb - n, axis=1)], axis=1)
        prob, A, y, con = self._problem(m, nb)
        A.value = Qs
        status = None
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                prob.solve(solver=self._name, **self._options)
            status = prob.status
        except Exception as exc:  # noqa: BLE001 - any solver crash becomes a SolverError
            raise SolverError(f"{self._name} failed: {exc}") from None
        finally:
            self.num_solves += 1
        if status not in (OPTIMAL, OPTIMAL_INACCURATE) or y.value is None \
                or con.dual_value is None:
            raise SolverError(f"{self._name} returned status {status!r}")
        yv = np.asarray(y.value, dtype=np.float64).copy()
        if nb > n:
            yv[0] += yv[n:].sum()
            yv = yv[:n]
        x = _clean_simplex(np.asarray(con.dual_value, dtype=np.float64).ravel())
        yv = _clean_simplex(yv)
        return certify(Q, x, yv, status)


def _trivial(Q: NDArray[np.float64]) -> MatrixGameSolution:
    m, n = Q.shape
    x = np.zeros(m)
    y = np.zeros(n)
    if m == 1:
        y[int(np.argmin(Q[0]))] = 1.0
        x[0] = 1.0
    else:
        x[int(np.argmax(Q[:, 0]))] = 1.0
        y[0] = 1.0
    return certify(Q, x, y, OPTIMAL)


def _other(solver: str) -> str:
    return "highs" if solver == "clarabel" else "clarabel"


_LP_CACHE: dict[str, CvxpyGameSolver] = {}


def solve_with_fallback(Q: NDArray[np.float64], solver: str = "clarabel", *,
                        where: str = "", solvers: dict | None = None) -> MatrixGameSolution:
    """Solve one game with a cvxpy backend; on failure or inaccuracy retry with the other one.

    Parameters
    ----------
    Q : ndarray, shape (m, n)
    solver : {"clarabel", "highs"}
        The backend tried first.
    where : str
        The state the game belongs to, for the error message.
    solvers : dict, optional
        Cache of :class:`CvxpyGameSolver` per backend name (compiled problems are reused).

    Returns
    -------
    MatrixGameSolution
        Strategies are always probability vectors; ``status`` is ``"optimal_inaccurate"`` only
        when both backends were inaccurate (the one with the smaller certificate gap is kept).

    Raises
    ------
    SolverError
        When both backends fail, naming ``where``.
    """
    cache = _LP_CACHE if solvers is None else solvers
    errors: list[str] = []
    best: MatrixGameSolution | None = None
    for name in (solver, _other(solver)):
        try:
            lp = cache.get(name)
            if lp is None:
                lp = cache[name] = CvxpyGameSolver(name)
            sol = lp.solve(Q)
        except (SolverError, OptionError) as exc:
            errors.append(f"{name}: {exc}")
            continue
        if sol.status == OPTIMAL:
            return sol
        errors.append(f"{name}: status {sol.status}")
        if best is None or sol.gap < best.gap:
            best = sol
    if best is not None:
        return best
    place = f" at {where}" if where else ""
    raise SolverError(f"stage game{place} could not be solved (shape {Q.shape}): "
                      + "; ".join(errors))
