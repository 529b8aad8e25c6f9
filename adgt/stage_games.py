"""The stage games of the Shapley operator: the payoff matrices Q(s) of a (graph, ammo) block.

In state :math:`s = (p, k, \\alpha)` red picks a row :math:`k^+ \\in A_{red}(s)` and blue a
column :math:`p^+ \\in A_{blue}(s)` of

.. math:: \\mathcal Q_{k^+ p^+}(s) = C_k(p, p^+) + \\gamma\\, V(p^+, k^+, \\alpha - [k^+ \\ne k])

(paper, Sec. IV). All positions of graph k with ammo :math:`\\alpha` share the rows, so their
stage games form one CSR block (columns grouped per position by ``game.act_ptr``), which
:class:`~adgt.matrix_games.BlockSolver` solves at once.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from .matrix_games.exact import undominated_factored
from .state_space import JointStateGraph

__all__ = ["stage_payoffs", "value_rows", "undominated_columns", "kept_csr"]


def value_rows(game: JointStateGraph, V: NDArray[np.float64], k: int, alpha: int
               ) -> NDArray[np.float64]:
    """The continuation values of block (k, alpha), shape (m, P): row i is
    :math:`V(\\cdot, k^+_i, \\alpha - [k^+_i \\ne k])` for red's i-th move
    ``game.red_rows(k, alpha)[i]`` (one gather, :meth:`JointStateGraph.red_row_index`)."""
    return V[game.red_row_index(k, alpha)]


def stage_payoffs(game: JointStateGraph, V: NDArray[np.float64], k: int,
                  alpha: int, cols: slice | NDArray[np.int64] | None = None
                  ) -> NDArray[np.float64]:
    """The Q matrices of every position in graph ``k`` with ammo ``alpha``.

    Returns an array of shape (m, A): row i is red's i-th move ``game.red_rows(k, alpha)[i]``,
    the columns are all blue actions (CSR over positions by ``game.act_ptr``), or only the
    actions ``cols`` (a slice or an index array of the CSR columns). The solver never builds
    this array: it hands ``value_rows``, ``act_next[cols]`` and ``act_cost[cols, k]`` to
    :meth:`~adgt.matrix_games.BlockSolver.solve_factored`, which computes the same doubles,
    ``fl(fl(gamma v) + c)``, game by game.
    """
    gamma = game.model.discount
    cols = slice(None) if cols is None else cols
    Q = gamma * np.take(value_rows(game, V, k, alpha), game.act_next[cols], axis=1)
    Q += game.act_cost[cols, k]  # in place keeps Q C-ordered (row reductions stay fast)
    return Q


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
    The reference column b is always kept, and the comparison has a margin of
    :math:`10^{-9}\max(1, |\mathcal Q(U)_{rb}|)` (the round-off of the bounds themselves).
    Returns a boolean mask over all actions; the rule runs compiled, with the payoffs
    computed on the fly (:func:`~adgt.matrix_games.exact.undominated_factored`: the same bits
    as :func:`~adgt.stage_games.stage_payoffs`, and no arithmetic beyond the margin, so it is
    bit-identical to the numpy formula of the rule).
    """
    return undominated_factored(game.act_ptr, game.act_next, game.act_cost[:, k],
                                value_rows(game, L, k, alpha), value_rows(game, U, k, alpha),
                                game.model.discount)


def kept_csr(keep: NDArray[np.bool_], ptr: NDArray[np.int64]
             ) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """The kept columns of a CSR block and their CSR pointer: ``(np.flatnonzero(keep),
    new_ptr)``, where game g keeps the columns ``new_ptr[g]:new_ptr[g + 1]`` of the first
    array (``ptr``: the block's pointer; every game non-empty, as the pruning keeps one)."""
    counts = np.add.reduceat(keep, ptr[:-1], dtype=np.int64)
    out = np.zeros(ptr.size, dtype=np.int64)
    np.cumsum(counts, out=out[1:])
    return np.flatnonzero(keep), out
