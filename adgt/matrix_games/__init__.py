"""Zero-sum matrix games: red picks a row (maximiser), blue a column (minimiser).

For a payoff matrix :math:`\\mathcal Q \\in \\mathbb R^{m \\times n}` the value is
:math:`\\max_x \\min_y x^T \\mathcal Q y = \\min_y \\max_x x^T \\mathcal Q y`. A family of
interchangeable backends (as networkx's ``algorithms/shortest_paths``), each returning the same
solution objects (:mod:`~adgt.matrix_games.solution`):

- :mod:`~adgt.matrix_games.exact`: the batched revised simplex (compiled per-game kernel in
  :mod:`~adgt.matrix_games._kernels`, a numpy reference), ``solver="exact"``, the default;
- :mod:`~adgt.matrix_games.lp`: each game as a cvxpy LP, ``solver="clarabel"`` or ``"highs"``;
- :mod:`~adgt.matrix_games.support`: square-support warm starts and purification;
- :mod:`~adgt.matrix_games.block`: the drivers (:func:`solve_matrix_game` for one game,
  :class:`BlockSolver` for a CSR block of games), which dispatch to the backends.

Every solution carries a *certificate*: for any mixed x and y,
:math:`\\min_b (x^T\\mathcal Q)_b \\le \\mathrm{val}(\\mathcal Q) \\le \\max_r (\\mathcal Q y)_r`.
"""

from .block import BlockSolver, BlockStats, solve_matrix_game
from .lp import CvxpyGameSolver, solve_with_fallback
from .solution import (
    CVXPY_SOLVERS,
    OPTIMAL,
    OPTIMAL_INACCURATE,
    SOLVERS,
    BlockSolution,
    MatrixGameSolution,
    WarmStart,
    certify,
)

__all__ = [
    "MatrixGameSolution",
    "BlockSolution",
    "WarmStart",
    "solve_matrix_game",
    "solve_with_fallback",
    "certify",
    "CvxpyGameSolver",
    "BlockSolver",
    "BlockStats",
    "SOLVERS",
    "CVXPY_SOLVERS",
    "OPTIMAL",
    "OPTIMAL_INACCURATE",
]
