"""Markov chains of stationary strategies: graph fixpoints and exact linear solves.

The layer under :mod:`adgt.best_response` and :mod:`adgt.evaluation`. A pair of stationary
strategies :math:`(\\pi_{blue}, \\pi_{red})` turns the game into a Markov chain on the flat
states ``s = game.flat_index(alpha, k, p)``: blue's action and red's next graph are drawn
independently, so :math:`T_{ss'} = \\sum_{p^+, k^+} \\pi_{blue}(p^+|s)\\,\\pi_{red}(k^+|s)`
over the pairs that lead to :math:`s' = (p^+, k^+, \\alpha - [k^+ \\ne k])`, and the expected
discounted cost is the solution of :math:`(I - \\gamma T) J = c` with
:math:`c(s) = \\sum_{p^+} \\pi_{blue}(p^+|s) C_k(p, p^+)` and :math:`J = 0` once every robot
is at the goal (:func:`markov_chain`).

Graph fixpoints (:func:`_avoid_sets`, Baier & Katoen Sec. 10.6): of a chain, or of an MDP
whose chooser tries to avoid a target set, the states that can avoid it surely and those
that reach it with probability 1; they decide which linear systems are non-singular.

Linear solves (:func:`_solve_on`, :func:`_linear_solve`, :func:`_csr_solve`): direct solves by
strongly connected components (compiled, :mod:`adgt._evaluation_kernels`), with SuperLU
(``scipy.sparse.linalg.spsolve``) where a component is large.

References
----------
C. Baier and J.-P. Katoen, *Principles of Model Checking*, MIT Press 2008, Sec. 10.6.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from ._segments import first_in_segment as _first_in_segment
from ._segments import segment_any as _segment_any
from .errors import PolicyError, SolverError
from .policy import BluePolicy, RedPolicy
from .state_space import JointStateGraph

if TYPE_CHECKING:  # scipy is imported where it is used: it takes about 0.25 s to import
    import scipy.sparse as sp

__all__ = ["markov_chain"]


def _check_game(game: JointStateGraph, *policies) -> None:
    for pol in policies:
        if pol.game is not game and (pol.game.model is not game.model
                                     or pol.game.num_states != game.num_states):
            raise PolicyError(f"{type(pol).__name__} '{pol.name}': defined on another game; "
                              "build it from the same JointStateGraph")


def _terminal_mask(game: JointStateGraph) -> NDArray[np.bool_]:
    mask = np.zeros(game.num_states, dtype=bool)
    mask[game.terminal::game.num_positions] = True
    return mask


def _blue_entries(game: JointStateGraph, blue: BluePolicy):
    s = np.repeat(np.arange(game.num_states), np.diff(blue.ptr))
    a, k, _ = game.split_index(s)
    return s, a, k, game.act_next[blue.act]


def _chain_entries(game: JointStateGraph, blue: BluePolicy, red: RedPolicy):
    """The induced chain's transitions as COO arrays ``(rows, cols, vals)`` over the flat
    states, duplicates not summed, and the expected stage cost (S,)."""
    S, K = game.num_states, game.num_graphs
    s, a, k, nxt = _blue_entries(game, blue)
    X = red.prob.reshape(S, K)
    rows, cols, vals = [], [], []
    for kp in range(K):
        w = blue.prob * X[s, kp]
        keep = w > 0
        ap = a[keep] - (k[keep] != kp)
        rows.append(s[keep])
        cols.append(game.flat_index(ap, kp, nxt[keep]))
        vals.append(w[keep])
    c = np.bincount(s, weights=blue.prob * blue.entry_cost, minlength=S)
    return np.concatenate(rows), np.concatenate(cols), np.concatenate(vals), c


def _chain(game: JointStateGraph, blue: BluePolicy, red: RedPolicy):
    """Transition matrix (S, S) and expected stage cost (S,) of the induced Markov chain."""
    import scipy.sparse as sp

    rows, cols, vals, c = _chain_entries(game, blue, red)
    S = game.num_states
    return sp.csr_matrix((vals, (rows, cols)), shape=(S, S)), c


def _chain_csr(game: JointStateGraph, blue: BluePolicy, red: RedPolicy):
    """:func:`_chain` as the CSR arrays ``(indptr, indices, data)`` of its matrix (the same
    arrays, without scipy where :func:`_csr_arrays` can) and the stage cost."""
    rows, cols, vals, c = _chain_entries(game, blue, red)
    return _csr_arrays(rows, cols, vals, game.num_states), c


def _csr_arrays(rows: NDArray, cols: NDArray, vals: NDArray[np.float64], n: int):
    """The canonical CSR arrays ``(indptr, indices, data)`` of the (n, n) matrix given by COO
    entries: scipy's ``csr_matrix((vals, (rows, cols)))`` after ``sum_duplicates``.

    In NumPy where no entry occurs more than twice (a sum of two is the same in any order, so
    the bits are scipy's), else by scipy itself (its order of summing three or more).
    """
    order = np.lexsort((cols, rows))
    r, cl, v = rows[order], cols[order], vals[order]
    first = np.flatnonzero(np.r_[True, (r[1:] != r[:-1]) | (cl[1:] != cl[:-1])]) \
        if r.size else np.zeros(0, dtype=np.int64)
    if np.any(np.diff(np.r_[first, r.size]) > 2):
        import scipy.sparse as sp

        A = sp.csr_matrix((vals, (rows, cols)), shape=(n, n))
        A.sum_duplicates()
        return A.indptr, A.indices, A.data
    data = np.add.reduceat(v, first) if r.size else v
    indptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(np.bincount(r[first], minlength=n), out=indptr[1:])
    return indptr, cl[first], data


def markov_chain(game: JointStateGraph, blue: BluePolicy, red: RedPolicy
                 ) -> tuple[sp.csr_matrix, NDArray[np.float64]]:
    """The Markov chain induced by a pair of stationary strategies.

    Returns the transition matrix :math:`T`, shape (S, S), and the expected stage cost
    :math:`c`, shape (S,), over the flat states (the module docstring gives the formulas);
    the terminal states keep their self-loop, with cost 0.
    """
    _check_game(game, blue, red)
    return _chain(game, blue, red)


def _avoid_sets(Tc: sp.csr_matrix, cptr: NDArray[np.int64], target: NDArray[np.bool_]):
    """Graph fixpoints of an MDP whose chooser tries to avoid ``target``.

    Returns ``(never, sure, trap)``: ``never`` the states from which the chooser can avoid the
    target surely; ``sure`` the states from which every strategy reaches it with
    probability 1; ``trap`` a choice per state of ``~sure`` realising a positive probability
    of missing the target (-1 elsewhere). A Markov chain is the case of one choice per state.
    ``Tc``: the choices' transition matrix, or its CSR arrays ``(indptr, indices, data)``, with
    finite entries. A transition is a positive entry: explicit zeros, and the round-off
    negatives down to -1e-6 that :class:`~adgt.policy.BluePolicy` accepts, are none (as in
    :func:`_chain`). Segment reductions over the positive entries, in NumPy: a compiled
    work-list version measured no faster on the benchmarks and would add about 7.5 s of cold
    compile.
    """
    if isinstance(Tc, tuple):
        indptr, indices, data = Tc
    else:
        indptr, indices, data = Tc.indptr, Tc.indices, Tc.data
    if not np.all(np.isfinite(data)):  # every caller passes probabilities
        raise SolverError("graph fixpoints: a transition probability is not finite; "
                          "please report this model")
    # a row meets a 0/1 vector when one of its positive entries meets a 1: counts of such
    # entries (for a row of non-negative entries, the sign of its product with the vector,
    # without floating-point products)
    pos = data > 0
    col = indices[pos]
    seen = np.zeros(pos.size + 1, dtype=np.int64)
    np.cumsum(pos, out=seen[1:])
    lo, hi = seen[indptr[:-1]], seen[indptr[1:]]  # each row's positive entries: col[lo:hi]
    run = np.zeros(col.size + 1, dtype=np.int64)

    def meets(v: NDArray[np.bool_]) -> NDArray[np.bool_]:
        np.cumsum(v[col], out=run[1:])
        return run[hi] > run[lo]

    return _fixpoints(lambda X: ~meets(~X), meets, cptr, target)


def _fixpoints(stays: Callable, enters: Callable, cptr: NDArray[np.int64],
               target: NDArray[np.bool_]):
    """The two fixpoints of :func:`_avoid_sets`, given per choice whether it surely stays in a
    set (``stays(X)``) and whether it enters one with positive probability (``enters(Y)``)."""
    X = ~target
    n_x = np.count_nonzero(X)
    while True:  # greatest fixpoint: keep states with a choice that stays in X
        good = stays(X)
        keep = X & _segment_any(good, cptr)
        n_keep = np.count_nonzero(keep)
        if n_keep == n_x:  # keep is a subset of X
            break
        X, n_x = keep, n_keep
    trap = np.full(X.size, -1, dtype=np.int64)
    trap[X] = _first_in_segment(good, cptr)[X]
    Y = X.copy()
    while True:  # least fixpoint: states with a choice entering Y with positive probability
        hit = enters(Y)
        new = ~Y & ~target & _segment_any(hit, cptr)
        if not new.any():
            break
        trap[new] = _first_in_segment(hit, cptr)[new]
        Y |= new
    return X, ~Y, trap


def _solve_on(T, c: NDArray[np.float64], free: NDArray[np.bool_],
              known: NDArray[np.float64], gamma: float) -> NDArray[np.float64]:
    """Solve ``J = c + gamma T J`` on the states ``free`` given ``known`` (finite) elsewhere.

    ``T`` is square: a CSR matrix, or its canonical arrays ``(indptr, indices, data)``; the
    other states' rows become identity rows with right-hand side ``known``, so no column
    slicing is needed. Returns the whole vector (``known`` off ``free``).
    """
    if not isinstance(T, tuple):
        T = T.tocsr()
        T = (T.indptr, T.indices, T.data)
    indptr, indices, data = T
    n = free.size
    rows = np.repeat(np.arange(n), np.diff(indptr))
    diag = np.arange(n)
    b = np.where(free, c, known)
    A = _csr_arrays(np.concatenate([rows, diag]), np.concatenate([indices, diag]),
                    np.concatenate([-gamma * data * free[rows], np.ones(n)]), n)
    if n > 1 and b.dtype == np.float64:
        return _csr_solve(A[2], A[1], A[0], b, free, known)
    import scipy.sparse as sp

    return _linear_solve(sp.csr_matrix((A[2], A[1], A[0]), shape=(n, n)), b, free, known)


def _linear_solve(A: sp.csr_matrix, b: NDArray[np.float64], free: NDArray[np.bool_],
                  known: NDArray[np.float64]) -> NDArray[np.float64]:
    """``A^{-1} b`` on ``free``, ``known`` elsewhere (A's rows there: identity), by
    :func:`_csr_solve` (components, or sparse LU); SolverError when A is singular or the
    solution is not finite."""
    n = free.size
    if n > 1 and A.format == "csr" and A.dtype == np.float64 and b.dtype == np.float64:
        A.sum_duplicates()  # (as spsolve does)
        return _csr_solve(A.data, A.indices, A.indptr, b, free, known)
    import scipy.sparse.linalg as spla

    with warnings.catch_warnings():
        warnings.simplefilter("error", spla.MatrixRankWarning)
        try:
            x = spla.spsolve(A, b) if n > 1 else b / A.toarray()[0]
        except (spla.MatrixRankWarning, RuntimeError) as exc:
            raise SolverError(f"evaluation: singular linear system ({exc})") from None
    return _checked(x, free, known)


def _checked(x, free: NDArray[np.bool_], known: NDArray[np.float64]) -> NDArray[np.float64]:
    x = np.atleast_1d(np.asarray(x, dtype=np.float64))
    if not np.all(np.isfinite(x[free])):
        raise SolverError("evaluation: the linear solve returned non-finite values")
    return np.where(free, x, known)


_SCC_LIMIT = 64  # the largest strongly connected component solved densely (m^2 memory, m^3/3)


def _csr_solve(data: NDArray[np.float64], indices: NDArray, indptr: NDArray,
               b: NDArray[np.float64], free: NDArray[np.bool_],
               known: NDArray[np.float64]) -> NDArray[np.float64]:
    """:func:`_linear_solve` of the canonical CSR matrix ``(data, indices, indptr)`` (n > 1).

    By strongly connected components (compiled, :func:`adgt._evaluation_kernels.scc_solve`):
    a substitution in dependency order, dense partial-pivoting LU of the components of 2 to
    ``_SCC_LIMIT`` states (the systems of the best responses are triangular up to components
    of one or two states). Where a component is larger, the whole system goes to SuperLU
    (:func:`_superlu_solve`). Both are backward-stable direct solves; they round differently
    (not the same bits). An exactly zero pivot or a non-finite value on ``free``: SolverError.
    """
    ind32 = indices.astype(np.intc, copy=False)
    ptr32 = indptr.astype(np.intc, copy=False)
    x, status = _kernels().scc_solve(ptr32, ind32, np.ascontiguousarray(data, dtype=np.float64),
                                     np.ascontiguousarray(b, dtype=np.float64), _SCC_LIMIT)
    if status == 0:
        return _checked(x, free, known)
    if status == 2:
        raise SolverError("evaluation: singular linear system (Matrix is exactly singular)")
    return _superlu_solve(data, ind32, ptr32, b, free, known)


def _superlu_solve(data: NDArray[np.float64], indices: NDArray, indptr: NDArray,
                   b: NDArray[np.float64], free: NDArray[np.bool_],
                   known: NDArray[np.float64]) -> NDArray[np.float64]:
    """:func:`_csr_solve` by SuperLU: ``scipy.sparse.linalg.spsolve`` of the CSR matrix, with
    SuperLU's COLAMD ordering (scipy's default) and never UMFPACK, so that the bits do not
    depend on whether scikit-umfpack is installed."""
    import scipy.sparse as sp
    import scipy.sparse.linalg as spla

    n = free.size
    A = sp.csr_matrix((data, indices, indptr), shape=(n, n))
    with warnings.catch_warnings():
        warnings.simplefilter("error", spla.MatrixRankWarning)
        try:
            x = spla.spsolve(A, b, permc_spec="COLAMD", use_umfpack=False)
        except (spla.MatrixRankWarning, RuntimeError) as exc:
            raise SolverError(f"evaluation: singular linear system ({exc})") from None
    return _checked(x, free, known)


def _kernels():
    from ._jit import kernels  # compiled (numba's cache) on first use, or Python: small games

    return kernels("adgt._evaluation_kernels")
