"""Zero-sum matrix games: red picks a row (maximiser), blue a column (minimiser).

For a payoff matrix :math:`\\mathcal Q \\in \\mathbb R^{m \\times n}` the value is
:math:`\\max_x \\min_y x^T \\mathcal Q y = \\min_y \\max_x x^T \\mathcal Q y`. Blue's LP is

.. math:: \\min_{v, y} v \\quad\\text{s.t.}\\quad \\mathcal Q y \\le v\\mathbf 1,\\;
          \\mathbf 1^T y = 1,\\; y \\ge 0,

and red's strategy x is the dual of the first constraint (no second LP). Each LP is a cvxpy
problem with a DPP parameter for the payoffs, compiled once per shape and re-solved with
Clarabel (tight tolerances) or HiGHS.

Every solution carries a *certificate*: for any mixed x and y,
:math:`\\min_b (x^T\\mathcal Q)_b \\le \\mathrm{val}(\\mathcal Q) \\le \\max_r (\\mathcal Q y)_r`,
so ``gap = max(Q y) - min(x^T Q)`` bounds both players' error, exactly and cheaply in numpy.

Warm start (:class:`BlockSolver`): between sweeps of value iteration most states keep their
equilibrium support. For a square support (R, C) the equilibrium solves two small linear systems;
if the result is non-negative and its certificate closes, it is an exact equilibrium and no LP is
needed. Only the states whose certificate fails go to the LP.

Backends (``solver=``): ``"exact"`` (default) is the vectorised batched simplex of
:mod:`adgt.fast_games`, which solves a whole block of games at once and warm-starts from the
previous optimal bases; ``"clarabel"`` and ``"highs"`` pose each game as a cvxpy problem. When a
cvxpy backend fails or reports an inaccurate solution the game is retried with the other one
(and the exact backend falls back to them) before a :class:`~adgt.errors.SolverError` naming the
state is raised.
"""

from __future__ import annotations

import itertools
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field, fields

import numpy as np
from numpy.typing import NDArray

from .errors import OptionError, SolverError
from .fast_games import ExactBlockSolver, solve_game_exact

__all__ = [
    "MatrixGameSolution",
    "solve_matrix_game",
    "solve_with_fallback",
    "CvxpyGameSolver",
    "BlockSolver",
    "SOLVERS",
    "CVXPY_SOLVERS",
    "OPTIMAL",
    "OPTIMAL_INACCURATE",
]

OPTIMAL = "optimal"
OPTIMAL_INACCURATE = "optimal_inaccurate"
#: Canonical backend names accepted by ``solver=`` (the first is the default).
SOLVERS = ("exact", "clarabel", "highs")
#: The backends that go through cvxpy.
CVXPY_SOLVERS = ("clarabel", "highs")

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


@dataclass(frozen=True)
class MatrixGameSolution:
    """Solution of one matrix game.

    Attributes
    ----------
    value : float
        Game value (midpoint of the certificate interval).
    row_strategy : ndarray, shape (m,)
        Red's mixed strategy x (maximiser).
    col_strategy : ndarray, shape (n,)
        Blue's mixed strategy y (minimiser).
    status : str
        ``"optimal"`` or ``"optimal_inaccurate"``.
    gap : float
        Certificate ``max(Q y) - min(x^T Q) >= 0``.
    """

    value: float
    row_strategy: NDArray[np.float64]
    col_strategy: NDArray[np.float64]
    status: str
    gap: float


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


def certify(Q: NDArray[np.float64], x: NDArray[np.float64], y: NDArray[np.float64],
            status: str = OPTIMAL) -> MatrixGameSolution:
    """Build a :class:`MatrixGameSolution` whose value and gap come from the certificate."""
    lower = float((x @ Q).min())
    upper = float((Q @ y).max())
    return MatrixGameSolution(value=0.5 * (lower + upper), row_strategy=x, col_strategy=y,
                              status=status, gap=max(upper - lower, 0.0))


def solve_matrix_game(Q: NDArray[np.float64], solver: str = "exact") -> MatrixGameSolution:
    """Solve the zero-sum game with payoff ``Q`` (red rows maximise, blue columns minimise).

    Parameters
    ----------
    Q : ndarray, shape (m, n)
        Finite payoffs.
    solver : {"exact", "clarabel", "highs"}
        ``"exact"``: the simplex of :mod:`adgt.fast_games` (a vertex equilibrium, certificate
        at round-off level). The cvxpy backends retry with the other one when they fail or
        report an inaccurate solution, and their solution is *purified* to an exact vertex
        equilibrium when a square support reproduces it (see :func:`purify`).

    Returns
    -------
    MatrixGameSolution

    Raises
    ------
    OptionError
        For a bad ``Q`` or an unknown solver.
    SolverError
        When every backend tried fails.

    Examples
    --------
    >>> sol = solve_matrix_game(np.array([[9.0, 6.0], [3.0, 12.0]]))
    >>> round(sol.value, 9), np.round(sol.row_strategy, 9).tolist()
    (7.5, [0.75, 0.25])
    """
    Q = np.asarray(Q, dtype=np.float64)
    if Q.ndim != 2 or Q.size == 0 or not np.all(np.isfinite(Q)):
        raise OptionError(f"Q: expected a finite non-empty 2-D payoff matrix, got shape {Q.shape}")
    if solver not in SOLVERS:
        raise OptionError(f"solver: unknown solver {solver!r}; choose one of {', '.join(SOLVERS)}")
    if solver == "exact":
        x, y, ok = solve_game_exact(Q)
        sol = certify(Q, x, y)
        if ok and sol.gap <= 1e-10 * max(1.0, float(np.abs(Q).max())):
            return sol
        solver = "highs"  # pragma: no cover - the pivot limit is never hit in practice
    sol = solve_with_fallback(Q, solver)
    pure = purify(Q, sol)
    return pure if pure is not None else sol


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


# ---------------------------------------------------------------------- supports
def _support_systems(Qs: NDArray[np.float64]) -> tuple[NDArray, NDArray, NDArray, NDArray]:
    """Solve equalising systems on a stack of square supports, shape (B, s, s).

    Returns (x, y, value, ok) with x, y of shape (B, s).
    """
    B, s, _ = Qs.shape
    one = np.ones((B, s, 1))
    top_y = np.concatenate([Qs, -one], axis=2)
    top_x = np.concatenate([np.transpose(Qs, (0, 2, 1)), -one], axis=2)
    bottom = np.concatenate([np.ones((B, 1, s)), np.zeros((B, 1, 1))], axis=2)
    My = np.concatenate([top_y, bottom], axis=1)
    Mx = np.concatenate([top_x, bottom], axis=1)
    rhs = np.zeros((B, s + 1))
    rhs[:, -1] = 1.0
    scale = np.abs(Qs).reshape(B, -1).max(axis=1) + 1.0
    ok = (np.abs(np.linalg.det(My / scale[:, None, None])) > 1e-12) & \
         (np.abs(np.linalg.det(Mx / scale[:, None, None])) > 1e-12)
    x = np.full((B, s), np.nan)
    y = np.full((B, s), np.nan)
    v = np.full(B, np.nan)
    if ok.any():
        sy = np.linalg.solve(My[ok], rhs[ok][..., None])[..., 0]
        sx = np.linalg.solve(Mx[ok], rhs[ok][..., None])[..., 0]
        y[ok] = sy[:, :s]
        x[ok] = sx[:, :s]
        v[ok] = sy[:, s]
    return x, y, v, ok


def purify(Q: NDArray[np.float64], sol: MatrixGameSolution,
           max_tries: int = 64) -> MatrixGameSolution | None:
    """Turn an (interior-point) solution into an exact vertex equilibrium, if one is found.

    Candidate supports are square subsets of the rows and columns that are (nearly) active
    in ``sol``; the first whose equalising strategies are non-negative and whose certificate
    is at round-off level wins. Returns ``None`` when none does.
    """
    m, n = Q.shape
    scale = max(1.0, float(np.abs(Q).max()))
    tol = 1e-9 * scale
    col_vals = sol.row_strategy @ Q
    row_vals = Q @ sol.col_strategy
    rows = [r for r in np.argsort(-sol.row_strategy)
            if row_vals[r] >= row_vals.max() - 1e-6 * scale]
    cols = [c for c in np.argsort(-sol.col_strategy)
            if col_vals[c] <= col_vals.min() + 1e-6 * scale]
    cols = cols[: max(8, m + 2)]
    # the supports the solver itself reports come first: usually square and right
    R0 = tuple(int(r) for r in np.flatnonzero(sol.row_strategy > 1e-6))
    C0 = tuple(int(c) for c in np.flatnonzero(sol.col_strategy > 1e-6))
    first = [(R0, C0)] if 0 < len(R0) == len(C0) <= m else []
    tries = 0

    def candidates():
        yield from first
        for s in range(1, min(len(rows), len(cols)) + 1):
            for R in itertools.combinations(rows, s):
                for C in itertools.combinations(cols, s):
                    yield R, C

    for R, C in candidates():
        tries += 1
        if tries > max_tries:
            return None
        sub = Q[np.ix_(R, C)][None]
        x, y, v, ok = _support_systems(sub)
        if not ok[0] or x.min() < -1e-12 or y.min() < -1e-12:
            continue
        xf = np.zeros(m)
        yf = np.zeros(n)
        xf[list(R)] = np.maximum(x[0], 0.0)
        yf[list(C)] = np.maximum(y[0], 0.0)
        xf /= xf.sum()
        yf /= yf.sum()
        cand = certify(Q, xf, yf)
        if cand.gap <= tol:
            return cand
    return None


@dataclass
class BlockStats:
    """Counters of the stage-game work."""

    games: int = 0
    support_hits: int = 0
    lp_solves: int = 0
    purified: int = 0
    pivots: int = 0
    fallbacks: int = 0
    max_gap: float = 0.0

    def merge(self, other: BlockStats) -> None:
        """Add the counters of another solver (e.g. a worker's) to these."""
        for f in fields(self):
            mine, theirs = getattr(self, f.name), getattr(other, f.name)
            setattr(self, f.name, max(mine, theirs) if f.name == "max_gap" else mine + theirs)

    def as_dict(self) -> dict:
        """JSON-safe counters."""
        return {"games": self.games, "support_hits": self.support_hits,
                "lp_solves": self.lp_solves, "purified": self.purified,
                "pivots": self.pivots, "fallbacks": self.fallbacks,
                "max_stage_gap": float(self.max_gap)}


@dataclass
class BlockSolver:
    """Solve a block of matrix games that share their rows, with warm starts.

    A block is given as a dense ``Q`` of shape (m, A) whose columns are grouped per game by a
    CSR pointer ``ptr`` (game g owns columns ``ptr[g]:ptr[g+1]``).

    Parameters
    ----------
    solver : {"exact", "clarabel", "highs"}
        ``"exact"`` solves the whole block with the batched simplex of :mod:`adgt.fast_games`
        (warm-started from the previous optimal bases) and sends only games whose certificate
        does not close to the cvxpy LPs; the cvxpy backends re-use square equilibrium supports
        and solve the other games one LP each (with fallback to the other backend).
    stats : BlockStats
        Counters, accumulated over calls.
    """

    solver: str = "exact"
    stats: BlockStats = field(default_factory=BlockStats)

    def __post_init__(self) -> None:
        if self.solver not in SOLVERS:
            raise OptionError(f"solver: unknown solver {self.solver!r}; choose one of "
                              f"{', '.join(SOLVERS)}")
        self._lps: dict[str, CvxpyGameSolver] = {}
        self._exact = ExactBlockSolver() if self.solver == "exact" else None
        if self._exact is None:  # fail early when the backend is not installed
            self._lps[self.solver] = CvxpyGameSolver(self.solver)

    @property
    def _lp(self) -> CvxpyGameSolver:
        """The primary cvxpy backend (kept for callers of the former attribute)."""
        name = self.solver if self.solver in CVXPY_SOLVERS else "highs"
        if name not in self._lps:
            self._lps[name] = CvxpyGameSolver(name)
        return self._lps[name]

    def _lp_solve(self, Qg: NDArray[np.float64], where: str) -> MatrixGameSolution:
        primary = self.solver if self.solver in CVXPY_SOLVERS else "highs"
        before = sum(lp.num_solves for lp in self._lps.values())
        sol = solve_with_fallback(Qg, primary, where=where, solvers=self._lps)
        used = sum(lp.num_solves for lp in self._lps.values()) - before
        self.stats.lp_solves += used
        self.stats.fallbacks += max(used - 1, 0)
        return sol

    def solve(self, Q: NDArray[np.float64], ptr: NDArray[np.int64],
              supports: list | NDArray[np.int64] | None,
              where: Callable[[int], str] | None = None,
              extra_supports: list | None = None,
              ) -> tuple[NDArray, NDArray, NDArray, NDArray, list | NDArray]:
        """Solve every game of the block.

        Parameters
        ----------
        Q : ndarray, shape (m, A)
        ptr : ndarray, shape (G + 1,)
        supports : list of (rows, cols), ndarray or None
            What the previous call returned for this block (square supports for the cvxpy
            backends, simplex bases for ``"exact"``), or None.
        where : callable, optional
            ``where(g)`` names game g's state in error messages.
        extra_supports : list, optional
            Second-choice square supports for the cvxpy backends (e.g. those just found for
            the other iterate of the same states), tried where ``supports`` fail.

        Returns
        -------
        lower, upper : ndarray, shape (G,)
            Certified bounds ``min(x^T Q)`` and ``max(Q y)`` of each game's value.
        x : ndarray, shape (G, m)
            Red strategies.
        y : ndarray, shape (A,)
            Blue strategies (each game's slice sums to 1).
        supports : list or ndarray
            Warm-start data to pass back next time.

        Raises
        ------
        SolverError
            When a game can be solved by no backend; the message names its state.
        """
        m, A = Q.shape
        G = ptr.size - 1
        sizes = np.diff(ptr)
        game_of_col = np.repeat(np.arange(G), sizes)
        self.stats.games += G
        if self._exact is not None:
            return self._solve_exact(Q, ptr, supports, where, game_of_col)
        x = np.zeros((G, m))
        y = np.zeros(A)
        new_supports: list = [None] * G
        scale = np.maximum(1.0, np.abs(Q).max(axis=0))
        if m == 1:
            j = _segment_argmin(Q[0], ptr)
            y[j] = 1.0
            x[:, 0] = 1.0
            val = Q[0, j]
            self.stats.support_hits += G
            return val, val, x, y, [((0,), (int(jj - ptr[g]),)) for g, jj in enumerate(j)]
        colscale = np.maximum.reduceat(scale, ptr[:-1])
        good = np.zeros(G, dtype=bool)
        # the previous square supports first, then those of the sibling iterate (the lower
        # and upper stage games of a state share their supports as the bracket closes)
        for cand in (supports, extra_supports):
            if not isinstance(cand, list):
                continue
            todo = np.flatnonzero(~good)
            x[todo] = 0.0  # clear what a failed first try left behind
            y[np.repeat(~good, sizes)] = 0.0
            solved = _try_supports(Q, ptr, cand, todo, x, y)
            lower, upper = _bounds(Q, ptr, x, y, game_of_col)
            now = solved & ~good & (upper - lower <= 1e-10 * colscale)
            for g in np.flatnonzero(now):
                new_supports[g] = cand[g]
            good |= now
        self.stats.support_hits += int(good.sum())
        for g in np.flatnonzero(~good):
            a, b = ptr[g], ptr[g + 1]
            Qg = Q[:, a:b]
            sol = self._lp_solve(Qg, where(int(g)) if where else f"game {g} of the block")
            pure = purify(Qg, sol)
            if pure is not None:
                self.stats.purified += 1
                sol = pure
                R = tuple(int(r) for r in np.flatnonzero(pure.row_strategy > 0))
                C = tuple(int(c) for c in np.flatnonzero(pure.col_strategy > 0))
                new_supports[g] = (R, C) if len(R) == len(C) else None
            x[g] = sol.row_strategy
            y[a:b] = sol.col_strategy
            self.stats.max_gap = max(self.stats.max_gap, sol.gap / colscale[g])
        lower, upper = _bounds(Q, ptr, x, y, game_of_col)
        return lower, upper, x, y, new_supports

    def _solve_exact(self, Q, ptr, supports, where, game_of_col):
        basis = supports if isinstance(supports, np.ndarray) else None
        res = self._exact.solve(Q, ptr, basis)
        x, y = res.x, res.y
        self.stats.pivots += res.pivots
        self.stats.support_hits += res.warm_hits
        lower, upper = _bounds(Q, ptr, x, y, game_of_col)
        colscale = np.maximum(1.0, res.scale)
        rel = (upper - lower) / colscale
        bad = ~res.ok | (rel > 1e-10)
        if bad.any():
            for g in np.flatnonzero(bad):
                a, b = ptr[g], ptr[g + 1]
                Qg = Q[:, a:b]
                sol = self._lp_solve(Qg, where(int(g)) if where else f"game {g} of the block")
                pure = purify(Qg, sol)
                sol = pure if pure is not None else sol
                x[g] = sol.row_strategy
                y[a:b] = sol.col_strategy
                res.basis[g] = -np.arange(1, Q.shape[0] + 1)  # restart from the slack basis
            lower, upper = _bounds(Q, ptr, x, y, game_of_col)
            rel = (upper - lower) / colscale
        self.stats.max_gap = max(self.stats.max_gap, float(rel.max(initial=0.0)))
        return lower, upper, x, y, res.basis


def _try_supports(Q, ptr, supports: list, games: NDArray[np.int64], x, y) -> NDArray[np.bool_]:
    """Equalising strategies on the square supports of ``games``; True where non-negative."""
    G = ptr.size - 1
    solved = np.zeros(G, dtype=bool)
    by_size: dict[int, list[int]] = {}
    for g in games.tolist():
        sup = supports[g]
        if sup is not None:
            by_size.setdefault(len(sup[0]), []).append(g)
    for group in by_size.values():
        gi = np.array(group)
        R = np.array([supports[g][0] for g in group])  # (B, s)
        C = np.array([supports[g][1] for g in group]) + ptr[gi][:, None]  # global cols
        end = ptr[gi + 1][:, None]
        inside = np.all(C - end < 0, axis=1)  # False: a support of another column layout
        if not inside.all():
            gi, R, C = gi[inside], R[inside], C[inside]
        sub = Q[R[:, :, None], C[:, None, :]]  # (B, s, s)
        xs, ys, _, ok = _support_systems(sub)
        ok &= np.all(xs > -1e-12, axis=1) & np.all(ys > -1e-12, axis=1)
        for b in np.flatnonzero(ok):
            g = gi[b]
            xg = np.maximum(xs[b], 0.0)
            yg = np.maximum(ys[b], 0.0)
            x[g, R[b]] = xg / xg.sum()
            y[C[b]] = yg / yg.sum()
            solved[g] = True
    return solved


def _segment_argmin(values: NDArray[np.float64], ptr: NDArray[np.int64],
                    tiebreak: NDArray[np.float64] | None = None) -> NDArray[np.int64]:
    """Global index of the minimum of each CSR segment.

    Ties go to the smallest ``tiebreak`` (e.g. the distance still to go, so that a float tie
    between waiting and moving, ``2e-9 + 2e9 == 2e9``, is broken towards progress), then to
    the first one.
    """
    G = ptr.size - 1
    mins = np.minimum.reduceat(values, ptr[:-1])
    game_of_col = np.repeat(np.arange(G), np.diff(ptr))
    is_min = values <= mins[game_of_col]
    if tiebreak is not None:
        second = np.where(is_min, tiebreak, np.inf)
        best2 = np.minimum.reduceat(second, ptr[:-1])
        is_min &= second <= best2[game_of_col]
    idx = np.flatnonzero(is_min)
    first = np.unique(game_of_col[idx], return_index=True)[1]
    return idx[first]


def _bounds(Q, ptr, x, y, game_of_col):
    """Certified bounds ``min(x^T Q)`` and ``max(Q y)`` of every game of a CSR block."""
    starts = ptr[:-1]
    col_vals = np.einsum("ia,ai->a", Q, np.repeat(x, np.diff(ptr), axis=0))  # (x^T Q)_b
    lower = np.minimum.reduceat(col_vals, starts)
    upper = np.add.reduceat(Q * y[None, :], starts, axis=1).max(axis=0)  # max_r (Q y)_r
    return lower, upper
