"""The block best responses of :mod:`adgt.best_response` written in numpy/scipy (block MDPs,
graph fixpoints by sparse products, ``spsolve``) instead of compiled blocks: the
reference that tests/test_evaluation_kernels.py compares the compiled code with, bit for bit.

The linear solves of policy iteration are ``spsolve`` (SuperLU); adgt solves these systems
by strongly connected components, which rounds differently.
:func:`solved_by` swaps the solve, so that the rest can still be compared bit for bit.
"""

from __future__ import annotations

import contextlib
import warnings

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from reference.blocks import avoid_sets_by_products, red_block_mdp

from adgt import _evaluation_kernels as kern
from adgt._markov import _check_game
from adgt.best_response import (
    _EXIT_MIN,
    _MDP,
    _best_response,
    _blocks,
    _blue_block,
    _check_options,
    _start_choices,
)
from adgt.errors import SolverError
from adgt.policy import security_policy


def linear_solve(A, b, free, known):
    n = free.size
    with warnings.catch_warnings():
        warnings.simplefilter("error", spla.MatrixRankWarning)
        try:
            x = spla.spsolve(A, b) if n > 1 else b / A.toarray()[0]
        except (spla.MatrixRankWarning, RuntimeError) as exc:
            raise SolverError(f"evaluation: singular linear system ({exc})") from None
    x = np.atleast_1d(np.asarray(x, dtype=np.float64))
    if not np.all(np.isfinite(x[free])):
        raise SolverError("evaluation: the linear solve returned non-finite values")
    return np.where(free, x, known)


_SOLVE = [linear_solve]


@contextlib.contextmanager
def solved_by(solve):
    """Within the block, the linear solves of policy iteration are ``solve(A, b, free,
    known)`` (e.g. :func:`adgt._markov._linear_solve`) instead of :func:`linear_solve`."""
    _SOLVE.append(solve)
    try:
        yield
    finally:
        _SOLVE.pop()


def policy_iteration(mdp: _MDP, free, J, policy, gamma, maximise, tol, max_iter):
    if not free.any():
        return 0, True, 0.0
    ptr, ind, dat, cptr = mdp.indptr, mdp.indices, mdp.data, mdp.cptr
    free = np.ascontiguousarray(free, dtype=np.bool_)
    if mdp.single:
        it, status, res = kern.functional_iteration(ptr, ind, dat, mdp.r, cptr, J, gamma, free,
                                                    policy, maximise, tol, max_iter)
        if status in (2, 3):
            raise SolverError("evaluation: functional iteration failed")
        return it, status == 0, float(res)
    n = free.size
    it, ok, res = 0, False, 0.0
    while it < max_iter:
        it += 1
        Aptr, Aind, Adat = kern.system(ptr, ind, dat, policy, free, gamma)
        A = sp.csr_matrix((Adat, Aind, Aptr), shape=(n, n))
        J[:] = _SOLVE[-1](A, np.where(free, mdp.r[policy], J), free, J)
        changed, res = kern.improve(ptr, ind, dat, mdp.r, cptr, J, gamma, free, policy,
                                    maximise, tol)
        if changed == 0:
            ok = True
            break
    return it, ok, float(res)


def proper_start(mdp, policy, fallback, exits):
    cptr = np.arange(policy.size + 1)
    for _ in range(2):
        _, sure, _ = avoid_sets_by_products(mdp.Tc[policy], cptr, exits)
        if sure.all():
            return policy
        policy = np.where(sure, policy, fallback)
    return fallback.copy()


def red_best_response(game, blue, *, tol=1e-12, max_iter=1000, initial=None):
    _check_game(game, blue)
    _check_options(tol, max_iter)
    start = None if initial is None else _start_choices(game, initial, "red")
    gamma = game.model.discount
    A1, K, P = game.num_ammo, game.num_graphs, game.num_positions
    J = np.zeros((A1, K, P))
    choice = np.empty((A1, K, P), dtype=np.int64)
    nxt_all, cost_all = game.act_next[blue.act], blue.entry_cost
    target = np.zeros(P + 2, dtype=bool)
    target[[game.terminal, P]] = True
    block = np.arange(P + 2) < P
    num_iter, ok, res = 0, True, 0.0
    for a, k in _blocks(game):
        s0 = game.flat_index(a, k, 0)
        lo, hi = blue.ptr[s0], blue.ptr[s0 + P]
        p_e = np.repeat(np.arange(P), np.diff(blue.ptr[s0:s0 + P + 1]))
        mdp = red_block_mdp(game, a, k, p_e, nxt_all[lo:hi], blue.prob[lo:hi],
                               cost_all[lo:hi], J, gamma)
        _, sure, trap = avoid_sets_by_products(mdp.Tc, mdp.cptr, target)
        moves = np.asarray(game.red_rows(k, a))
        where = np.full(K, -1)
        where[moves] = np.arange(moves.size)
        i = where[k] if start is None else np.where(where[start[a, k]] >= 0,
                                                    where[start[a, k]], where[k])
        policy = np.concatenate([np.arange(P) * moves.size + i, mdp.cptr[P:P + 2]])
        Jb = np.zeros(P + 2)
        n, ok_b, res_b = policy_iteration(mdp, sure & ~target & block, Jb, policy, gamma,
                                          True, tol, max_iter)
        rest = ~sure & block
        if rest.any():
            if gamma >= 1.0:
                Jb[rest] = np.inf
                policy[rest] = trap[rest]
            else:
                n2, ok2, res2 = policy_iteration(mdp, rest, Jb, policy, gamma, True, tol,
                                                 max_iter)
                n, ok_b, res_b = n + n2, ok_b and ok2, max(res_b, res2)
        num_iter, ok = num_iter + n, ok and ok_b
        res = max(res, res_b)
        J[a, k] = Jb[:P]
        choice[a, k] = mdp.label[policy[:P]]
    return _best_response(game, "red", J, choice, num_iter, res, ok)


def blue_best_response(game, red, *, tol=1e-12, max_iter=1000, initial=None):
    _check_game(game, red)
    _check_options(tol, max_iter)
    start = None if initial is None else _start_choices(game, initial, "blue")
    gamma = game.model.discount
    A1, K, P = game.num_ammo, game.num_graphs, game.num_positions
    sec = None
    if start is None or gamma >= 1.0:
        sec = security_policy(game).act.reshape(A1, K, P)
    J = np.zeros((A1, K, P))
    choice = np.empty((A1, K, P), dtype=np.int64)
    target = np.zeros(P, dtype=bool)
    target[game.terminal] = True
    num_iter, ok, res = 0, True, 0.0
    for a, k in _blocks(game):
        x = red.prob[a, k]
        mdp = _blue_block(game, x, a, k, J, gamma)
        if start is None:
            policy = sec[a, k].copy()
        else:
            policy = start[a, k].copy()
            if gamma >= 1.0:
                exits = target | (x[:, k] <= 1.0 - _EXIT_MIN)
                policy = proper_start(mdp, policy, sec[a, k], exits)
        Jb = np.zeros(P)
        n, ok_b, res_b = policy_iteration(mdp, ~target, Jb, policy, gamma, False, tol,
                                          max_iter)
        num_iter, ok, res = num_iter + n, ok and ok_b, max(res, res_b)
        J[a, k] = Jb
        choice[a, k] = policy
    return _best_response(game, "blue", J, choice, num_iter, res, ok)
