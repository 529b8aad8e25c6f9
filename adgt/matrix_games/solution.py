"""The solution objects that every matrix-game backend returns, and the certificate.

For a payoff matrix :math:`\\mathcal Q \\in \\mathbb R^{m \\times n}` (red picks a row and
maximises, blue a column and minimises) and any mixed x and y,
:math:`\\min_b (x^T\\mathcal Q)_b \\le \\mathrm{val}(\\mathcal Q) \\le \\max_r (\\mathcal Q y)_r`,
so ``gap = max(Q y) - min(x^T Q)`` bounds both players' error, exactly and cheaply in numpy
(:func:`certify`). One game is a :class:`MatrixGameSolution`; a CSR block of games (all
sharing the m rows) is a :class:`BlockSolution`, whatever backend solved it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["MatrixGameSolution", "BlockSolution", "WarmStart", "certify", "SOLVERS",
           "CVXPY_SOLVERS", "OPTIMAL", "OPTIMAL_INACCURATE"]

OPTIMAL = "optimal"
OPTIMAL_INACCURATE = "optimal_inaccurate"
#: Canonical backend names accepted by ``solver=`` (the first is the default).
SOLVERS = ("exact", "clarabel", "highs")
#: The backends that go through cvxpy.
CVXPY_SOLVERS = ("clarabel", "highs")

#: A square equilibrium support of one game: (rows, local columns), or None.
Support = tuple[tuple[int, ...], tuple[int, ...]] | None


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


@dataclass(frozen=True)
class WarmStart:
    """What a block solve leaves for the next solve of the same block layout.

    Attributes
    ----------
    bases : ndarray of int, shape (G, m), optional
        The exact backend's optimal simplex bases (local encoding of
        :class:`~adgt.matrix_games.exact.ExactBlockResult`).
    supports : list, optional
        The cvxpy backends' square equilibrium supports per game: ``(rows, cols)`` with local
        column indices, or None where the game had no square support.
    """

    bases: NDArray[np.int64] | None = None
    supports: list[Support] | None = None

    def moved(self, old_cols: NDArray[np.int64], old_ptr: NDArray[np.int64],
              new_cols: NDArray[np.int64], new_ptr: NDArray[np.int64]) -> WarmStart | None:
        """The bases carried over to another column subset of the same games.

        The games' columns were the sorted indices ``old_cols`` (game g owning
        ``old_ptr[g]:old_ptr[g + 1]``) and are now ``new_cols`` (``new_ptr``), both numbered
        alike (e.g. global actions). Each basic blue
        column is re-indexed; a game with a basic column that is no longer there restarts
        from the slack basis. None when there are no bases (square supports are dropped).
        """
        if self.bases is None:
            return None
        return WarmStart.localised(self.globalised(old_cols, old_ptr), new_cols, new_ptr)

    def globalised(self, cols: NDArray[np.int64], ptr: NDArray[np.int64]) -> NDArray[np.int64]:
        """The bases (which must be set) with each basic blue column named by its entry of
        ``cols`` (the sorted column numbers of the games, game g owning ``ptr[g]:ptr[g + 1]``,
        e.g. global actions); slack entries stay ``-(i + 1)``."""
        basis = self.bases
        blue = basis >= 0
        return np.where(blue, cols[np.where(blue, ptr[:-1, None] + basis, 0)], basis)

    @staticmethod
    def localised(glob: NDArray[np.int64], cols: NDArray[np.int64], ptr: NDArray[np.int64]
                  ) -> WarmStart:
        """The inverse of :meth:`globalised` for the columns ``cols`` (``ptr``) of the same
        games: a game with a basic column not among its columns gets the slack basis."""
        blue = glob >= 0
        at = np.minimum(np.searchsorted(cols, np.where(blue, glob, 0)), cols.size - 1)
        lost = np.any(blue & (cols[at] != glob), axis=1)
        new = np.where(blue, at - ptr[:-1, None], glob)
        new[lost] = -np.arange(1, glob.shape[1] + 1)
        return WarmStart(bases=new)


@dataclass(frozen=True)
class BlockSolution:
    """Solution of a CSR block of G games sharing m rows (game g owns columns ``ptr[g]:ptr[g+1]``).

    Attributes
    ----------
    lower, upper : ndarray, shape (G,)
        Certificate sums ``min(x^T Q)`` and ``max(Q y)`` of each game: floating-point sums of
        products of the payoffs with the strategies, bounds of the value up to that round-off.
    x : ndarray, shape (G, m)
        Red's strategies.
    y : ndarray, shape (A,)
        Blue's strategies over the CSR columns (each game's slice sums to 1).
    warm : WarmStart
        Pass it back as ``warm=`` to warm-start the next solve of the same block.
    bound : ndarray, shape (G,), or None
        With ``gauss_seidel`` (:meth:`~adgt.matrix_games.BlockSolver.solve_factored`): the
        certified bound each game wrote back into V, NaN where it wrote none.
    """

    lower: NDArray[np.float64]
    upper: NDArray[np.float64]
    x: NDArray[np.float64]
    y: NDArray[np.float64]
    warm: WarmStart
    bound: NDArray[np.float64] | None = None


def certify(Q: NDArray[np.float64], x: NDArray[np.float64], y: NDArray[np.float64],
            status: str = OPTIMAL) -> MatrixGameSolution:
    """Build a :class:`MatrixGameSolution` whose value and gap come from the certificate."""
    lower = float((x @ Q).min())
    upper = float((Q @ y).max())
    return MatrixGameSolution(value=0.5 * (lower + upper), row_strategy=x, col_strategy=y,
                              status=status, gap=max(upper - lower, 0.0))
