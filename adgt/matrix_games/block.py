"""The drivers: one matrix game, or a CSR block of them, dispatched to a backend.

Backends (``solver=``): ``"exact"`` (default) is the batched simplex of
:mod:`adgt.matrix_games.exact`, which solves a whole block of games at once and warm-starts
from the previous optimal bases; ``"clarabel"`` and ``"highs"`` pose each game as a cvxpy
problem (:mod:`adgt.matrix_games.lp`), warm-started from the previous square supports
(:mod:`adgt.matrix_games.support`): between sweeps of value iteration most states keep their
equilibrium support, and only the states whose certificate fails go to the LP. A game whose
certificate does not close with the exact backend falls back to the LPs; an LP that fails or
is inaccurate is retried with the other one before a :class:`~adgt.errors.SolverError` naming
the state is raised. Every backend returns the same objects
(:class:`~adgt.matrix_games.solution.MatrixGameSolution`,
:class:`~adgt.matrix_games.solution.BlockSolution`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, fields, replace

import numpy as np
from numpy.typing import NDArray

from .._segments import segment_max
from ..errors import OptionError
from .exact import (
    ExactBlockResult,
    ExactBlockSolver,
    _segment_argmin,
    block_bounds,
    refine_strategies,
    solve_game_exact,
)
from .lp import CvxpyGameSolver, solve_with_fallback
from .solution import (
    CVXPY_SOLVERS,
    SOLVERS,
    BlockSolution,
    MatrixGameSolution,
    Support,
    WarmStart,
    certify,
)
from .support import purify, support_of, try_supports

__all__ = ["solve_matrix_game", "BlockSolver", "BlockStats"]


def solve_matrix_game(Q: NDArray[np.float64], solver: str = "exact") -> MatrixGameSolution:
    """Solve the zero-sum game with payoff ``Q`` (red rows maximise, blue columns minimise).

    Parameters
    ----------
    Q : ndarray, shape (m, n)
        Finite payoffs.
    solver : {"exact", "clarabel", "highs"}
        ``"exact"``: the simplex of :mod:`adgt.matrix_games.exact` (a vertex equilibrium,
        certificate at round-off level). The cvxpy backends retry with the other one when they
        fail or report an inaccurate solution, and their solution is *purified* to an exact
        vertex equilibrium when a square support reproduces it
        (:func:`~adgt.matrix_games.support.purify`).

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

    def to_dict(self) -> dict:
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
        ``"exact"`` solves the whole block with the batched simplex of
        :mod:`adgt.matrix_games.exact` (warm-started from the previous optimal bases) and sends
        only games whose certificate does not close to the cvxpy LPs; the cvxpy backends
        re-use square equilibrium supports and solve the other games one LP each (with
        fallback to the other backend).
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

    def solve(self, Q: NDArray[np.float64], ptr: NDArray[np.int64],
              warm: WarmStart | None = None, where: Callable[[int], str] | None = None,
              extra_supports: list[Support] | None = None) -> BlockSolution:
        """Solve every game of the block.

        Parameters
        ----------
        Q : ndarray, shape (m, A)
        ptr : ndarray, shape (G + 1,)
        warm : WarmStart, optional
            What the previous call returned for this block (``BlockSolution.warm``): simplex
            bases for ``"exact"``, square supports for the cvxpy backends.
        where : callable, optional
            ``where(g)`` names game g's state in error messages.
        extra_supports : list, optional
            Second-choice square supports for the cvxpy backends (e.g. those just found for
            the other iterate of the same states), tried where ``warm.supports`` fail.

        Returns
        -------
        BlockSolution
            ``lower``, ``upper``: the certificate sums ``min(x^T Q)`` and ``max(Q y)`` of each
            game's value (compiled, :func:`~adgt.matrix_games.exact.block_bounds`).

        Raises
        ------
        SolverError
            When a game can be solved by no backend; the message names its state.
        """
        self.stats.games += ptr.size - 1
        if self._exact is not None:
            Q = np.ascontiguousarray(Q, dtype=np.float64)
            A = Q.shape[1]  # Q as the factored payoffs 1 * Q[:, j] + 0 (exact)
            return self._solve_exact((Q, np.arange(A, dtype=np.int64), np.zeros(A), 1.0), ptr,
                                     warm, where)
        return self._solve_lp(Q, ptr, warm, where, extra_supports)

    def solve_factored(self, V: NDArray[np.float64], nxt: NDArray[np.int64],
                       cost: NDArray[np.float64], gamma: float, ptr: NDArray[np.int64],
                       warm: WarmStart | None = None, where: Callable[[int], str] | None = None,
                       extra_supports: list[Support] | None = None,
                       gauss_seidel: tuple[int, int, bool, int] | None = None,
                       repair: bool = True, games: NDArray[np.int64] | None = None
                       ) -> BlockSolution:
        r""":meth:`solve` of the payoffs :math:`Q_{ij} = \gamma V_{i, n_j} + c_j`.

        ``V`` (m, P) value rows, ``nxt`` (A,) their columns per blue action, ``cost`` (A,)
        (a block's stage games: :func:`~adgt.stage_games.stage_payoffs` with ``gathered``).
        The exact backend computes each game's payoffs inside its compiled loop and never
        stores the (m, A) array; the cvxpy backends get it materialised. Same result as
        :meth:`solve` of ``gamma * V[:, nxt] + cost`` (rounded in that order).

        ``gauss_seidel``: the exact backend's in-place sweep
        (:meth:`~adgt.matrix_games.exact.ExactBlockSolver.solve_factored`; V is modified);
        the result's ``bound`` has the bounds written. The cvxpy backends solve the block
        Jacobi-style (``bound`` all NaN).

        ``repair=False`` (exact backend): games whose certificate does not close keep the
        simplex's strategies (probability vectors, their certificates loose but valid) instead
        of going to the refinement and the LPs; for optional solves such as value
        iteration's self-loop steps, which keep a result only where its certificate proves it.

        ``games`` (exact backend): solve only these games, in this order
        (:meth:`~adgt.matrix_games.exact.ExactBlockSolver.solve_factored`); the others get
        NaN ``lower`` and ``upper`` and keep their warm start. The cvxpy backends solve all.
        """
        if self._exact is None:
            Q = gamma * np.take(V, nxt, axis=1)
            Q += cost
            sol = self.solve(Q, ptr, warm, where, extra_supports)
            if gauss_seidel is not None:
                sol = replace(sol, bound=np.full(ptr.size - 1, np.nan))
            return sol
        self.stats.games += ptr.size - 1 if games is None else len(games)
        return self._solve_exact((V, nxt, cost, gamma), ptr, warm, where, gauss_seidel, repair,
                                 games)

    def _lp_solve(self, Qg: NDArray[np.float64], g: int,
                  where: Callable[[int], str] | None) -> MatrixGameSolution:
        """One game by the cvxpy LPs, with fallback to the other backend (both counted)."""
        primary = self.solver if self.solver in CVXPY_SOLVERS else "highs"
        before = sum(lp.num_solves for lp in self._lps.values())
        place = where(int(g)) if where else f"game {g} of the block"
        sol = solve_with_fallback(Qg, primary, where=place, solvers=self._lps)
        used = sum(lp.num_solves for lp in self._lps.values()) - before
        self.stats.lp_solves += used
        self.stats.fallbacks += max(used - 1, 0)
        return sol

    def _solve_exact(self, fac: tuple, ptr, warm: WarmStart | None, where,
                     gauss_seidel: tuple[int, int, bool, int] | None = None,
                     repair: bool = True, games: NDArray[np.int64] | None = None
                     ) -> BlockSolution:
        r"""The exact backend, with an LP for every game whose certificate does not close.

        ``fac = (V, nxt, cost, gamma)``: the payoffs :math:`\gamma V_{:, n_j} + c_j`, which
        the compiled kernel computes game by game (:meth:`ExactBlockSolver.solve_factored`,
        certificate sums included). A game whose simplex result fails (``ok`` false or a
        relative gap above 1e-10) first gets the strategies of its final basis re-solved in
        its payoffs themselves (:func:`~adgt.matrix_games.exact.refine_strategies`: a nearly
        singular optimal basis costs the scaled simplex ~1e-8); only games whose certificate
        still does not close go to the LP. Both work on the failing games' payoffs alone,
        gathered into a small block.
        """
        V, nxt, cost, gamma = fac
        res = self._exact.solve_factored(V, nxt, cost, gamma, ptr,
                                         None if warm is None else warm.bases, gauss_seidel,
                                         games)
        x, y, lower, upper = res.x, res.y, res.lower, res.upper
        self.stats.support_hits += res.warm_hits
        colscale = np.maximum(1.0, res.scale)
        rel = (upper - lower) / colscale
        if games is not None:  # the games left out: nothing to repair
            left_out = np.ones(rel.size, dtype=bool)
            left_out[games] = False
            rel[left_out] = 0.0
        worst = float(rel.max(initial=0.0))
        if worst <= 1e-10 and res.ok.all():  # every certificate closes (no NaN either)
            self.stats.pivots += res.pivots
            self.stats.max_gap = max(self.stats.max_gap, worst)
            return BlockSolution(lower, upper, x, y, WarmStart(bases=res.basis), res.bound)
        bad = np.flatnonzero(~res.ok | (rel > 1e-10))
        if not repair:
            rel[bad] = 0.0  # left as they are: not part of the stage-gap statistic
            bad = bad[:0]
        if bad.size:
            sizes = ptr[bad + 1] - ptr[bad]
            sub_ptr = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
            cols = np.repeat(ptr[bad] - sub_ptr[:-1], sizes) + np.arange(int(sub_ptr[-1]))
            Q = gamma * np.take(V, nxt[cols], axis=1)
            Q += cost[cols]  # the failing games' payoffs, bit for bit those of the kernel
            sub = ExactBlockResult(x[bad], y[cols], res.basis[bad], res.ok[bad])
            fixed = refine_strategies(Q, sub_ptr, sub, np.arange(bad.size),
                                      self._exact.max_pivots)
            res.pivots += sub.pivots
            lo, up = block_bounds(Q, sub_ptr, sub.x, sub.y)
            # the certificate alone judges the rewritten ones
            still = ~fixed | ((up - lo) / colscale[bad] > 1e-10)
            for t in np.flatnonzero(still):
                a, b = sub_ptr[t], sub_ptr[t + 1]
                sol = self._lp_solve(Q[:, a:b], bad[t], where)
                sol = purify(Q[:, a:b], sol) or sol
                sub.x[t] = sol.row_strategy
                sub.y[a:b] = sol.col_strategy
                sub.basis[t] = -np.arange(1, Q.shape[0] + 1)  # restart from the slack basis
            if still.any():
                lo, up = block_bounds(Q, sub_ptr, sub.x, sub.y)
            x[bad], y[cols], res.basis[bad] = sub.x, sub.y, sub.basis
            lower[bad], upper[bad] = lo, up
            rel[bad] = (up - lo) / colscale[bad]
        self.stats.pivots += res.pivots
        self.stats.max_gap = max(self.stats.max_gap, float(rel.max(initial=0.0)))
        return BlockSolution(lower, upper, x, y, WarmStart(bases=res.basis), res.bound)

    def _solve_lp(self, Q, ptr, warm: WarmStart | None, where,
                  extra_supports: list[Support] | None) -> BlockSolution:
        """The cvxpy backends: square supports first, then one LP per remaining game."""
        m, A = Q.shape
        G = ptr.size - 1
        sizes = np.diff(ptr)
        x = np.zeros((G, m))
        y = np.zeros(A)
        new_supports: list[Support] = [None] * G
        if m == 1:
            j = _segment_argmin(Q[0], ptr)
            y[j] = 1.0
            x[:, 0] = 1.0
            val = Q[0, j]
            self.stats.support_hits += G
            return BlockSolution(val, val, x, y, WarmStart(supports=[
                ((0,), (int(jj - ptr[g]),)) for g, jj in enumerate(j)]))
        colscale = segment_max(np.maximum(1.0, np.abs(Q).max(axis=0)), ptr)
        good = np.zeros(G, dtype=bool)
        # the previous square supports first, then those of the sibling iterate (the lower
        # and upper stage games of a state share their supports as the bracket closes)
        for cand in (None if warm is None else warm.supports, extra_supports):
            if cand is None:
                continue
            todo = np.flatnonzero(~good)
            x[todo] = 0.0  # clear what a failed first try left behind
            y[np.repeat(~good, sizes)] = 0.0
            solved = try_supports(Q, ptr, cand, todo, x, y)
            lower, upper = block_bounds(Q, ptr, x, y)
            now = solved & ~good & (upper - lower <= 1e-10 * colscale)
            for g in np.flatnonzero(now):
                new_supports[g] = cand[g]
            good |= now
        self.stats.support_hits += int(good.sum())
        for g in np.flatnonzero(~good):
            a, b = ptr[g], ptr[g + 1]
            sol = self._lp_solve(Q[:, a:b], g, where)
            pure = purify(Q[:, a:b], sol)
            if pure is not None:
                self.stats.purified += 1
                sol = pure
                new_supports[g] = support_of(pure)
            x[g] = sol.row_strategy
            y[a:b] = sol.col_strategy
            self.stats.max_gap = max(self.stats.max_gap, sol.gap / colscale[g])
        lower, upper = block_bounds(Q, ptr, x, y)
        return BlockSolution(lower, upper, x, y, WarmStart(supports=new_supports))
