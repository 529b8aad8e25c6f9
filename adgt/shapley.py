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

import contextlib
import math
import time
import warnings
from concurrent.futures import Executor, ThreadPoolExecutor
from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import NDArray

from ._brackets import (
    block_strategy_arrays,
    relative_gap,
    strategy_policies,
    value_floor,
)
from ._jit import interpreted
from .bounds import (
    ammo_zero_values,
    check_discount,
    lower_bound,
    upper_bound,
    worst_case_distances,
)
from .certify import (
    UNIT_ROUNDOFF,
    cost_roundings,
    inflate_lower,
    inflate_upper,
    round_down,
    round_up,
    verify_bracket,
)
from .errors import ConvergenceWarning, OptionError, SolverError
from .matrix_games import SOLVERS, BlockSolution, BlockSolver, WarmStart
from .matrix_games.exact import segment_argmin_factored, undominated_factored
from .model import Model
from .polish import (
    POLISH_MODES,
    POLISH_PROGRESS,
    POLISH_ROUNDS,
    POLISH_TARGET,
    STRATEGY_ITERATION_ROUNDS,
    _current,
    polish_bracket,
    take_proof,
)
from .resources import (
    CHUNK_ACTIONS,
    POLISH_MAX_CHOICES,
    check_and_build,
    check_resources,
    polish_fits,
)
from .result import SolveResult
from .stage_games import kept_csr, undominated_columns, value_rows
from .state_space import JointStateGraph, check_workers

__all__ = ["solve", "METHODS", "bellman_operator", "undominated_columns", "POLISH_MAX_CHOICES"]

#: Canonical method names accepted by ``solve(method=...)``.
METHODS = ("layered", "full")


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
            sol = bs.solve_factored(value_rows(game, V, k, a), game.act_next,
                                    game.act_cost[:, k], game.model.discount, game.act_ptr)
            lo[a, k], up[a, k] = sol.lower, sol.upper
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
        #: Warm starts of the lower and upper iterate's stage games, per position chunk.
        self.sup_lo: list[WarmStart | None] | None = None
        self.sup_up: list[WarmStart | None] | None = None
        self.iterations = 0
        #: The last bases of the finished sub-game (:meth:`final_bases`), until the next
        #: ammo level has started from them.
        self.bases: list[tuple] | None = None
        #: Undominated columns (bool over all actions), or None for all of them.
        self.keep: NDArray[np.bool_] | None = None
        self._kept: dict[int, tuple] = {}

    def set_pure(self, cols: NDArray[np.int64]) -> None:
        """Blue plays the global action ``cols[p]`` at every position p."""
        self.y_pos = np.arange(cols.size, dtype=np.int64)
        self.y_col = np.asarray(cols, dtype=np.int64).copy()
        self.y_prob = np.ones(cols.size)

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
                if sups[c].bases is None or c not in old:
                    sups[c] = None
                    continue
                c0, c1 = int(ptr[p0]), int(ptr[p1])
                cptr = ptr[p0:p1 + 1] - c0
                idx_old, qptr_old, _ = old[c]
                idx_new, qptr_new, _ = self.kept_columns(c, c0, c1, cptr, game)
                sups[c] = sups[c].moved(idx_old, qptr_old, idx_new, qptr_new)

    def _layout(self, c: int, p0: int, p1: int, game: JointStateGraph
                ) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
        """The global actions of chunk c's columns (kept or all) and their CSR pointer."""
        ptr = game.act_ptr
        c0, c1 = int(ptr[p0]), int(ptr[p1])
        cptr = ptr[p0:p1 + 1] - c0
        if self.keep is None:
            return np.arange(c0, c1, dtype=np.int64), cptr
        idx, qptr, _ = self.kept_columns(c, c0, c1, cptr, game)
        return idx, qptr

    def final_bases(self, game: JointStateGraph) -> list[tuple]:
        """The exact backend's last bases of each chunk, lower and upper iterate, with blue's
        basic columns as global actions (:meth:`WarmStart.globalised`; None where there are
        none), for the sub-game of the next ammo level (:meth:`adopt_bases`)."""
        out = []
        for c, (p0, p1) in enumerate(_position_chunks(game)):
            cols, qptr = self._layout(c, p0, p1, game)
            out.append(tuple(None if sups is None or sups[c] is None or sups[c].bases is None
                             else sups[c].globalised(cols, qptr)
                             for sups in (self.sup_lo, self.sup_up)))
        return out

    def adopt_bases(self, bases: list[tuple], game: JointStateGraph) -> None:
        """Warm-start both iterates from another block's :meth:`final_bases` (same positions
        and red rows), carried to this block's kept columns (:meth:`WarmStart.localised`)."""
        self.sup_lo, self.sup_up = [], []
        for c, (p0, p1) in enumerate(_position_chunks(game)):
            cols, qptr = self._layout(c, p0, p1, game)
            for sups, glob in zip((self.sup_lo, self.sup_up), bases[c], strict=True):
                sups.append(None if glob is None else WarmStart.localised(glob, cols, qptr))

    def wait_columns(self, c: int, nxt: NDArray[np.int64], qptr: NDArray[np.int64], p0: int
                     ) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
        """The columns of chunk c (first position ``p0``) that lead back to their own position,
        blue's wait, and the game of each; cached with the kept columns while the sub-game
        iterates (they change only when the kept set does)."""
        key = ("wait", c)
        if key not in self._kept:
            own = np.flatnonzero(nxt == p0 + np.repeat(np.arange(qptr.size - 1), np.diff(qptr)))
            self._kept[key] = own, np.searchsorted(qptr, own, side="right") - 1
        return self._kept[key]

    def kept_columns(self, c: int, c0: int, c1: int, cptr: NDArray[np.int64],
                     game: JointStateGraph):
        """Global indices of the kept columns of chunk c, their CSR pointer, and their next
        positions and stage costs (the factored payoffs of ``solve_factored``); cached while the
        sub-game iterates (16 bytes per kept column besides the indices)."""
        if c not in self._kept:
            pos, qptr = kept_csr(self.keep[c0:c1], cptr)
            idx = c0 + pos
            self._kept[c] = (idx, qptr, (game.act_next[idx], game.act_cost[idx, self.k]))
        return self._kept[c]


def _prune_kept(game: JointStateGraph, blk: _Block, L: NDArray[np.float64],
                U: NDArray[np.float64]) -> NDArray[np.bool_]:
    r"""``undominated_columns(game, L, U, k, alpha) & blk.keep``, computed on the kept columns.

    Exactly the same mask: the bracket only shrinks, so a column dropped earlier (dominated at
    a wider bracket, :math:`\mathcal Q(L_{old})_{rj} > \mathcal Q(U_{old})_{rb} + margin`)
    still has :math:`\max_r \mathcal Q(U)_{rj} \ge \max_r \mathcal Q(L_{old})_{rj} >
    \max_r \mathcal Q(U)_{rb}` (the payoffs are monotone in V, also rounded): it is never the
    reference column, which the kept columns therefore give in the same order; the test of a
    kept column is then the same comparison. Over the kept columns (usually 10-30 % of them)
    instead of all.
    """
    k, a = blk.k, blk.alpha
    VL, VU = value_rows(game, L, k, a), value_rows(game, U, k, a)
    ptr = game.act_ptr
    keep = np.zeros(game.num_actions, dtype=bool)
    for c, (p0, p1) in enumerate(_position_chunks(game)):
        c0, c1 = int(ptr[p0]), int(ptr[p1])
        idx, qptr, (nxt, cost) = blk.kept_columns(c, c0, c1, ptr[p0:p1 + 1] - c0, game)
        keep[idx[undominated_factored(qptr, nxt, cost, VL, VU, game.model.discount)]] = True
    return keep


#: Self-loop steps (:func:`_self_loop_step`) are tried at states where red's stay and blue's
#: wait meet with at least this probability (below it the plain update already closes fast).
SELF_LOOP_MIN = 0.02
#: How far a self-loop step goes towards its predicted fixed point (1: all the way, where the
#: certificate then fails by round-off; 0.9 was the fastest of 0.5-0.99 on the paper games).
SELF_LOOP_REACH = 0.9


def _self_loop_step(bs: BlockSolver, V: NDArray[np.float64], nxt, cost, gamma: float, qptr,
                    p0: int, rs: int, sel: NDArray[np.int64], cand: NDArray[np.float64],
                    warm: WarmStart, where) -> tuple[BlockSolution, NDArray[np.int64], NDArray]:
    r"""Re-solve the stage games ``sel`` of a chunk with their own value replaced by ``cand``.

    Game g's self entry is red's stay row ``rs`` against blue's wait column (the one whose
    next position is g's own, ``p0 + g``): :math:`\gamma v + c` with ``v = cand`` instead of
    ``V[rs, p0 + g]``. Each such entry gets a column of its own in a copy of ``V``, so every
    other entry, also those naming another selected position, keeps its bits. Games whose
    certificate does not close are not repaired (``repair=False``): the step is optional, and
    their loose certificate then simply fails to prove the prediction. Returns the solution,
    the sub-block's CSR pointer and its columns in the chunk.
    """
    sizes = qptr[sel + 1] - qptr[sel]
    sub_ptr = np.zeros(sel.size + 1, dtype=np.int64)
    np.cumsum(sizes, out=sub_ptr[1:])
    cols = np.repeat(qptr[sel] - sub_ptr[:-1], sizes) + np.arange(int(sub_ptr[-1]))
    sub_nxt = nxt[cols]
    gid = np.repeat(np.arange(sel.size), sizes)
    own = sub_nxt == p0 + sel[gid]
    P = V.shape[1]
    Vx = np.empty((V.shape[0], P + sel.size))
    Vx[:, :P] = V
    Vx[:, P:] = V[:, p0 + sel]
    Vx[rs, P:] = cand
    sub_nxt = np.where(own, P + gid, sub_nxt)
    if warm.bases is not None:
        start = WarmStart(bases=warm.bases[sel])
    else:
        start = WarmStart(supports=[warm.supports[g] for g in sel.tolist()])
    sol = bs.solve_factored(Vx, sub_nxt, cost[cols], gamma, sub_ptr, start,
                            lambda t: where(int(sel[t])), repair=False)
    return sol, sub_ptr, cols


def _step(game, block: _Block, bs: BlockSolver, L, U, Lout=None, Uout=None, *,
          goal_order: bool = False, skip_below: float = 0.0, floor: float = 1.0) -> None:
    r"""One certified update of a block from L and U, written to Lout/Uout (default in place).

    The block is processed in chunks of positions (:data:`CHUNK_ACTIONS`). With in-place
    output the sweep is Gauss-Seidel: a chunk reads the values the previous chunks just wrote,
    and inside a chunk the exact backend solves the games last to first (positions far from
    the start, which are mostly those near the goal, first) or, with ``goal_order``, in
    goal-distance order (increasing lower bound: blue's support columns lead, on red's stay
    row, to states of lower value, so these are mostly solved before the states that read
    them), each reading the certified bounds of the games before it (``gauss_seidel`` of
    :meth:`~adgt.matrix_games.BlockSolver.solve_factored`, which computes them with the
    rounding below, bit for bit). That keeps the bracket valid because each update is a
    certified bound of a monotone operator; with the self-loop steps below it took the
    sweeps of a 10 x 10 road grid from 240 to 77 and of the paper-size game from 201 to 80
    (last to first in position order; goal-distance order: 98 to 88 on the paper-size game).

    Closed states. In place with the exact backend, a state whose relative bracket
    (:func:`~adgt._brackets.relative_gap` with ``floor``) is at most ``skip_below`` is not
    solved again: its values and strategies stay, and the inequalities that prove them
    (:math:`T_x L \ge L`, :math:`T_y U \le U` at the state) still hold, as the other
    states' bounds only move towards the value and T is monotone. The games solved after it
    read its stored bounds, so the bracket stays exactly what the final verification checks.

    Self loops. Where red stays and blue waits with probability :math:`\rho`, the plain
    update closes the state's own error only by the factor :math:`\rho` per sweep (red making
    blue wait is what sets the number of sweeps). There a second, certified update is tried:
    with every other value fixed, the state's value is the fixed point of
    :math:`\varphi(v) = \mathrm{val}\,\mathcal Q(v)` (v in the stay/wait entry only), whose
    slope near the iterate is :math:`\rho`; a Newton step predicts it, and the stage game is
    solved again with the step's value ``c`` in its self entry. For the lower iterate, red's
    certificate :math:`\ell \le \varphi(c)` with :math:`\ell \ge c` proves
    :math:`c \le v^*_\varphi` (:math:`\varphi(v) - v` decreases, as :math:`\gamma < 1`),
    hence :math:`\ell \le \varphi(v^*_\varphi) = v^*_\varphi \le V^*(s)` (monotonicity in
    the other values, which are lower bounds); the upper iterate is the mirror image. The new
    strategy then satisfies :math:`T_x L \ge L` (resp. :math:`T_y U \le U`) at the state with
    the stored value, since that value lies between ``c`` and the certificate, so the final
    verification proves it like any other update.
    """
    k, a = block.k, block.alpha
    ptr = game.act_ptr
    gamma = game.model.discount
    Lout = L if Lout is None else Lout
    Uout = U if Uout is None else Uout
    chunks = _position_chunks(game)
    if block.sup_lo is None:
        block.sup_lo = [None] * len(chunks)
        block.sup_up = [None] * len(chunks)
    rs = block.rows.index(k)
    self_loops = len(block.rows) > 1 and gamma < 1.0
    in_place = Lout is L and Uout is U

    for c, (p0, p1) in enumerate(chunks):
        c0, c1 = int(ptr[p0]), int(ptr[p1])
        cptr = ptr[p0:p1 + 1] - c0

        def where(g: int, p0: int = p0) -> str:
            nodes = [game.model.nodes[i] for i in game.positions[p0 + g]]
            return f"state (positions {nodes}, graph {game.model.graphs[k]}, ammo {a})"

        if block.keep is None:
            cols, qptr = slice(c0, c1), cptr
            gathered = game.act_next[cols], game.act_cost[cols, k]  # views
        else:
            cols, qptr, gathered = block.kept_columns(c, c0, c1, cptr, game)
        nxt, cost = gathered  # the stage games' payoffs gamma V[:, nxt] + cost (stage_payoffs)
        games = None
        if in_place and bs.solver == "exact" and (goal_order or skip_below > 0):
            games = _open_games(L[a, k, p0:p1], U[a, k, p0:p1], skip_below, floor, goal_order)
            if not games.size:
                continue
        VL, VU = value_rows(game, L, k, a), value_rows(game, U, k, a)
        nq = cost_roundings(game)
        solL = bs.solve_factored(VL, nxt, cost, gamma, qptr, block.sup_lo[c], where,
                                 gauss_seidel=(rs, p0, False, nq) if in_place else None,
                                 games=games)
        block.sup_lo[c] = solL.warm
        lowL, xL = solL.lower, solL.x
        solU = bs.solve_factored(VU, nxt, cost, gamma, qptr, block.sup_up[c], where,
                                 extra_supports=solL.warm.supports,
                                 gauss_seidel=(rs, p0, True, nq) if in_place else None,
                                 games=games)
        block.sup_up[c] = solU.warm
        upU, yU = solU.upper, solU.y
        # outward rounding: lowL / upU are floating-point sums of non-negative terms; make
        # them rigorous bounds of the exact stage values for the exactly normalised x and y
        # (with 4x the roundings: the slack left at each state then also covers the margin
        # of the residual-form check of adgt.certify, so the final verification passes)
        m = xL.shape[1]
        lowL = round_down(lowL / xL.sum(axis=1), 4 * (nq + 2 * m + 6))
        starts = qptr[:-1]
        support = np.add.reduceat((yU > 0).astype(np.int64), starts)
        upU = round_up(upU / np.add.reduceat(yU, starts), 4 * (nq + 2 * support + 6))
        for sol, bound in ((solL, lowL), (solU, upU)):
            if sol.bound is not None:  # the bounds the later games of the sweep read
                written = ~np.isnan(sol.bound)
                bound[written] = sol.bound[written]
        oldL, oldU = L[a, k, p0:p1], U[a, k, p0:p1]
        closed = np.zeros(p1 - p0, dtype=bool)
        if games is not None:  # the closed states keep their bounds (no self-loop step)
            closed[:] = True
            closed[games] = False
            lowL[closed], upU[closed] = oldL[closed], oldU[closed]
        if self_loops:
            _self_loop_updates(bs, block, c, nxt, cost, gamma, qptr, (p0, p1), rs, where,
                               (solL, lowL, xL, oldL, VL), (solU, upU, yU, oldU, VU), nq, m)
        if p0 <= game.terminal < p1:
            lowL[game.terminal - p0] = 0.0
            upU[game.terminal - p0] = 0.0
        acc_lo = (lowL >= oldL) & ~closed
        acc_up = (upU <= oldU) & ~closed
        Lout[a, k, p0:p1] = np.where(acc_lo, lowL, oldL)
        Uout[a, k, p0:p1] = np.where(acc_up, upU, oldU)
        block.x[p0:p1][acc_lo] = xL[acc_lo]
        block.replace_blue(p0, p1, acc_up, yU, qptr,
                           None if block.keep is None else cols, c0)
    block.iterations += 1


#: A sub-game's states whose relative bracket is at most this fraction of its target are not
#: solved again (:func:`_step`): the other states' last digits cost the sweeps, these cost
#: stage games without moving the largest gap (on the paper-size game half the stage games
#: at the same 88 sweeps; 0.3 and 0.5 save another 9 % and 11 % of them, at final states
#: left nearer the target).
SKIP_CLOSED = 0.1


def _open_games(L: NDArray[np.float64], U: NDArray[np.float64], skip_below: float,
                floor: float, goal_order: bool) -> NDArray[np.int64]:
    """The states of one chunk to solve, those whose relative bracket is above ``skip_below``
    (all for 0), in goal-distance order (increasing ``L``, ties by position) or last to
    first."""
    order = np.argsort(L, kind="stable") if goal_order else np.arange(L.size)[::-1]
    if skip_below <= 0:
        return order
    return order[relative_gap(L, U, floor)[order] > skip_below]


def _self_loop_updates(bs: BlockSolver, block: _Block, c: int, nxt, cost, gamma: float, qptr,
                       span: tuple[int, int], rs: int, where, lower: tuple, upper: tuple,
                       nq: int, m: int) -> None:
    """The certified self-loop updates of :func:`_step` (see its notes) for one chunk, in
    place: ``lower = (solL, lowL, xL, oldL, VL)`` and ``upper = (solU, upU, yU, oldU, VU)``."""
    p0, p1 = span
    solL, lowL, xL, oldL, VL = lower
    solU, upU, yU, oldU, VU = upper
    own, owner = block.wait_columns(c, nxt, qptr, p0)
    if not own.size:
        return
    for side in ("lower", "upper"):
        sol, x_red = (solL, xL) if side == "lower" else (solU, solU.x)
        wait = np.zeros(p1 - p0)
        wait[owner] = sol.y[own]
        rho = gamma * x_red[:, rs] / x_red.sum(axis=1) * wait
        new, old = (lowL, oldL) if side == "lower" else (upU, oldU)
        moved = new > old if side == "lower" else new < old
        sel = np.flatnonzero((rho > SELF_LOOP_MIN) & moved & (rho < 1.0))
        if not sel.size:
            continue
        cand = old[sel] + SELF_LOOP_REACH * (new[sel] - old[sel]) / (1.0 - rho[sel])
        V = VL if side == "lower" else VU
        s2, sptr, scols = _self_loop_step(bs, V, nxt, cost, gamma, qptr, p0, rs, sel,
                                          cand, sol.warm, where)
        if side == "lower":
            b2 = round_down(s2.lower / s2.x.sum(axis=1), 4 * (nq + 2 * m + 6))
            good = (b2 >= cand) & (b2 > lowL[sel])
            lowL[sel[good]] = b2[good]
            xL[sel[good]] = s2.x[good]
        else:
            sup2 = np.add.reduceat((s2.y > 0).astype(np.int64), sptr[:-1])
            b2 = round_up(s2.upper / np.add.reduceat(s2.y, sptr[:-1]),
                          4 * (nq + 2 * sup2 + 6))
            good = (b2 <= cand) & (b2 < upU[sel])
            upU[sel[good]] = b2[good]
            take = np.repeat(good, np.diff(sptr))
            yU[scols[take]] = s2.y[take]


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
                     stall_exit: bool = False, tight: bool = False,
                     bases: list[tuple] | None = None) -> tuple[int, list[float], bool, int]:
    """Iterate sub-game (blk.k, blk.alpha) until its relative bracket is below ``target``.

    Updates ``L[a, k]``, ``U[a, k]`` and ``blk`` in place; returns
    ``(sweeps, history, converged, kept_columns)``. With ``stall_exit`` it stops early when
    the bracket closes too slowly to reach the target within ``max_iter`` (:func:`_stalls`).
    The sweeps run in goal-distance order and leave out the states closed to
    :data:`SKIP_CLOSED` times the target (:func:`_step`), except with ``tight`` (the
    iteration before ``polish="full"``), which sweeps every state last to first: the
    strategy iteration after it then starts from the iterates it has always had, so no
    tight bracket gets wider. ``bases``: the previous ammo level's :meth:`_Block.final_bases`
    of the same graph, the first sweep's warm start (its stage games have the same rows and
    mostly the same equilibrium supports); ``blk.bases`` is then set to this sub-game's.
    """
    a, k = blk.alpha, blk.k
    sweeps, history, converged, kept = 0, [], True, 0
    if prune:
        blk.keep = undominated_columns(game, L, U, k, a)
        kept += int(blk.keep.sum())
        pruned_at = float(np.max(U[a, k] - L[a, k]))
    if bases is not None:
        blk.adopt_bases(bases, game)
    while True:
        # (after a sweep: the gap it appended, of the same L and U)
        g = history[-1] if history else float(relative_gap(L[a, k], U[a, k], floor).max())
        if g <= target:
            break
        width = float(np.max(U[a, k] - L[a, k]))
        if prune and solver == "exact" and width < PRUNE_REFRESH * pruned_at:
            # (only the exact backend's bases are carried over; re-pruning would
            # cost the cvxpy backends their square-support warm starts)
            # the bracket shrank: prune again (dropped columns stay dropped)
            blk.refresh_keep(_prune_kept(game, blk, L, U), game)
            kept += int(blk.keep.sum())
            pruned_at = width
        if blk.iterations >= max_iter:
            converged = False
            break
        before = (L[a, k].copy(), U[a, k].copy())
        if tight:
            _step(game, blk, bs, L, U)
        else:
            _step(game, blk, bs, L, U, goal_order=True, skip_below=SKIP_CLOSED * target,
                  floor=floor)
        sweeps += 1
        history.append(float(relative_gap(L[a, k], U[a, k], floor).max()))
        if np.array_equal(before[0], L[a, k]) and np.array_equal(before[1], U[a, k]):
            converged = False  # stalled: no certified progress possible
            break
        if stall_exit and _stalls(history, target, max_iter - blk.iterations):
            converged = False
            break
    blk.bases = None if tight or solver != "exact" else blk.final_bases(game)
    blk.keep, blk._kept = None, {}  # only needed while the sub-game iterates
    blk.sup_lo = blk.sup_up = None
    return sweeps, history, converged, kept


def _subgame_task(game: JointStateGraph, blk: _Block, L, U, target: float, max_iter: int,
                  prune: bool, solver: str, floor: float, stall_exit: bool = False,
                  tight: bool = False, bases: list[tuple] | None = None):
    """One sub-game on a worker: a process (picklable arguments and results) or a thread."""
    bs = BlockSolver(solver)
    out = _iterate_subgame(game, blk, bs, L, U, target, max_iter, prune, solver, floor,
                           stall_exit, tight, bases)
    return L[blk.alpha, blk.k], U[blk.alpha, blk.k], blk, out, bs.stats


def solve(model: Model, *, method: str = "layered", solver: str = "exact",
          tol: float = 1e-7, max_iter: int = 10_000, reduce: bool = True,
          game: JointStateGraph | None = None, prune: bool = True,
          polish: bool | str | None = None, executor: Executor | None = None,
          workers: int = 1) -> SolveResult:
    """Solve the game: certified value bracket and equilibrium strategies at every state.

    Over 80 lines only through this docstring, which documents every option; the body is a
    short dispatcher (check, build, run one method, polish, verify, warn).

    Parameters
    ----------
    model : Model
        The validated scenario.
    method : {"layered", "full"}
        Ammo-layered sub-game decomposition (default) or value iteration on the full game.
    solver : {"exact", "clarabel", "highs"}
        Stage-game backend: ``"exact"`` (default) is the vectorised batched simplex of
        :mod:`adgt.matrix_games.exact`, warm-started from the previous sweep's bases;
        ``"clarabel"`` and ``"highs"`` solve the stage games as cvxpy problems. Either way a
        game that fails is retried with another backend before a
        :class:`~adgt.errors.SolverError` is raised.
    tol : float
        Width of the certified bracket at which to stop: ``U - L <= tol * max(U, floor)`` at
        every state, with ``floor`` the smallest positive weight of the model
        (:func:`~adgt._brackets.value_floor`), so that a value of 0 converges too.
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
        (e.g. a ``ThreadPoolExecutor``, a ``ProcessPoolExecutor`` or
        ``dask.distributed.Client.get_executor()``). The result is identical to the serial
        one. Threads suit the exact backend (its kernels release the GIL and the sub-games
        share the game's arrays: 1.3-1.5x on 2 cores, ``docs/performance.md``); the cvxpy
        backends hold the GIL and need processes. Default: serial (or ``workers`` threads).
    workers : int
        Threads of this process. The memory guard's exact count and the joint state graph
        are built by that many threads (:meth:`JointStateGraph.from_model`), and with the
        exact backend and no ``executor`` the K sub-games of each layer run on a pool of that
        many threads. The result is that of ``workers=1`` (serial) bit for bit. Default 1.
    polish : bool, {"tol", "full"} or None, optional
        Tighten the bracket with exact best responses and strategy iteration
        (:func:`polish_bracket`); every candidate enters only through the rigorous check.
        ``"tol"`` (also what True means) does only the work ``tol`` asks: one pair of best
        responses to the returned strategies (their exploitability, reused by
        :func:`~adgt.evaluation.check_equilibrium`; the bracket takes them where they are
        tighter) and, where value iteration stalled, strategy iteration until the bracket
        meets ``tol``. ``"full"`` goes on to about 1e-12 relative: up to
        :data:`~adgt.polish.POLISH_ROUNDS` strategy-iteration rounds after a converged value
        iteration (on the paper-size game about twice the value iteration's time). False:
        value iteration only. Default (None): ``"tol"`` when the game has at most
        :data:`POLISH_MAX_CHOICES` (state, blue action) pairs, else False.

    Returns
    -------
    SolveResult or BayesResult
        For a model with ``red.types`` (blue does not know red's ammo), the
        :class:`~adgt.bayes.BayesResult` of :func:`adgt.bayes.solve_typed`; ``method``,
        ``reduce``, ``prune``, ``polish`` and ``workers`` apply to its full-information solves.
        Otherwise the bracket is proved by a final verification pass (:mod:`adgt.certify`):
        ``stage_stats["verified"]``. ``converged`` is True only when it is proved and meets
        ``tol``; otherwise a :class:`~adgt.errors.ConvergenceWarning` is emitted and the
        bracket reached is still valid.

    Raises
    ------
    OptionError
        For an unknown method, solver or polish mode, or a tolerance outside (0, 1).
    SolverError
        When a stage game cannot be solved, or the bounds cross (a defect, never clamped).
    """
    _check_options(method, solver, tol, max_iter, workers)
    mode = _polish_mode(polish)
    if model.is_typed:  # red's type is private: the incomplete-information game
        from .bayes import solve_typed

        return solve_typed(model, solver=solver, tol=tol, max_iter=max_iter, method=method,
                           reduce=reduce, prune=prune, polish=polish, workers=workers)
    # refuse before building; where the guard must count the game exactly it builds it
    t0, t_guard = time.perf_counter(), 0.0
    if game is None:
        size, game = check_and_build(model, reduce=reduce, workers=workers)
        t_guard = time.perf_counter() - t0 if game is not None else 0.0
    else:
        size = check_resources(model, reduce=reduce, game=game, workers=workers)
    check_discount(model)
    # a small game runs the kernels as Python: no numba to load (the same bits, adgt._jit)
    with interpreted(kernel_work(size)):
        return _solve(model, method, solver, tol, max_iter, reduce, game, prune, polish, mode,
                      executor, workers, t_guard)


def kernel_work(size) -> int:
    """The size that decides whether a solve's kernels run as Python (:mod:`adgt._jit`):
    the stage-game entries of one sweep, ``(ammo + 1) K`` blocks of A columns times at most
    K red moves, from a :class:`~adgt.resources.GameSize` or a built game."""
    K = size.num_graphs
    return int(size.num_ammo) * K * int(size.num_actions) * K


def _solve(model: Model, method: str, solver: str, tol: float, max_iter: int, reduce: bool,
           game: JointStateGraph | None, prune: bool, polish: bool | None, mode: str,
           executor: Executor | None, workers: int, t_guard: float = 0.0) -> SolveResult:
    """The body of :func:`solve` after its checks (``t_guard``: seconds of the memory guard,
    the build when it built the game)."""
    t0 = time.perf_counter()
    if game is None:
        game = JointStateGraph.from_model(model, reduce=reduce, workers=workers)
    t_build = time.perf_counter() - t0 + t_guard
    start = _start(game, method, solver)
    if polish is None:
        polish = game.num_actions * game.num_graphs * game.num_ammo <= POLISH_MAX_CHOICES
    polish = bool(polish)
    skip = polish_fits(model, game) if polish else None
    if skip is not None:  # its best-response MDPs would not fit: say so, solve without it
        warnings.warn(skip, UserWarning, stacklevel=3)
        polish = False
    if method == "layered":
        with contextlib.ExitStack() as stack:
            if executor is None and workers > 1 and solver == "exact":
                executor = stack.enter_context(
                    ThreadPoolExecutor(workers, thread_name_prefix="adgt-subgames"))
            run = _layered(game, start, tol, max_iter, prune, solver, polish, executor,
                           tight=polish and mode == "full")
    else:
        run = _full(game, start, tol, max_iter, polish)
    res = _assemble(game, start, run, method, solver, tol, max_iter, t_build)
    if skip is not None:
        res = replace(res, stage_stats={**res.stage_stats, "polish_skipped": skip})
    if polish and mode == "full":
        # closed: tighten with a few rounds while each shrinks the bracket by a tenth and it
        # is not yet narrow everywhere; stalled: strategy iteration while it makes progress
        res = (polish_bracket(res, rounds=POLISH_ROUNDS, progress=POLISH_PROGRESS,
                              target=POLISH_TARGET, from_strategies=False)
               if run.converged else
               polish_bracket(res, rounds=STRATEGY_ITERATION_ROUNDS, progress=1 - 1e-3))
    elif polish:
        # closed: the tolerance is met, so only the returned strategies' own best responses
        # (their exploitability); stalled: strategy iteration until the bracket meets tol
        res = (polish_bracket(res, rounds=0) if run.converged else
               polish_bracket(res, rounds=STRATEGY_ITERATION_ROUNDS, progress=1 - 1e-3,
                              target=tol))
    t1 = time.perf_counter()
    res = _final_verification(res, start.L0, start.U0, start.strategies)
    stats = {**res.stage_stats, "verification_seconds": run.verify_seconds
             + time.perf_counter() - t1}
    res = replace(res, wall_time_s=time.perf_counter() - t0, stage_stats=stats)
    if not res.converged:
        lo, up = res.interval()
        why = ill_conditioning(res) if stats["verified"] else None
        if why is not None:
            res = replace(res, stage_stats={**res.stage_stats, "open_reason": why})
        warnings.warn(
            f"the certified bracket did not close (method {method}, {run.sweeps} sweeps"
            f"{'' if stats['verified'] else ', verification failed'}): start-state value in "
            f"[{lo!r}, {up!r}]" + (f"; {why}" if why else ""), ConvergenceWarning,
            stacklevel=3)
    return res


def ill_conditioning(res: SolveResult) -> str | None:
    """Why a proved bracket cannot be expected to close in double precision, or None.

    A stage cost c next to a continuation value V is resolved only to about :math:`u V`
    (:data:`~adgt.certify.UNIT_ROUNDOFF`), so where the smallest positive weight is below
    ``u * max(U) / tol`` the bracket's last digits are round-off: weights of 1e-9 next to
    values of 1e9, or a wait of 1e-9 at gamma = 1 next to values of 6 (where red's
    equilibrium switches with a probability of about 1e-10). The text says what to do.
    """
    w = res.model.weights[res.model.weights > 0]
    U = res.v_upper[np.isfinite(res.v_upper)]
    if not (w.size and U.size):
        return None
    w_min, v_max = float(w.min()), float(U.max())
    ratio = v_max / w_min
    if ratio * UNIT_ROUNDOFF <= res.tol:
        return None
    return (f"the game is ill-conditioned for double precision: weights as small as "
            f"{w_min!r} next to values up to {v_max:.6g} (ratio {ratio:.1e} > tol / u = "
            f"{res.tol / UNIT_ROUNDOFF:.1e}); rescale or merge the smallest weights (e.g. into one "
            f"larger common value), or accept this proved bracket with a tol of at "
            f"least {_round_up(res.gap)}")


def _round_up(x: float) -> str:
    """``x`` with two significant digits, rounded up (a tol that the gap meets)."""
    if not (math.isfinite(x) and x > 0):
        return f"{x:.1e}"
    e = math.floor(math.log10(x)) - 1
    m = math.ceil(x / 10.0**e)
    if m >= 100:
        m, e = m // 10 + (m % 10 > 0), e + 1
    return f"{m / 10:.1f}e{e + 1:+03d}"


def _polish_mode(polish: bool | str | None) -> str:
    """The polish mode of ``solve(polish=...)``: ``"full"`` or ``"tol"`` (also for True,
    False and None, whose on/off is decided by the caller); OptionError otherwise."""
    if polish is None or isinstance(polish, bool):
        return "tol"
    if isinstance(polish, str) and polish in POLISH_MODES:
        return polish
    raise OptionError(f"polish: expected True, False, None or one of "
                      f"{', '.join(map(repr, POLISH_MODES))}, got {polish!r}")


def _check_options(method: str, solver: str, tol: float, max_iter: int,
                   workers: int = 1) -> None:
    """Raise OptionError for an unknown method or solver, or a bad tolerance, limit or
    thread count."""
    if method not in METHODS:
        raise OptionError(f"method: unknown method {method!r}; choose one of {', '.join(METHODS)}")
    if solver not in SOLVERS:
        raise OptionError(f"solver: unknown solver {solver!r}; choose one of {', '.join(SOLVERS)}")
    if not (isinstance(tol, float | int) and 0 < tol < 1):
        raise OptionError(f"tol: must be a number in (0, 1), got {tol!r}")
    if not (isinstance(max_iter, int) and max_iter >= 1):
        raise OptionError(f"max_iter: must be an integer >= 1, got {max_iter!r}")
    check_workers(workers)


@dataclass
class _Start:
    """The verified starting point of both methods.

    ``U0`` is a super-solution proved for blue's security strategy (``T_y0 U0 <= U0``),
    ``L0 = 0`` a sub-solution for red's "never switch" (costs are >= 0); ``strategies`` are
    the result arrays of those strategies, ``blocks`` the iterate state per (ammo, graph).
    """

    blocks: dict[tuple[int, int], _Block]
    bs: BlockSolver
    L0: NDArray[np.float64]
    U0: NDArray[np.float64]
    strategies: dict
    J_lo: NDArray[np.float64]
    J_up: NDArray[np.float64]


@dataclass
class _Run:
    """What an iteration method returns: the bracket, the blocks' strategies and counters."""

    L: NDArray[np.float64]
    U: NDArray[np.float64]
    blocks: dict[tuple[int, int], _Block]
    sweeps: int = 0
    history: list[float] = field(default_factory=list)
    converged: bool = True
    kept: int = 0
    verify_seconds: float = 0.0


def _start(game: JointStateGraph, method: str, solver: str) -> _Start:
    """Blocks with blue's security strategy and the verified starting bracket [L0, U0]."""
    A1, K, P = game.num_ammo, game.num_graphs, game.num_positions
    J_up = upper_bound(game)
    J_lo = lower_bound(game)
    Dbar = worst_case_distances(game.model)[game.positions].sum(axis=1)
    # blue's security action per (k, p): argmin C_k + D_bar(p+)
    # (float ties, e.g. 2e-9 + 2e9 == 2e9, go to the action closer to the goal)
    sec = np.stack([segment_argmin_factored(game.act_cost[:, k], Dbar, game.act_next, 1.0,
                                            game.act_ptr) for k in range(K)])
    bs = BlockSolver(solver)
    free, free_act = _zero_cost_states(game)
    blocks = {}
    for a in range(A1):
        for k in range(K):
            blue0 = np.where(free[a, k], free_act[a, k], sec[k]) if free[a, k].any() else sec[k]
            blocks[(a, k)] = _Block(game, k, a, blue0)
    strat = block_strategy_arrays(game, blocks)
    # a verified super-solution for the security strategy: U0 with T_y0 U0 <= U0 (0 where
    # blue's free action keeps every cost at 0 whatever red does)
    U0 = np.broadcast_to(J_up if method == "layered" else Dbar, (A1, K, P)).copy()
    U0[free] = 0.0
    U0[:, :, game.terminal] = 0.0
    U0, ok = inflate_upper(game, U0, strat["blue_ptr"], strat["blue_act"], strat["blue_prob"])
    if not ok.all():
        raise SolverError("could not prove the starting upper bound (blue security strategy) at "
                          + _state_name(game, np.argwhere(~ok)[0]))
    L0 = np.zeros((A1, K, P))  # T_x 0 >= 0 for red's "never switch": costs are >= 0
    return _Start(blocks, bs, L0, U0, strat, J_lo, J_up)


def _zero_cost_states(game: JointStateGraph) -> tuple[NDArray[np.bool_], NDArray[np.int64]]:
    r"""The states where blue can keep every future cost at exactly 0, and an action that does.

    The greatest set Z of states such that at each state of Z some blue action costs exactly
    0 on the current graph and leads, after every red move, to a state of Z (the goal is in
    Z). Playing that action in Z costs nothing forever against every red strategy, so
    :math:`V^* = 0` on Z and ``U = 0`` is a super-solution there (e.g. ``wait_cost: 0``: blue
    waits forever). Value iteration alone approaches it only as :math:`(1-\gamma)^{-1}`
    sweeps allow. Only for :math:`\gamma < 1` (models refuse zero weights at
    :math:`\gamma = 1`, where a bound that waits forever would not prove that blue reaches
    the goal, the certificate's promise there).

    Returns ``(Z, action)``, both of shape (ammo + 1, K, P); ``action`` is the lowest such
    global action index at a state of Z off the goal, -1 elsewhere.
    """
    A1, K, P = game.num_ammo, game.num_graphs, game.num_positions
    Z = np.zeros((A1, K, P), dtype=bool)
    act = np.full((A1, K, P), -1, dtype=np.int64)
    model = game.model
    off_goal = model.edges[:, 0] != model.goal
    if model.discount >= 1.0 or not np.any(model.weights[off_goal] == 0.0):
        return Z, act  # (every robot off the goal pays a positive weight: no free action)
    ptr, nxt = game.act_ptr, game.act_next
    pos = np.repeat(np.arange(P), np.diff(ptr))
    zero = (game.act_cost == 0.0) & (pos != game.terminal)[:, None]  # (A, K)
    if not zero.any():
        return Z, act
    cand = [np.flatnonzero(zero[:, k]) for k in range(K)]
    for k in range(K):
        Z[:, k, pos[cand[k]]] = True
    Z[:, :, game.terminal] = True
    while True:  # remove the states whose free actions may leave Z (finitely many steps)
        new = np.zeros_like(Z)
        for a in range(A1):
            for k in range(K):
                j = cand[k]
                ok = Z[game.red_row_index(k, a)][:, nxt[j]].all(axis=0)
                new[a, k, pos[j[ok]]] = True
        new[:, :, game.terminal] = True
        if np.array_equal(new, Z):
            break
        Z = new
    for a in range(A1):
        for k in range(K):
            j = cand[k]
            ok = Z[game.red_row_index(k, a)][:, nxt[j]].all(axis=0) & Z[a, k, pos[j]]
            first = np.full(P, game.num_actions, dtype=np.int64)
            np.minimum.at(first, pos[j[ok]], j[ok])
            act[a, k] = np.where(first < game.num_actions, first, -1)
    Z[:, :, game.terminal] = False  # the goal's [0, 0] is set by the callers
    return Z & (act >= 0), act


def _layered(game: JointStateGraph, start: _Start, tol: float, max_iter: int, prune: bool,
             solver: str, polish: bool, executor: Executor | None, tight: bool = False) -> _Run:
    """The sub-game decomposition: exact ammo level 0, then K sub-games per level (``tight``:
    the sweeps of :func:`_iterate_subgame` before ``polish="full"``)."""
    A1, K = game.num_ammo, game.num_graphs
    floor = value_floor(game.model)
    blocks, bs = start.blocks, start.bs
    run = _Run(start.L0.copy(), start.U0.copy(), blocks)
    L, U = run.L, run.U
    t1 = time.perf_counter()
    _install_ammo_zero(game, blocks, L, U)  # verified discounted shortest paths, or [0, U0]
    run.verify_seconds += time.perf_counter() - t1
    for a in range(A1):
        if a > 0:
            # V*(a) >= V*(a - 1) (red can leave ammo unused), and with red's strategies of
            # layer a - 1 the sub-solution inequality T_x L >= L carries over: layer a's
            # switch rows read L[a - 1] >= L[a - 2], its stay rows the same values as before
            # (layer 1 starts from "never switch", where T_stay L[0] >= L[0] holds)
            L[a] = L[a - 1]
            if a > 1:
                for k in range(K):
                    blocks[(a, k)].x[:] = blocks[(a - 1, k)].x
        target = tol * (a + 1) / A1
        # the first sweep starts from level a - 1's last bases
        bases = [blocks[(a - 1, k)].bases if a > 1 else
                 _stay_bases(game, blocks[(0, k)]) if a == 1 and not tight and solver == "exact"
                 else None for k in range(K)]
        if executor is None or K == 1:
            outcomes = [_iterate_subgame(game, blocks[(a, k)], bs, L, U, target, max_iter,
                                         prune and a > 0, solver, floor, polish, tight,
                                         bases[k])
                        for k in range(K)]
        else:
            # the K sub-games of a layer only read layer a - 1 and themselves
            futures = [executor.submit(_subgame_task, game, blocks[(a, k)], L, U, target,
                                       max_iter, prune and a > 0, solver, floor, polish,
                                       tight, bases[k])
                       for k in range(K)]
            outcomes = []
            for k, fut in enumerate(futures):
                Lk, Uk, blk, out, stats = fut.result()
                L[a, k], U[a, k], blocks[(a, k)] = Lk, Uk, blk
                bs.stats.merge(stats)
                outcomes.append(out)
        for k in range(K if a > 0 else 0):
            blocks[(a - 1, k)].bases = None
        for n_sweeps, hist, ok_, n_kept in outcomes:  # in k order: same as serial
            run.sweeps += n_sweeps
            run.history.extend(hist)
            run.converged &= ok_
            run.kept += n_kept
    return run


def _stay_bases(game: JointStateGraph, blk0: _Block) -> list[tuple] | None:
    """Level 1's start bases from level 0's pure blue strategy (:meth:`_Block.final_bases`
    form): blue's action and the slacks of red's switch rows. Where red's stay row is the
    largest against that action the basis is primal feasible (:func:`_start_basis` of the
    kernel checks it), and optimal where red's stay is. None when blue's level-0 strategy is
    not pure at every position."""
    P = game.num_positions
    if blk0.y_pos.size != P or not np.array_equal(blk0.y_pos, np.arange(P)):
        return None
    rows = game.red_rows(blk0.k, 1)
    rs = rows.index(blk0.k)
    glob = np.empty((P, len(rows)), dtype=np.int64)
    glob[:, 0] = blk0.y_col
    glob[:, 1:] = [-(i + 1) for i in range(len(rows)) if i != rs]
    return [(glob[p0:p1], glob[p0:p1]) for p0, p1 in _position_chunks(game)]


def _full(game: JointStateGraph, start: _Start, tol: float, max_iter: int,
          polish: bool) -> _Run:
    """Jacobi value iteration on the whole game (an independent check of the layered one)."""
    floor = value_floor(game.model)
    run = _Run(start.L0.copy(), start.U0.copy(), start.blocks)
    L, U = run.L, run.U
    while True:
        g = float(relative_gap(L, U, floor).max())
        if g <= tol:
            break
        if run.sweeps >= max_iter:
            run.converged = False
            break
        Lold, Uold = L, U
        L, U = L.copy(), U.copy()
        for blk in start.blocks.values():  # Jacobi sweep: read the old iterate, write the new
            _step(game, blk, start.bs, Lold, Uold, L, U)
        run.sweeps += 1
        run.history.append(float(relative_gap(L, U, floor).max()))
        if np.array_equal(Lold, L) and np.array_equal(Uold, U):
            run.converged = False
            break
        if polish and _stalls(run.history, tol, max_iter - run.sweeps):
            run.converged = False
            break
    run.L, run.U = L, U
    return run


def _assemble(game: JointStateGraph, start: _Start, run: _Run, method: str, solver: str,
              tol: float, max_iter: int, t_build: float) -> SolveResult:
    """The result of an iteration method (bounds checked for crossing, never clamped)."""
    A1, K, P = game.num_ammo, game.num_graphs, game.num_positions
    _check_crossing(game, run.L, run.U)
    strategies = strategy_policies(game, **block_strategy_arrays(game, run.blocks))
    gap = float(relative_gap(run.L, run.U, value_floor(game.model)).max())
    return SolveResult(
        game=game, v_lower=run.L, v_upper=run.U, **strategies, gap=gap, bound_lower=start.J_lo,
        bound_upper=np.broadcast_to(start.J_up, (A1, K, P)).copy(), num_iter=run.sweeps,
        converged=run.converged, method=method, solver=solver, tol=tol, max_iter=max_iter,
        wall_time_s=0.0, build_time_s=t_build, history=run.history,
        stage_stats={**start.bs.stats.to_dict(), "kept_columns": run.kept,
                     "value_iteration_converged": run.converged},
    )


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
        blocks[(0, k)].set_pure(segment_argmin_factored(game.act_cost[:, k], V0[k],
                                                        game.act_next, gamma, game.act_ptr))
    strat = block_strategy_arrays(game, blocks)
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


def _final_verification(res: SolveResult, L0, U0, start: dict) -> SolveResult:
    """Prove the returned bracket from the returned strategies (:func:`verify_bracket`).

    A bracket that fails is raised/lowered by the round-off it needs with the same
    strategies; if that cannot be proved either, the verified starting bracket (the
    security strategy's bound and 0) is returned, not converged. The check is not repeated
    when the polish already made it on exactly these arrays (:func:`~adgt.polish.take_proof`:
    the same result and game objects, every array bit for bit what was checked).
    """
    game = res.game
    floor = value_floor(res.model)
    L, U = res.v_lower, res.v_upper
    cur = _current(res)
    ver = take_proof(res)
    if ver is None:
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
    return replace(res, v_lower=L0, v_upper=U0, **strategy_policies(game, **start), gap=gap,
                   converged=False, stage_stats=stats, polished=False, best_response_values=None)
