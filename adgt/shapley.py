"""Shapley value iteration with a certified value bracket.

Model and notation (paper, Sec. IV): state :math:`s = (p, k, \\alpha)`; in state s red picks a
row :math:`k^+ \\in A_{red}(s)` and blue a column :math:`p^+ \\in A_{blue}(s)` of

.. math:: \\mathcal Q_{k^+ p^+}(s) = C_k(p, p^+) + \\gamma\\, V(p^+, k^+, \\alpha - [k^+ \\ne k]),

and the Shapley operator is :math:`(TV)(s) = \\mathrm{val}\\,\\mathcal Q(s)`.

Stopping rule. With :math:`\\gamma \\approx 1` a residual :math:`\\|TV - V\\|` certifies nothing,
so two iterates are run: :math:`L` from a sub-solution (:math:`L \\le TL`: 0, or the ammo-0 values)
and :math:`U` from a super-solution (:math:`TU \\le U`: the blue security bound
:math:`\\bar J`). T is monotone, hence :math:`L_\\tau \\le V^* \\le U_\\tau` at every step. Each
stage game is solved and *certified*: the lower iterate takes red's guaranteed payoff
:math:`\\min_b (x^T\\mathcal Q(L))_b \\le \\mathrm{val}\\,\\mathcal Q(L)` and the upper one blue's
:math:`\\max_r (\\mathcal Q(U) y)_r`, so the bracket stays valid whatever the LP accuracy. The
iteration stops when :math:`U - L \\le \\mathrm{tol}\\cdot U` at every state.

Strategies. Blue's strategy y is the one that produced the final U and red's x the one that
produced the final L; they satisfy :math:`T_y U \\le U` and :math:`T_x L \\ge L`, so blue's
strategy never costs more than U against any red, red's never less than L against any blue, and
the exploitability of the pair is at most :math:`\\max(U - L)`.

Methods. ``"layered"`` (default) is the paper's sub-game decomposition: ammo level 0 is exact
(discounted shortest paths), and level :math:`\\alpha` splits into K independent sub-games
(one per current graph) whose switching rows use the converged brackets of level
:math:`\\alpha - 1` as terminal costs. ``"full"`` iterates the whole game at once (Jacobi
sweeps from :math:`L = 0` and :math:`U = \\sum_m d_{\\bar G}(p_m)`), an independent check.

References
----------
L. S. Shapley, "Stochastic games", PNAS 39(10), 1953.
S. D. Patek and D. P. Bertsekas, "Stochastic shortest path games", SIAM J. Control Optim. 1999
(convergence of value iteration for gamma = 1 with positive costs).
"""

from __future__ import annotations

import math
import time
import warnings
from concurrent.futures import Executor
from dataclasses import replace

import numpy as np
from numpy.typing import NDArray

from .bounds import ammo_zero_values, lower_bound, upper_bound, worst_case_distances
from .certify import (
    cost_roundings,
    inflate_lower,
    inflate_upper,
    round_down,
    round_up,
    verify_bracket,
)
from .errors import ConvergenceWarning, OptionError, SolverError
from .matrix_game import SOLVERS, BlockSolver, _segment_argmin
from .model import Model
from .resources import CHUNK_ACTIONS, POLISH_MAX_CHOICES, check_resources
from .result import SolveResult, relative_gap, strategy_arrays, value_floor
from .state_space import JointStateGraph

__all__ = ["solve", "METHODS", "bellman_operator", "stage_payoffs", "undominated_columns",
           "polish_bracket", "POLISH_MAX_CHOICES"]

#: Canonical method names accepted by ``solve(method=...)``.
METHODS = ("layered", "full")


def stage_payoffs(game: JointStateGraph, V: NDArray[np.float64], k: int,
                  alpha: int, cols: slice | None = None) -> NDArray[np.float64]:
    """The Q matrices of every position in graph ``k`` with ammo ``alpha``.

    Returns an array of shape (m, A): row i is red's i-th move ``game.red_rows(k, alpha)[i]``,
    the columns are all blue actions (CSR over positions by ``game.act_ptr``), or only the
    actions ``cols`` (a slice of the CSR columns).
    """
    gamma = game.model.discount
    rows = game.red_rows(k, alpha)
    Vrows = np.stack([V[alpha if r == k else alpha - 1, r] for r in rows])  # (m, P)
    cols = slice(None) if cols is None else cols
    Q = gamma * np.take(Vrows, game.act_next[cols], axis=1)
    Q += game.act_cost[cols, k]  # in place keeps Q C-ordered (row reductions stay fast)
    return Q


#: Prune a sub-game again when its widest bracket has shrunk by this factor since the last time.
PRUNE_REFRESH = 1e-4



def _position_chunks(game: JointStateGraph, budget: int | None = None) -> list[tuple[int, int]]:
    """Consecutive position ranges ``[p0, p1)`` with about ``budget`` actions each."""
    budget = CHUNK_ACTIONS if budget is None else budget
    ptr = game.act_ptr
    P = game.num_positions
    out = []
    p0 = 0
    while p0 < P:
        p1 = int(np.searchsorted(ptr, ptr[p0] + budget, side="right")) - 1
        p1 = min(max(p1, p0 + 1), P)
        out.append((p0, p1))
        p0 = p1
    return out


def bellman_operator(game: JointStateGraph, V: NDArray[np.float64], *,
                     solver: str = "exact") -> tuple[NDArray, NDArray, NDArray]:
    """One application of the Shapley operator: ``(TV, lower, upper)``.

    ``lower <= TV <= upper`` are the certified bounds of each stage game (equal up to
    round-off when the stage games are solved exactly); arrays of shape (ammo + 1, K, P).
    """
    bs = BlockSolver(solver)
    lo = np.zeros_like(V)
    up = np.zeros_like(V)
    for a in range(game.num_ammo):
        for k in range(game.num_graphs):
            low, upp, *_ = bs.solve(stage_payoffs(game, V, k, a), game.act_ptr, None)
            lo[a, k], up[a, k] = low, upp
    return 0.5 * (lo + up), lo, up


class _Block:
    """Iterate state of one (k, alpha) block: strategies and warm-start supports."""

    def __init__(self, game: JointStateGraph, k: int, alpha: int, blue0: NDArray) -> None:
        self.k, self.alpha = k, alpha
        self.rows = game.red_rows(k, alpha)
        m = len(self.rows)
        P = game.num_positions
        self.x = np.zeros((P, m))
        self.x[:, self.rows.index(k)] = 1.0  # "never switch" guarantees T_x L0 >= L0
        # blue's strategy, sparse: entries (position, global action, probability); a dense
        # vector per block would need (ammo + 1) K A floats (4.4 GB at 26 M joint actions)
        self.num_actions = game.num_actions
        self.set_pure(blue0)  # security action guarantees T_y U0 <= U0
        self.sup_lo: list | None = None
        self.sup_up: list | None = None
        self.iterations = 0
        #: Undominated columns (bool over all actions), or None for all of them.
        self.keep: NDArray[np.bool_] | None = None
        self._kept: dict[int, tuple[NDArray[np.int64], NDArray[np.int64]]] = {}

    def set_pure(self, cols: NDArray[np.int64]) -> None:
        """Blue plays the global action ``cols[p]`` at every position p."""
        self.y_pos = np.arange(cols.size, dtype=np.int64)
        self.y_col = np.asarray(cols, dtype=np.int64).copy()
        self.y_prob = np.ones(cols.size)

    @property
    def y(self) -> NDArray[np.float64]:
        """Blue's strategy as a dense vector over all actions (built on demand)."""
        dense = np.zeros(self.num_actions)
        dense[self.y_col] = self.y_prob
        return dense

    def replace_blue(self, p0: int, p1: int, accept: NDArray[np.bool_], yvals: NDArray,
                     qptr: NDArray[np.int64], cols: NDArray[np.int64] | None, c0: int) -> None:
        """New strategies at the accepted positions of ``[p0, p1)``.

        ``yvals`` is the solver's y over the chunk's columns (CSR ``qptr``); ``cols`` maps them
        to global actions (None: the columns are ``c0, c0 + 1, ...``).
        """
        nz = np.flatnonzero(yvals > 0)
        local = np.searchsorted(qptr, nz, side="right") - 1
        take = accept[local]
        nz, local = nz[take], local[take]
        inside = (self.y_pos >= p0) & (self.y_pos < p1)
        drop = np.zeros(self.y_pos.size, dtype=bool)
        drop[inside] = accept[self.y_pos[inside] - p0]
        keep = ~drop
        self.y_pos = np.concatenate([self.y_pos[keep], p0 + local])
        self.y_col = np.concatenate([self.y_col[keep], (c0 + nz) if cols is None else cols[nz]])
        self.y_prob = np.concatenate([self.y_prob[keep], yvals[nz]])

    def refresh_keep(self, keep: NDArray[np.bool_], game: JointStateGraph) -> None:
        """Switch to a smaller kept-column set, carrying the exact backend's warm bases over.

        A basis entry whose column is no longer kept invalidates that game's basis (it
        restarts from the slack basis); square supports of the cvxpy backends are dropped.
        """
        old = self._kept
        self.keep, self._kept = keep, {}
        ptr = game.act_ptr
        for c, (p0, p1) in enumerate(_position_chunks(game)):
            for name in ("sup_lo", "sup_up"):
                sups = getattr(self, name)
                if sups is None or sups[c] is None:
                    continue
                if not isinstance(sups[c], np.ndarray) or c not in old:
                    sups[c] = None
                    continue
                c0, c1 = int(ptr[p0]), int(ptr[p1])
                cptr = ptr[p0:p1 + 1] - c0
                idx_old, qptr_old = old[c]
                idx_new, qptr_new = self.kept_columns(c, c0, c1, cptr)
                basis = sups[c]
                blue = basis >= 0
                glob = idx_old[np.where(blue, qptr_old[:-1, None] + basis, 0)]
                at = np.minimum(np.searchsorted(idx_new, glob), idx_new.size - 1)
                found = idx_new[at] == glob
                local = at - qptr_new[:-1, None]
                lost = np.any(blue & ~found, axis=1)
                new = np.where(blue, local, basis)
                m = basis.shape[1]
                new[lost] = -np.arange(1, m + 1)
                sups[c] = new

    def kept_columns(self, c: int, c0: int, c1: int, cptr: NDArray[np.int64]):
        """Global indices of the kept columns of chunk c and their CSR pointer (cached)."""
        if c not in self._kept:
            keep = self.keep[c0:c1]
            idx = c0 + np.flatnonzero(keep)
            counts = np.add.reduceat(keep.astype(np.int64), cptr[:-1])
            self._kept[c] = (idx, np.concatenate([[0], np.cumsum(counts)]))
        return self._kept[c]


def undominated_columns(game: JointStateGraph, L: NDArray[np.float64], U: NDArray[np.float64],
                        k: int, alpha: int) -> NDArray[np.bool_]:
    r"""Blue actions of block (k, alpha) that the value bracket cannot prove strictly dominated.

    With :math:`L \le V^* \le U`, column j of a position's stage game is dropped when
    :math:`\mathcal Q(L)_{rj} > \mathcal Q(U)_{rb}` in every row r, for the column b that
    minimises :math:`\max_r \mathcal Q(U)_{rb}` (paper, eq. conservativeDominationCondition,
    with the current bracket in place of the security bounds). Then j is strictly dominated
    by b in :math:`\mathcal Q(V^*)`, so the restricted operator has the same fixed point,
    maps lower bounds to lower bounds and upper to upper, and red's guarantee against the
    kept columns extends to the dropped ones (each is worse for blue than b in every row).
    The reference column b is always kept. Returns a boolean mask over all actions.
    """
    ptr = game.act_ptr
    keep = np.ones(game.num_actions, dtype=bool)
    for p0, p1 in _position_chunks(game):
        c0, c1 = int(ptr[p0]), int(ptr[p1])
        sizes = np.diff(ptr[p0:p1 + 1])
        starts = ptr[p0:p1] - c0
        QL = stage_payoffs(game, L, k, alpha, slice(c0, c1))
        QU = stage_payoffs(game, U, k, alpha, slice(c0, c1))
        worst = QU.max(axis=0)
        ref = _segment_argmin(worst, np.concatenate([starts, [c1 - c0]]))
        Qref = np.repeat(QU[:, ref], sizes, axis=1)
        margin = 1e-9 * np.maximum(1.0, np.abs(Qref))  # round-off of the bounds themselves
        keep[c0:c1] = ~np.all(Qref + margin < QL, axis=0)
        keep[c0 + ref] = True
    return keep


def _step(game, block: _Block, bs: BlockSolver, L, U, Lout=None, Uout=None) -> None:
    """One certified update of a block from L and U, written to Lout/Uout (default in place).

    The block is processed in chunks of positions (:data:`CHUNK_ACTIONS`); with in-place
    output a chunk reads the values the previous chunks just wrote (Gauss-Seidel), which keeps
    the bracket valid because each update is a certified bound of a monotone operator.
    """
    k, a = block.k, block.alpha
    ptr = game.act_ptr
    Lout = L if Lout is None else Lout
    Uout = U if Uout is None else Uout
    chunks = _position_chunks(game)
    if block.sup_lo is None:
        block.sup_lo = [None] * len(chunks)
        block.sup_up = [None] * len(chunks)

    for c, (p0, p1) in enumerate(chunks):
        c0, c1 = int(ptr[p0]), int(ptr[p1])
        cptr = ptr[p0:p1 + 1] - c0

        def where(g: int, p0: int = p0) -> str:
            nodes = [game.model.nodes[i] for i in game.positions[p0 + g]]
            return f"state (positions {nodes}, graph {game.model.graphs[k]}, ammo {a})"

        if block.keep is None:
            cols, qptr = slice(c0, c1), cptr
        else:
            cols, qptr = block.kept_columns(c, c0, c1, cptr)
        QL = stage_payoffs(game, L, k, a, cols)
        lowL, _, xL, _, block.sup_lo[c] = bs.solve(QL, qptr, block.sup_lo[c], where)
        del QL
        QU = stage_payoffs(game, U, k, a, cols)
        _, upU, _, yU, block.sup_up[c] = bs.solve(
            QU, qptr, block.sup_up[c], where,
            extra_supports=block.sup_lo[c] if isinstance(block.sup_lo[c], list) else None)
        del QU
        # outward rounding: lowL / upU are floating-point sums of non-negative terms; make
        # them rigorous bounds of the exact stage values for the exactly normalised x and y
        # (with 4x the roundings: the slack left at each state then also covers the margin
        # of the residual-form check of adgt.certify, so the final verification passes)
        m = xL.shape[1]
        nq = cost_roundings(game)
        lowL = round_down(lowL / xL.sum(axis=1), 4 * (nq + 2 * m + 6))
        starts = qptr[:-1]
        support = np.add.reduceat((yU > 0).astype(np.int64), starts)
        upU = round_up(upU / np.add.reduceat(yU, starts), 4 * (nq + 2 * support + 6))
        if p0 <= game.terminal < p1:
            lowL[game.terminal - p0] = 0.0
            upU[game.terminal - p0] = 0.0
        oldL, oldU = L[a, k, p0:p1], U[a, k, p0:p1]
        acc_lo = lowL >= oldL
        acc_up = upU <= oldU
        Lout[a, k, p0:p1] = np.where(acc_lo, lowL, oldL)
        Uout[a, k, p0:p1] = np.where(acc_up, upU, oldU)
        block.x[p0:p1][acc_lo] = xL[acc_lo]
        block.replace_blue(p0, p1, acc_up, yU, qptr,
                           None if block.keep is None else cols, c0)
    block.iterations += 1


def _stalls(history: list[float], target: float, left: int) -> bool:
    """Whether the bracket's recent rate of closing cannot reach ``target`` in ``left`` sweeps.

    Checked over the last :data:`STALL_WINDOW` sweeps; value iteration then hands over to
    strategy iteration (:func:`polish_bracket`), e.g. when waiting is nearly free and
    gamma ~ 1 (the bracket then closes by about C_min per sweep).
    """
    n = STALL_WINDOW
    if len(history) <= n or len(history) % n:
        return False
    g_old, g = history[-n - 1], history[-1]
    if g <= 0 or g_old <= 0:
        return False
    if g >= g_old:
        return True
    return n * math.log(target / g) / math.log(g / g_old) > left


#: Sweeps over which the rate of closing is measured (:func:`_stalls`).
STALL_WINDOW = 200


def _iterate_subgame(game: JointStateGraph, blk: _Block, bs: BlockSolver, L, U,
                     target: float, max_iter: int, prune: bool, solver: str, floor: float,
                     stall_exit: bool = False) -> tuple[int, list[float], bool, int]:
    """Iterate sub-game (blk.k, blk.alpha) until its relative bracket is below ``target``.

    Updates ``L[a, k]``, ``U[a, k]`` and ``blk`` in place; returns
    ``(sweeps, history, converged, kept_columns)``. With ``stall_exit`` it stops early when
    the bracket closes too slowly to reach the target within ``max_iter`` (:func:`_stalls`).
    """
    a, k = blk.alpha, blk.k
    sweeps, history, converged, kept = 0, [], True, 0
    if prune:
        blk.keep = undominated_columns(game, L, U, k, a)
        kept += int(blk.keep.sum())
        pruned_at = float(np.max(U[a, k] - L[a, k]))
    while True:
        g = float(relative_gap(L[a, k], U[a, k], floor).max())
        if g <= target:
            break
        width = float(np.max(U[a, k] - L[a, k]))
        if prune and solver == "exact" and width < PRUNE_REFRESH * pruned_at:
            # (only the exact backend's bases are carried over; re-pruning would
            # cost the cvxpy backends their square-support warm starts)
            # the bracket shrank: prune again (dropped columns stay dropped)
            blk.refresh_keep(undominated_columns(game, L, U, k, a) & blk.keep, game)
            kept += int(blk.keep.sum())
            pruned_at = width
        if blk.iterations >= max_iter:
            converged = False
            break
        before = (L[a, k].copy(), U[a, k].copy())
        _step(game, blk, bs, L, U)
        sweeps += 1
        history.append(float(relative_gap(L[a, k], U[a, k], floor).max()))
        if np.array_equal(before[0], L[a, k]) and np.array_equal(before[1], U[a, k]):
            converged = False  # stalled: no certified progress possible
            break
        if stall_exit and _stalls(history, target, max_iter - blk.iterations):
            converged = False
            break
    blk.keep, blk._kept = None, {}  # only needed while the sub-game iterates
    blk.sup_lo = blk.sup_up = None
    return sweeps, history, converged, kept


def _subgame_task(game: JointStateGraph, blk: _Block, L, U, target: float, max_iter: int,
                  prune: bool, solver: str, floor: float, stall_exit: bool = False):
    """One sub-game in a worker process (picklable arguments and results)."""
    bs = BlockSolver(solver)
    out = _iterate_subgame(game, blk, bs, L, U, target, max_iter, prune, solver, floor,
                           stall_exit)
    return L[blk.alpha, blk.k], U[blk.alpha, blk.k], blk, out, bs.stats


def solve(model: Model, *, method: str = "layered", solver: str = "exact",
          tol: float = 1e-7, max_iter: int = 10_000, reduce: bool = True,
          game: JointStateGraph | None = None, prune: bool = True,
          polish: bool | None = None, executor: Executor | None = None) -> SolveResult:
    """Solve the game: certified value bracket and equilibrium strategies at every state.

    Parameters
    ----------
    model : Model
        The validated scenario.
    method : {"layered", "full"}
        Ammo-layered sub-game decomposition (default) or value iteration on the full game.
    solver : {"exact", "clarabel", "highs"}
        Stage-game backend: ``"exact"`` (default) is the vectorised batched simplex of
        :mod:`adgt.fast_games`, warm-started from the previous sweep's bases; ``"clarabel"``
        and ``"highs"`` solve the stage games as cvxpy problems. Either way a game that fails
        is retried with another backend before a :class:`~adgt.errors.SolverError` is raised.
    tol : float
        Width of the certified bracket at which to stop: ``U - L <= tol * max(U, floor)`` at
        every state, with ``floor`` the smallest positive weight of the model
        (:func:`~adgt.result.value_floor`), so that a value of 0 converges too.
    max_iter : int
        Maximum number of sweeps (per sub-game for ``"layered"``).
    reduce : bool
        Treat robots as indistinguishable (multiset joint positions). Same value, fewer states.
    game : JointStateGraph, optional
        A prebuilt joint state graph of ``model``.
    prune : bool
        Layered method: before iterating each sub-game, drop the blue actions that the
        current bracket proves strictly dominated (:func:`undominated_columns`; exact, the
        value and the certified guarantees are unchanged), and with ``solver="exact"`` again
        each time the sub-game's bracket has shrunk by :data:`PRUNE_REFRESH`. Typically
        removes 70-90 % of the joint actions of multi-robot games.
        ``stage_stats["kept_columns"]`` sums the kept columns over all pruning passes.
    executor : concurrent.futures.Executor, optional
        Layered method: solve the K independent sub-games of each ammo layer on this executor
        (e.g. a ``ProcessPoolExecutor`` or ``dask.distributed.Client.get_executor()``). The
        result is identical to the serial one. Default: serial.
    polish : bool, optional
        Tighten the bracket with exact best responses and strategy iteration
        (:func:`polish_bracket`); every candidate enters only through the rigorous check.
        Default: on when the game has at most :data:`POLISH_MAX_CHOICES` (state, blue action)
        pairs.

    Returns
    -------
    SolveResult
        The bracket is proved by a final verification pass (:mod:`adgt.certify`):
        ``stage_stats["verified"]``. ``converged`` is True only when it is proved and meets
        ``tol``; otherwise a :class:`~adgt.errors.ConvergenceWarning` is emitted and the
        bracket reached is still valid.

    Raises
    ------
    OptionError
        For an unknown method or solver, or a tolerance outside (0, 1).
    SolverError
        When a stage game cannot be solved, or the bounds cross (a defect, never clamped).
    """
    if method not in METHODS:
        raise OptionError(f"method: unknown method {method!r}; choose one of {', '.join(METHODS)}")
    if solver not in SOLVERS:
        raise OptionError(f"solver: unknown solver {solver!r}; choose one of {', '.join(SOLVERS)}")
    if not (isinstance(tol, float | int) and 0 < tol < 1):
        raise OptionError(f"tol: must be a number in (0, 1), got {tol!r}")
    if not (isinstance(max_iter, int) and max_iter >= 1):
        raise OptionError(f"max_iter: must be an integer >= 1, got {max_iter!r}")
    check_resources(model, reduce=reduce, game=game)  # refuse before building (issue 7)
    model.check_discount()
    t0 = time.perf_counter()
    if game is None:
        game = JointStateGraph.from_model(model, reduce=reduce)
    t_build = time.perf_counter() - t0
    A1, K, P = game.num_ammo, game.num_graphs, game.num_positions
    floor = value_floor(model)
    J_up = upper_bound(game)
    J_lo = lower_bound(game)
    Dbar = worst_case_distances(model)[game.positions].sum(axis=1)
    # blue's security action per (k, p): argmin C_k + D_bar(p+)
    # (float ties, e.g. 2e-9 + 2e9 == 2e9, go to the action closer to the goal)
    sec = np.stack([_segment_argmin(game.act_cost[:, k] + Dbar[game.act_next], game.act_ptr,
                                    tiebreak=Dbar[game.act_next]) for k in range(K)])
    bs = BlockSolver(solver)
    blocks = {(a, k): _Block(game, k, a, sec[k]) for a in range(A1) for k in range(K)}
    start_strategies = _strategies(game, blocks)
    # a verified super-solution for the security strategy: U0 with T_y0 U0 <= U0
    U0 = np.broadcast_to(J_up if method == "layered" else Dbar, (A1, K, P)).copy()
    U0[:, :, game.terminal] = 0.0
    U0, ok = inflate_upper(game, U0, start_strategies["blue_ptr"], start_strategies["blue_act"],
                           start_strategies["blue_prob"])
    if not ok.all():
        raise SolverError("could not prove the starting upper bound (blue security strategy) at "
                          + _state_name(game, np.argwhere(~ok)[0]))
    if polish is None:
        polish = game.num_actions * K * A1 <= POLISH_MAX_CHOICES
    L0 = np.zeros((A1, K, P))  # T_x 0 >= 0 for red's "never switch": costs are >= 0
    history: list[float] = []
    converged = True
    sweeps = 0
    kept = 0
    t_verify = 0.0

    if method == "layered":
        L, U = L0.copy(), U0.copy()
        t1 = time.perf_counter()
        _install_ammo_zero(game, blocks, L, U)  # verified discounted shortest paths, or [0, U0]
        t_verify += time.perf_counter() - t1
        for a in range(A1):
            if a > 0:
                L[a] = L[0]  # T_stay L[0] >= L[0] holds at every layer (the same inequality)
            target = tol * (a + 1) / A1
            if executor is None or K == 1:
                outcomes = [_iterate_subgame(game, blocks[(a, k)], bs, L, U, target, max_iter,
                                             prune and a > 0, solver, floor, polish)
                            for k in range(K)]
            else:
                # the K sub-games of a layer only read layer a - 1 and themselves
                futures = [executor.submit(_subgame_task, game, blocks[(a, k)], L, U, target,
                                           max_iter, prune and a > 0, solver, floor, polish)
                           for k in range(K)]
                outcomes = []
                for k, fut in enumerate(futures):
                    Lk, Uk, blk, out, stats = fut.result()
                    L[a, k], U[a, k], blocks[(a, k)] = Lk, Uk, blk
                    bs.stats.merge(stats)
                    outcomes.append(out)
            for n_sweeps, hist, ok_, n_kept in outcomes:  # in k order: same as serial
                sweeps += n_sweeps
                history.extend(hist)
                converged &= ok_
                kept += n_kept
    else:
        L, U = L0.copy(), U0.copy()
        while True:
            g = float(relative_gap(L, U, floor).max())
            if g <= tol:
                break
            if sweeps >= max_iter:
                converged = False
                break
            Lold, Uold = L, U
            L, U = L.copy(), U.copy()
            for blk in blocks.values():  # Jacobi sweep: read the old iterate, write the new
                _step(game, blk, bs, Lold, Uold, L, U)
            sweeps += 1
            history.append(float(relative_gap(L, U, floor).max()))
            if np.array_equal(Lold, L) and np.array_equal(Uold, U):
                converged = False
                break
            if polish and _stalls(history, tol, max_iter - sweeps):
                converged = False
                break
    _check_crossing(game, L, U)
    res = SolveResult.from_blocks(
        game=game, v_lower=L, v_upper=U, blocks=blocks, bound_lower=J_lo,
        bound_upper=np.broadcast_to(J_up, (A1, K, P)).copy(), num_iter=sweeps,
        converged=converged, method=method, solver=solver, tol=tol, max_iter=max_iter,
        wall_time_s=0.0, build_time_s=t_build, history=history,
        stage_stats={**bs.stats.as_dict(), "kept_columns": kept,
                     "value_iteration_converged": converged},
    )
    if polish:
        # closed: tighten with a few rounds while they halve the bracket; stalled: strategy
        # iteration for as long as it makes progress
        res = (polish_bracket(res, rounds=3) if converged else
               polish_bracket(res, rounds=STRATEGY_ITERATION_ROUNDS, progress=1 - 1e-3))
    t1 = time.perf_counter()
    res = _final_verification(res, L0, U0, start_strategies)
    t_verify += time.perf_counter() - t1
    stats = {**res.stage_stats, "verification_seconds": t_verify}
    res = replace(res, wall_time_s=time.perf_counter() - t0, stage_stats=stats)
    if not res.converged:
        lo, up = res.interval()
        warnings.warn(
            f"the certified bracket did not close (method {method}, {sweeps} sweeps"
            f"{'' if stats['verified'] else ', verification failed'}): start-state value in "
            f"[{lo!r}, {up!r}]", ConvergenceWarning, stacklevel=2)
    return res


#: Strategy-iteration rounds of :func:`polish_bracket` when value iteration did not close.
STRATEGY_ITERATION_ROUNDS = 30


def _state_name(game: JointStateGraph, idx) -> str:
    a, k, p = (int(i) for i in idx)
    nodes = [game.model.nodes[i] for i in game.positions[p]]
    return f"state (positions {nodes}, graph {game.model.graphs[k]}, ammo {a})"


def _check_crossing(game: JointStateGraph, L: NDArray, U: NDArray) -> None:
    """Raise SolverError where the lower bound exceeds the upper one (never clamped)."""
    bad = np.argwhere(L > U)
    if bad.size:
        a, k, p = bad[0]
        raise SolverError(f"the certified bounds crossed at {_state_name(game, bad[0])}: "
                          f"L = {L[a, k, p]!r} > U = {U[a, k, p]!r}; please report this model")


def _strategies(game: JointStateGraph, blocks: dict) -> dict:
    """Result arrays of the blocks' current strategies."""
    return strategy_arrays(game, ((blocks[(a, k)].rows, blocks[(a, k)].x, blocks[(a, k)].y)
                                  for a in range(game.num_ammo)
                                  for k in range(game.num_graphs)))


def _install_ammo_zero(game: JointStateGraph, blocks: dict, L: NDArray, U: NDArray) -> None:
    """Verified ammo-0 bracket from the discounted shortest paths (policy iteration).

    The policy-iteration values V0 are only candidates: they are lowered/raised until
    :mod:`adgt.certify` proves ``T_stay L >= L`` and ``T_pi0 U <= U`` on layer 0. Where that
    fails the layer keeps ``[0, U0]`` and is iterated like the others.
    """
    K = game.num_graphs
    gamma = game.model.discount
    V0 = ammo_zero_values(game)
    old = {k: (blocks[(0, k)].y_col.copy()) for k in range(K)}
    for k in range(K):
        blocks[(0, k)].set_pure(_segment_argmin(game.act_cost[:, k] + gamma * V0[k][game.act_next],
                                                game.act_ptr, tiebreak=V0[k][game.act_next]))
    strat = _strategies(game, blocks)
    Lc, Uc = L.copy(), U.copy()
    Lc[0], Uc[0] = V0, V0
    Lc[0, :, game.terminal] = Uc[0, :, game.terminal] = 0.0
    Lc, lok = inflate_lower(game, Lc, strat["red_prob"], layers=range(1))
    Uc, uok = inflate_upper(game, Uc, strat["blue_ptr"], strat["blue_act"], strat["blue_prob"],
                            layers=range(1))
    if lok[0].all() and uok[0].all() and np.all(Lc[0] <= Uc[0]):
        L[0], U[0] = Lc[0], Uc[0]
        return
    for k in range(K):  # keep the security strategy that proves U0
        blocks[(0, k)].set_pure(old[k])


def _stage_strategies(res: SolveResult, V: NDArray[np.float64]) -> dict:
    """Both players' stage-game strategies at the values V, over all columns (exact backend)."""
    game = res.game
    bs = BlockSolver("exact")

    def blocks():
        for a in range(game.num_ammo):
            for k in range(game.num_graphs):
                _, _, x, y, _ = bs.solve(stage_payoffs(game, V, k, a), game.act_ptr, None)
                yield game.red_rows(k, a), x, y

    return strategy_arrays(game, blocks())


#: Policy iteration of the polish switches action on any improvement above this (relative):
#: a few units of round-off, so that near-ties (e.g. waiting at 1e-9 per step) are resolved.
BEST_RESPONSE_TOL = 1e-15


def _best_responses(res: SolveResult, strategies: dict):
    """``(J^min_x, J^max_y)`` of the given strategies (exact MDP solutions), or None."""
    from .evaluation import blue_best_response, red_best_response  # evaluation -> policy
    from .policy import equilibrium_policies

    blue, red = equilibrium_policies(replace(res, **strategies))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        try:
            rbr = red_best_response(res.game, blue, tol=BEST_RESPONSE_TOL)
            bbr = blue_best_response(res.game, red, tol=BEST_RESPONSE_TOL)
        except SolverError:
            return None
    return bbr.values, rbr.values


def _merge_blue(old: dict, new: dict, take: NDArray[np.bool_]) -> dict:
    """Blue CSR strategy taking ``new`` at the flat states ``take`` and ``old`` elsewhere."""
    n_old, n_new = np.diff(old["blue_ptr"]), np.diff(new["blue_ptr"])
    counts = np.where(take, n_new, n_old)
    ptr = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    sel_old = np.repeat(~take, n_old)
    sel_new = np.repeat(take, n_new)
    state_old = np.repeat(np.arange(take.size), n_old)[sel_old]
    state_new = np.repeat(np.arange(take.size), n_new)[sel_new]
    state = np.concatenate([state_old, state_new])
    order = np.argsort(state, kind="stable")
    act = np.concatenate([old["blue_act"][sel_old], new["blue_act"][sel_new]])[order]
    prob = np.concatenate([old["blue_prob"][sel_old], new["blue_prob"][sel_new]])[order]
    return {"blue_ptr": ptr, "blue_act": act, "blue_prob": prob}


def _current(res: SolveResult) -> dict:
    return {"red_prob": res.red_prob, "blue_ptr": res.blue_ptr, "blue_act": res.blue_act,
            "blue_prob": res.blue_prob}


def _try_candidate(res: SolveResult, L, U, cur: dict, cand: dict, values) -> tuple | None:
    """Combine a candidate (strategies and their best-response values) with the bracket.

    The candidate's values are lowered/raised until proved for its own strategies
    (:func:`~adgt.certify.inflate_lower`, :func:`~adgt.certify.inflate_upper`); then, state by
    state, the better of the old and the new bound is kept together with the strategy that
    proves it, and the combination is verified as a whole. Returns ``(L, U, strategies,
    whole)`` or None when nothing was proved (``whole``: the candidate won everywhere).
    """
    game = res.game
    lo, up = values
    lo = np.where(np.isfinite(lo), lo, 0.0)
    lo[:, :, game.terminal] = 0.0
    up = up.copy()
    up[:, :, game.terminal] = 0.0
    Lc, lok = inflate_lower(game, lo, cand["red_prob"])
    finite = np.all(np.isfinite(up))
    Uc, uok = (inflate_upper(game, up, cand["blue_ptr"], cand["blue_act"], cand["blue_prob"])
               if finite else (up, np.zeros(up.shape, dtype=bool)))
    useL, useU = lok.all(), uok.all()
    if not (useL or useU):
        return None
    takeL = (Lc > L) if useL else np.zeros(L.shape, dtype=bool)
    takeU = (Uc < U) if useU else np.zeros(U.shape, dtype=bool)
    if not (takeL.any() or takeU.any()):
        return None
    newL = np.where(takeL, Lc, L)
    newU = np.where(takeU, Uc, U)
    red = np.where(takeL[..., None], cand["red_prob"], cur["red_prob"])
    blue = _merge_blue(cur, cand, takeU.ravel())
    strat = {"red_prob": red, **blue}
    ver = verify_bracket(game, newL, newU, red, blue["blue_ptr"], blue["blue_act"],
                         blue["blue_prob"])
    if not ver.ok or np.any(newL > newU):
        return None
    whole = bool(takeL.all() and takeU.all())
    return newL, newU, strat, whole


def polish_bracket(res: SolveResult, *, rounds: int = 3, progress: float = 0.5) -> SolveResult:
    """Tighten a certified bracket with exact best responses and strategy iteration.

    For *any* stationary blue strategy y, red's best-response value :math:`J^{max}_y` bounds
    :math:`V^*` from above, and for any red strategy x blue's best response :math:`J^{min}_x`
    bounds it from below; both are MDP solutions (policy iteration with sparse linear
    solves, :mod:`adgt.evaluation`). Round 0 uses the returned strategies, so the bracket
    becomes their exploitability. Each further round is a symmetric strategy-iteration step:
    both players' stage-game strategies at the midpoint of the last best-response values,
    then each player's exact best response to the other's. (Hoffman-Karp on each side alone,
    stage games at L for red and at U for blue, crawls when waiting is nearly free; the
    midpoint converges in a few rounds there.) Every candidate is floating point, so it
    enters the bracket only after :mod:`adgt.certify` has proved it (lowered/raised by the
    round-off it needs); a candidate that cannot be proved is rejected and the previous
    bracket kept. The rounds stop when one does not shrink the relative bracket widths, summed
    over the states, by ``progress``.
    """
    floor = value_floor(res.model)
    L, U = res.v_lower, res.v_upper
    mid_lo, mid_up = L, U
    cur = _current(res)
    polished, raw = False, None
    for r in range(rounds + 1):
        gaps = relative_gap(L, U, floor)
        gap, total = float(gaps.max()), float(gaps.sum())
        if r > 0 and gap <= 1e-15:
            break
        # round 0: the returned strategies; then both players' stage strategies at the
        # midpoint of the last best responses
        cand = cur if r == 0 else _stage_strategies(res, 0.5 * (mid_lo + mid_up))
        values = _best_responses(res, cand)
        if values is None:
            break
        mid_lo = np.where(np.isfinite(values[0]), values[0], L)
        mid_up = np.where(np.isfinite(values[1]), values[1], U)
        out = _try_candidate(res, L, U, cur, cand, values)
        if out is None:
            if r > 0:
                break
            continue
        L, U, cur, whole = out
        polished = True
        raw = values if (r == 0 or whole) else None
        if r > 0 and float(relative_gap(L, U, floor).sum()) > progress * total:
            break  # no longer closing fast enough (summed over the states)
    if not polished:
        return res
    gap = float(relative_gap(L, U, floor).max())
    return replace(res, v_lower=L, v_upper=U, **cur, gap=gap, polished=True,
                   best_response_values=raw)


def _final_verification(res: SolveResult, L0, U0, start: dict) -> SolveResult:
    """Prove the returned bracket from the returned strategies (:func:`verify_bracket`).

    A bracket that fails is raised/lowered by the round-off it needs with the same
    strategies; if that cannot be proved either, the verified starting bracket (the
    security strategy's bound and 0) is returned, not converged.
    """
    game = res.game
    floor = value_floor(res.model)
    L, U = res.v_lower, res.v_upper
    cur = _current(res)
    ver = verify_bracket(game, L, U, **cur)
    if not ver.ok and not ver.structure:
        if not ver.lower_ok.all():
            L, _ = inflate_lower(game, L, cur["red_prob"])
        if not ver.upper_ok.all():
            U, _ = inflate_upper(game, U, cur["blue_ptr"], cur["blue_act"], cur["blue_prob"])
        ver = verify_bracket(game, L, U, **cur)
    stats = dict(res.stage_stats)
    if ver.ok and np.all(L <= U):
        gap = float(relative_gap(L, U, floor).max())
        stats["verified"] = True
        return replace(res, v_lower=L, v_upper=U, gap=gap, converged=gap <= res.tol,
                       stage_stats=stats,
                       best_response_values=res.best_response_values
                       if (L is res.v_lower and U is res.v_upper) else None)
    stats["verified"] = False
    stats["verification_problems"] = ver.structure or ["the bracket could not be proved"]
    gap = float(relative_gap(L0, U0, floor).max())
    return replace(res, v_lower=L0, v_upper=U0, **start, gap=gap, converged=False,
                   stage_stats=stats, polished=False, best_response_values=None)
