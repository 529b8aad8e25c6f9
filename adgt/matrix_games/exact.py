"""A vectorised exact solver for blocks of small matrix games (few rows, many columns).

The stage games of the adversarial graph-traversal game have few rows (red's moves, at most K,
typically 2-3) and many columns (blue's joint moves, up to ~1000), and a whole ammo/graph block
of them is solved at once. This module solves every game of such a block by a revised simplex
method, the compiled per-game kernel of :mod:`adgt.matrix_games._kernels` (numba, one game per
loop iteration). The tests check it against the same method batched over the games in NumPy
(``tests/reference/numpy_simplex.py``).

LP. For a payoff matrix :math:`Q \\in \\mathbb R^{m \\times n}` (red rows maximise, blue columns
minimise) shift and scale it to :math:`Q' = (Q - \\min Q)/(\\max Q - \\min Q) + 1 \\ge 1`, which
maps the value affinely and keeps both players' equilibrium strategies. Then (the classical
reduction, e.g. Karlin 1959)

.. math:: \\frac{1}{\\mathrm{val}(Q')} = \\max_{w \\ge 0} \\mathbf 1^T w
          \\quad\\text{s.t.}\\quad Q' w \\le \\mathbf 1,

blue's strategy is :math:`y = w / \\mathbf 1^T w` and red's is :math:`x = u / \\mathbf 1^T u`
with :math:`u` the simplex multipliers of the constraints. The all-slack basis is feasible, so
no phase 1 is needed, and the basis is only :math:`m \\times m`.

Pivoting. Dantzig's rule (largest reduced cost) while pivots make progress, Bland's rule
(smallest index entering and leaving) during a run of degenerate pivots. A cycle consists of
degenerate pivots only, all of which would then follow Bland's rule, which cannot cycle, so the
method terminates on degenerate games (integer payoffs: ties everywhere).

Exactness. Every round refactorises each basis from scratch (a fresh :math:`m\\times m`
inverse: cheap next to pricing n columns, and no drift from product-form updates on nearly
parallel columns, which the discount :math:`1 - 10^{-9}` produces), and x and y are read off the
final basis: both are vertices of the same optimal basis, so their certificate
:math:`\\max(Qy) - \\min(x^TQ)` is at round-off level (~1e-15 relative).
Callers still compute the certificate themselves; a game whose basis did not reach optimality
within the pivot limit is reported in ``ok`` so that the caller can fall back to an LP.

Warm start. Between sweeps of value iteration most games keep their optimal basis. A previous
basis (per game, in a chunk-independent local encoding) is refactorised with the new payoffs;
where it is still primal feasible the simplex continues from it (usually zero or one pivot),
elsewhere it restarts from the slack basis.

References
----------
S. Karlin, *Mathematical Methods and Theory in Games, Programming and Economics*, 1959.
R. G. Bland, "New finite pivoting rules for the simplex method", Math. Oper. Res. 2(2), 1977.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..errors import OptionError

__all__ = ["ExactBlockSolver", "ExactBlockResult", "solve_game_exact", "undominated_mask",
           "undominated_factored", "block_bounds", "refine_strategies"]

#: Implementations of :meth:`ExactBlockSolver.solve`.
KERNELS = ("numba",)


@dataclass
class ExactBlockResult:
    """Solution of a block of games by :class:`ExactBlockSolver`.

    Attributes
    ----------
    x : ndarray, shape (G, m)
        Red's strategies (rows sum to 1).
    y : ndarray, shape (A,)
        Blue's strategies over the CSR columns (each game's slice sums to 1).
    basis : ndarray, shape (G, m)
        Optimal bases in local encoding: ``j >= 0`` is the game's column j, ``-(i + 1)`` the
        slack of row i. Pass it back as ``basis=`` to warm-start the next solve.
    ok : ndarray of bool, shape (G,)
        False where the pivot limit was hit or the basis became singular (the strategies are
        then still probability vectors, but not necessarily optimal).
    pivots : int
        Total simplex pivots.
    warm_hits : int
        Games whose warm basis was still optimal for the new payoffs (no pivot needed).
    scale : ndarray, shape (G,)
        ``max |Q|`` of each game (for relative tolerances).
    lower, upper : ndarray, shape (G,), or None
        The certificate sums of x and y (:func:`block_bounds`), where the solve computed
        them (the compiled kernel does, inside its loop).
    bound : ndarray, shape (G,), or None
        With ``gauss_seidel``: the certified bound written back into V for each game, NaN
        where none was (see :meth:`ExactBlockSolver.solve_factored`).
    """

    x: NDArray[np.float64]
    y: NDArray[np.float64]
    basis: NDArray[np.int64]
    ok: NDArray[np.bool_]
    pivots: int = 0
    warm_hits: int = 0
    scale: NDArray[np.float64] | None = None
    lower: NDArray[np.float64] | None = None
    upper: NDArray[np.float64] | None = None
    bound: NDArray[np.float64] | None = None


@dataclass
class ExactBlockSolver:
    """Solve blocks of matrix games sharing m rows, with CSR columns, by a batched simplex.

    Parameters
    ----------
    max_pivots : int
        Pivot limit per game (beyond it the game is reported as not ``ok``).
    kernel : {"numba"}
        The compiled per-game simplex of :mod:`adgt.matrix_games._kernels`, compiled on first
        use and cached on disk (``NUMBA_CACHE_DIR``), the one implementation.

    Notes
    -----
    The kernel solves one game after the other: warm-basis check, then the simplex.

    Examples
    --------
    >>> Q = np.array([[9.0, 6.0], [3.0, 12.0]])
    >>> res = ExactBlockSolver().solve(Q, np.array([0, 2]))
    >>> res.x.round(12).tolist(), res.y.round(12).tolist()
    ([[0.75, 0.25]], [0.5, 0.5])
    """

    max_pivots: int = 200
    kernel: str = "numba"

    def __post_init__(self) -> None:
        if self.kernel == "numpy":
            raise OptionError("kernel: 'numpy' is no longer a kernel of the solver (the NumPy "
                              "simplex is the tests' reference); use 'numba'")
        if self.kernel not in KERNELS:
            raise OptionError(f"kernel: unknown kernel {self.kernel!r}; choose one of "
                              f"{', '.join(KERNELS)}")

    # ------------------------------------------------------------------ solve
    def solve(self, Q: NDArray[np.float64], ptr: NDArray[np.int64],
              basis: NDArray[np.int64] | None = None) -> ExactBlockResult:
        """Solve every game of a block exactly.

        Parameters
        ----------
        Q : ndarray, shape (m, A)
            Payoffs; game g owns columns ``ptr[g]:ptr[g + 1]``. Red (rows) maximises.
        ptr : ndarray, shape (G + 1,)
            CSR pointer; every game has at least one column.
        basis : ndarray, shape (G, m), optional
            Warm-start bases from a previous solve of the same block layout.

        Returns
        -------
        ExactBlockResult
        """
        Q = np.ascontiguousarray(Q, dtype=np.float64)  # row reductions are slow on F order
        ptr = np.ascontiguousarray(ptr, dtype=np.int64)
        A = Q.shape[1]  # Q as the factored payoffs 1 * Q[:, j] + 0 (exact)
        return _solve_numba(Q, np.arange(A, dtype=np.int64), np.zeros(A), 1.0, ptr, basis,
                            self.max_pivots, None, None)

    def solve_factored(self, V: NDArray[np.float64], nxt: NDArray[np.int64],
                       cost: NDArray[np.float64], gamma: float, ptr: NDArray[np.int64],
                       basis: NDArray[np.int64] | None = None,
                       gauss_seidel: tuple[int, int, bool, int] | None = None,
                       games: NDArray[np.int64] | None = None) -> ExactBlockResult:
        r""":meth:`solve` of the payoffs :math:`Q_{ij} = \gamma V_{i, n_j} + c_j`, which the
        compiled kernel computes game by game instead of reading a stored (m, A) array.

        ``V`` (m, P), ``nxt`` (A,) indices into V's columns, ``cost`` (A,); rounded as
        ``fl(fl(gamma v) + c)`` (the bits of :func:`~adgt.stage_games.stage_payoffs`), so the
        result equals :meth:`solve` of the materialised payoffs. The result carries the
        certificate sums ``lower``, ``upper`` (:func:`block_bounds`, computed in the same
        loop).

        ``gauss_seidel = (row, p0, upper, nq)`` makes the sweep Gauss-Seidel, in place: game
        g's own value is ``V[row, p0 + g]``, the games are solved last to first, and the
        certified bound of each game whose certificate closes (red's, or blue's when
        ``upper``, for payoffs rounded ``nq`` times: ``adgt.shapley._step``'s rounding) is
        written to ``result.bound`` and, where it improves on it, into ``V`` (which must
        then be C-ordered float64: it is modified), so the games after it read it.

        ``games``: solve only these games, in this order (distinct indices; default: all,
        last to first with ``gauss_seidel``, else first to last). A game not listed keeps
        its warm basis (``basis[g]``, or the slack basis), gets pure strategies (red's row
        0, blue's first column: probability vectors that prove nothing) and NaN certificate
        sums and ``bound``; with ``gauss_seidel`` it writes nothing into V.
        """
        V = np.ascontiguousarray(V, dtype=np.float64)
        nxt = np.ascontiguousarray(nxt, dtype=np.int64)
        cost = np.ascontiguousarray(cost, dtype=np.float64)
        ptr = np.ascontiguousarray(ptr, dtype=np.int64)
        if cost.shape != nxt.shape:
            raise ValueError(f"cost: shape {cost.shape}, expected {nxt.shape}")
        if nxt.size and (nxt.min() < 0 or nxt.max() >= V.shape[1]):
            raise ValueError(f"nxt: indices must lie in [0, {V.shape[1]})")
        return _solve_numba(V, nxt, cost, float(gamma), ptr, basis, self.max_pivots,
                            gauss_seidel, games)


def _compiled():
    """The stage-game kernels: compiled (numba, loaded on the first solve), or run as Python
    for a small game (:func:`adgt._jit.kernels`, the same bits)."""
    from .._jit import kernels

    return kernels("adgt.matrix_games._kernels")


def _solve_numba(V: NDArray[np.float64], nxt: NDArray[np.int64], cost: NDArray[np.float64],
                 gamma: float, ptr: NDArray[np.int64], basis: NDArray[np.int64] | None,
                 max_pivots: int, gauss_seidel: tuple[int, int, bool, int] | None,
                 games: NDArray[np.int64] | None) -> ExactBlockResult:
    """:meth:`ExactBlockSolver.solve_factored` by the compiled kernel (C-ordered float64 V,
    int64 nxt and ptr; nxt within V's columns)."""
    _kernels = _compiled()

    m, A = V.shape[0], nxt.size
    G = ptr.size - 1
    _check_csr(ptr, A)
    has_basis = basis is not None
    wb = (np.ascontiguousarray(basis, dtype=np.int64) if has_basis
          else np.zeros((0, m), dtype=np.int64))
    if has_basis and wb.shape != (G, m):
        raise ValueError(f"basis: shape {wb.shape}, expected {(G, m)}")
    x = np.empty((G, m))
    y = np.zeros(A)
    out_basis = np.empty((G, m), dtype=np.int64)
    ok = np.empty(G, dtype=bool)
    scale = np.empty(G)
    lower, upper = np.empty(G), np.empty(G)
    if gauss_seidel is None:
        gs_row, gs_pos, gs_up, gs_n, bound = -1, 0, False, 0, np.empty(0)
    else:
        gs_row, gs_pos, gs_up, gs_n = (int(v) for v in gauss_seidel)
        if not (0 <= gs_row < m and gs_pos >= 0 and gs_pos + G <= V.shape[1]):
            raise ValueError(f"gauss_seidel: row {gs_row} and positions [{gs_pos}, "
                             f"{gs_pos + G}) must lie in V's shape {V.shape}")
        bound = np.full(G, np.nan)
    if games is None:
        games = np.arange(G, dtype=np.int64)[::-1 if gauss_seidel is not None else 1].copy()
    else:
        games = np.ascontiguousarray(games, dtype=np.int64)
        if games.ndim != 1 or (games.size and (games.min() < 0 or games.max() >= G)):
            raise ValueError(f"games: expected indices in [0, {G}), got shape {games.shape}")
    pivots, warm = _kernels.solve_block(V, nxt, cost, gamma, ptr, wb, has_basis, max_pivots, x,
                                        y, out_basis, ok, scale, lower, upper, gs_row, gs_pos,
                                        bool(gs_up), gs_n, bound, games)
    if pivots < 0:
        raise ValueError("games: the indices must be distinct")
    return ExactBlockResult(x, y, out_basis, ok, int(pivots), int(warm), scale, lower, upper,
                            None if gauss_seidel is None else bound)


def refine_strategies(Q: NDArray[np.float64], ptr: NDArray[np.int64], res: ExactBlockResult,
                      games: NDArray[np.int64], max_pivots: int = 200) -> NDArray[np.bool_]:
    """Re-solve ``games`` of a block in the original payoffs with refined arithmetic, in place.

    The simplex of :meth:`ExactBlockSolver.solve` pivots on scaled payoffs; on a nearly
    singular optimal basis (rows or columns that agree up to ~1e-9) the round-off of the
    scaling, amplified by the condition number, leaves certificate gaps of ~1e-8 or stalls the
    pivoting. This continues those games from their bases by a simplex on blue's LP in ``Q``
    itself whose basis solves use iterative refinement with double-double residuals
    (``_kernels.refine_block``), and overwrites ``res.x[g]``, ``res.y`` over the game's
    columns and ``res.basis[g]`` where it ends optimal. The caller's certificate
    (:func:`block_bounds`) decides whether the new strategies close.

    Parameters
    ----------
    Q, ptr
        The block passed to :meth:`ExactBlockSolver.solve`.
    res : ExactBlockResult
        Its result.
    games : ndarray of int
        The games to redo.
    max_pivots : int
        Pivot limit per game.

    Returns
    -------
    ndarray of bool, shape (G,)
        True for the games rewritten.

    Examples
    --------
    >>> Q = np.array([[9.0, 6.0], [3.0, 12.0]])
    >>> res = ExactBlockSolver(max_pivots=0).solve(Q, np.array([0, 2]))
    >>> bool(res.ok[0])
    False
    >>> refine_strategies(Q, np.array([0, 2]), res, np.array([0])).tolist()
    [True]
    >>> res.x.tolist(), res.y.tolist()
    ([[0.75, 0.25]], [0.5, 0.5])
    """
    _kernels = _compiled()

    Q = np.ascontiguousarray(Q, dtype=np.float64)
    ptr = np.ascontiguousarray(ptr, dtype=np.int64)
    _check_csr(ptr, Q.shape[1])
    res.x = np.ascontiguousarray(res.x, dtype=np.float64)
    res.y = np.ascontiguousarray(res.y, dtype=np.float64)
    res.basis = np.ascontiguousarray(res.basis, dtype=np.int64)
    fixed = np.zeros(ptr.size - 1, dtype=bool)
    res.pivots += int(_kernels.refine_block(Q, ptr, np.ascontiguousarray(games, dtype=np.int64),
                                            res.basis, max_pivots, res.x, res.y, fixed))
    return fixed


def undominated_mask(QL: NDArray[np.float64], QU: NDArray[np.float64],
                     ptr: NDArray[np.int64]) -> NDArray[np.bool_]:
    r"""Columns of a CSR block that the bracket cannot prove strictly dominated (compiled).

    With :math:`\mathcal Q(L) \le \mathcal Q(V^*) \le \mathcal Q(U)` the stage payoffs of
    the lower and upper iterate, column j of game g is dropped when
    :math:`\mathcal Q(L)_{rj} > \mathcal Q(U)_{rb} + 10^{-9}\max(1, |\mathcal Q(U)_{rb}|)`
    in every row r, for the column b that minimises :math:`\max_r \mathcal Q(U)_{rb}` (first
    on ties), which is always kept (the rule of :func:`adgt.shapley.undominated_columns`).

    Parameters
    ----------
    QL, QU : ndarray, shape (m, A)
        Stage payoffs of the lower and upper iterate.
    ptr : ndarray, shape (G + 1,)
        CSR pointer of the games.

    Returns
    -------
    ndarray of bool, shape (A,)
        True for the columns to keep.

    Examples
    --------
    >>> QU = np.array([[1.0, 3.0, 2.0], [1.0, 3.0, 0.5]])
    >>> undominated_mask(QU - 0.1, QU, np.array([0, 3])).tolist()
    [True, False, True]
    """
    _kernels = _compiled()

    QL = np.ascontiguousarray(QL, dtype=np.float64)
    QU = np.ascontiguousarray(QU, dtype=np.float64)
    ptr = np.ascontiguousarray(ptr, dtype=np.int64)
    _check_csr(ptr, QL.shape[1])
    if QU.shape != QL.shape:
        raise ValueError(f"QU: shape {QU.shape}, expected {QL.shape}")
    A = QL.shape[1]
    keep = np.empty(A, dtype=bool)
    return _kernels.undominated(ptr, np.arange(A, dtype=np.int64), np.zeros(A), QL, QU, 1.0,
                                keep)


def undominated_factored(ptr: NDArray[np.int64], nxt: NDArray[np.int64],
                         cost: NDArray[np.float64], VL: NDArray[np.float64],
                         VU: NDArray[np.float64], gamma: float) -> NDArray[np.bool_]:
    r""":func:`undominated_mask` of the payoffs :math:`\gamma V_{r, n_j} + c_j`, never stored.

    ``QL = gamma * VL[:, nxt] + cost`` and ``QU = gamma * VU[:, nxt] + cost``, rounded in
    that order, are computed inside the compiled loop game by game (the same rule and the
    same bits as :func:`undominated_mask` of the materialised arrays, without their
    2 m A floats of memory traffic).

    Parameters
    ----------
    ptr : ndarray, shape (G + 1,)
        CSR pointer of the games over the A columns.
    nxt : ndarray of int, shape (A,)
        Column j's index into the value rows.
    cost : ndarray, shape (A,)
        Column j's additive term.
    VL, VU : ndarray, shape (m, P)
        The value rows of the lower and upper iterate (row r: red's r-th move).
    gamma : float
        The factor of the values.

    Examples
    --------
    >>> V = np.array([[1.0, 3.0], [0.0, 2.0]])
    >>> undominated_factored(np.array([0, 2]), np.array([0, 1]), np.zeros(2), V, V, 1.0).tolist()
    [True, False]
    """
    _kernels = _compiled()

    ptr = np.ascontiguousarray(ptr, dtype=np.int64)
    nxt = np.ascontiguousarray(nxt, dtype=np.int64)
    cost = np.ascontiguousarray(cost, dtype=np.float64)
    VL = np.ascontiguousarray(VL, dtype=np.float64)
    VU = np.ascontiguousarray(VU, dtype=np.float64)
    _check_csr(ptr, nxt.size)
    if nxt.size and (nxt.min() < 0 or nxt.max() >= VL.shape[1]):
        raise ValueError(f"nxt: indices must lie in [0, {VL.shape[1]})")
    if cost.shape != nxt.shape or VU.shape != VL.shape:
        raise ValueError(f"cost {cost.shape} / nxt {nxt.shape}, VL {VL.shape} / VU {VU.shape}: "
                         "shapes differ")
    keep = np.empty(nxt.size, dtype=bool)
    return _kernels.undominated(ptr, nxt, cost, VL, VU, float(gamma), keep)


def block_bounds(Q: NDArray[np.float64], ptr: NDArray[np.int64], x: NDArray[np.float64],
                 y: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    r"""Certified bounds of every game of a CSR block (compiled): :math:`\min_j (x_g^T Q_g)_j`
    and :math:`\max_i (Q_g y_g)_i`, red's guarantee and blue's.

    Parameters
    ----------
    Q : ndarray, shape (m, A)
    ptr : ndarray, shape (G + 1,)
    x : ndarray, shape (G, m)
        Red's strategies.
    y : ndarray, shape (A,)
        Blue's strategies over the CSR columns.

    Returns
    -------
    lower, upper : ndarray, shape (G,)

    Examples
    --------
    >>> Q = np.array([[9.0, 6.0], [3.0, 12.0]])
    >>> block_bounds(Q, np.array([0, 2]), np.array([[0.75, 0.25]]), np.array([0.5, 0.5]))
    (array([7.5]), array([7.5]))
    """
    _kernels = _compiled()

    Q = np.ascontiguousarray(Q, dtype=np.float64)
    ptr = np.ascontiguousarray(ptr, dtype=np.int64)
    x = np.ascontiguousarray(x, dtype=np.float64)
    y = np.ascontiguousarray(y, dtype=np.float64)
    _check_csr(ptr, Q.shape[1])
    G = ptr.size - 1
    if x.shape != (G, Q.shape[0]) or y.shape != (Q.shape[1],):
        raise ValueError(f"x, y: shapes {x.shape}, {y.shape}, expected {(G, Q.shape[0])}, "
                         f"{(Q.shape[1],)}")
    lower, upper = np.empty(G), np.empty(G)
    return _kernels.bounds(Q, ptr, x, y, lower, upper)


def _check_csr(ptr: NDArray[np.int64], A: int) -> None:
    """The compiled kernels index without bounds checks: ptr must be a CSR pointer over A
    columns with no empty game."""
    if ptr.ndim != 1 or ptr.size < 1 or ptr[0] != 0 or ptr[-1] != A \
            or (ptr[1:] <= ptr[:-1]).any():  # (no difference to overflow)
        raise ValueError(f"ptr: not a CSR pointer over {A} columns with non-empty games")


def solve_game_exact(Q: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64],
                                                       bool]:
    """Solve one matrix game with the batched simplex; returns ``(x, y, ok)``.

    Examples
    --------
    >>> x, y, ok = solve_game_exact(np.array([[1.0, 0.0], [0.0, 1.0]]))
    >>> x.tolist(), y.tolist(), ok
    ([0.5, 0.5], [0.5, 0.5], True)
    """
    Q = np.atleast_2d(np.asarray(Q, dtype=np.float64))
    res = ExactBlockSolver().solve(Q, np.array([0, Q.shape[1]]))
    return res.x[0], res.y, bool(res.ok[0])


# ---------------------------------------------------------------------- internals
def _segment_argmin(values: NDArray[np.float64], ptr: NDArray[np.int64]) -> NDArray[np.int64]:
    """Global index of the minimum of each (non-empty) CSR segment, the first on ties."""
    _kernels = _compiled()

    values = np.ascontiguousarray(values, dtype=np.float64)
    ptr = np.ascontiguousarray(ptr, dtype=np.int64)
    out = np.empty(ptr.size - 1, dtype=np.int64)
    _kernels.segment_argmin(values, values[:0], np.zeros(0, dtype=np.int64), 1.0, ptr, False,
                            out)
    return out


def segment_argmin_factored(cost: NDArray[np.float64], V: NDArray[np.float64],
                            nxt: NDArray[np.int64], scale: float, ptr: NDArray[np.int64]
                            ) -> NDArray[np.int64]:
    """Global index of the minimum of ``cost[j] + scale * V[nxt[j]]`` in each CSR segment.

    Ties go to the smallest ``V[nxt[j]]`` (e.g. the distance still to go, so that a float tie
    between waiting and moving, ``2e-9 + 2e9 == 2e9``, is broken towards progress), then to
    the first one. The values are rounded as ``cost + scale * V[nxt]`` in numpy, and no
    (A,) array is built.
    """
    _kernels = _compiled()

    out = np.empty(ptr.size - 1, dtype=np.int64)
    _kernels.segment_argmin(np.ascontiguousarray(cost, dtype=np.float64),
                            np.ascontiguousarray(V, dtype=np.float64),
                            np.ascontiguousarray(nxt, dtype=np.int64), float(scale),
                            np.ascontiguousarray(ptr, dtype=np.int64), True, out)
    return out


