"""NumPy/scipy references of the best responses' block MDPs and graph fixpoints.

:func:`red_block_mdp` builds red's MDP on one block from sparse COO arrays (scipy sums the
entries of a position that share a next position), the reference of the compiled
:func:`adgt._evaluation_kernels.red_block`; :func:`avoid_sets_by_products` computes the graph
fixpoints of :func:`adgt._markov._avoid_sets` by sparse matrix-vector products instead of
counting positive entries; :func:`mdp_from_csr` makes an MDP of any sparse choice matrix.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from adgt._markov import _fixpoints
from adgt.best_response import _MDP


def mdp_from_csr(Tc, r, cptr, label) -> _MDP:
    """An :class:`adgt.best_response._MDP` from a sparse matrix of shape (choices, states),
    made canonical (sorted, duplicates summed)."""
    Tc = sp.csr_matrix(Tc)
    Tc.sum_duplicates()
    return _MDP(Tc.indptr.astype(np.int64), Tc.indices.astype(np.int64),
                Tc.data.astype(np.float64), Tc.shape[1], r,
                np.asarray(cptr, dtype=np.int64), label)


def red_block_mdp(game, a, k, p_e, nxt_e, y_e, c_e, J, gamma) -> _MDP:
    """Red's MDP on block (a, k) (:func:`adgt.best_response._red_block`), ``p_e`` each
    entry's position."""
    P = game.num_positions
    moves = game.red_rows(k, a)
    m = len(moves)
    c = np.bincount(p_e, weights=y_e * c_e, minlength=P)
    n = P * m
    r = np.empty(n + 2)
    rows, cols, vals = [], [], []
    pos = np.arange(P)
    for i, kp in enumerate(moves):
        ch = pos * m + i
        if kp == k:
            rows.append(p_e * m + i)
            cols.append(nxt_e)
            vals.append(y_e)
            r[ch] = c
            continue
        v = J[a - 1, kp, nxt_e]
        inf_e = ~np.isfinite(v) & (y_e > 0)
        cont = np.bincount(p_e, weights=np.where(inf_e, 0.0, y_e * v), minlength=P)
        bad = np.bincount(p_e, weights=inf_e, minlength=P) > 0
        rows.append(ch)
        cols.append(np.where(bad, P + 1, P))
        vals.append(np.ones(P))
        r[ch] = np.where(bad, np.inf, c + gamma * cont)
    rows.append(np.array([n, n + 1]))
    cols.append(np.array([P, P + 1]))
    vals.append(np.ones(2))
    r[n:] = 0.0
    Tc = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                       shape=(n + 2, P + 2))
    cptr = np.concatenate([pos * m, [n, n + 1, n + 2]])
    label = np.concatenate([np.tile(np.asarray(moves, dtype=np.int64), P), [k, k]])
    return mdp_from_csr(Tc, r, cptr, label)


def avoid_sets_by_products(Tc, cptr, target):
    """:func:`adgt._markov._avoid_sets` by sparse products: a choice stays in X when its
    product with the indicator of the complement is <= 0, and enters Y when its product with
    Y's indicator is > 0 (the same sets for non-negative entries)."""
    Tc = sp.csr_matrix(Tc)
    return _fixpoints(lambda X: np.asarray(Tc @ (~X).astype(np.float64)) <= 0,
                      lambda Y: np.asarray(Tc @ Y.astype(np.float64)) > 0, cptr, target)
