"""The full-MDP best responses (one MDP over all (ammo + 1) K P states): a reference for
the block-by-block implementation of :mod:`adgt.best_response` (tests/test_evaluation.py).

Values only: ``(red_values, blue_values)`` of shape (ammo + 1, K, P), ``inf`` where red keeps
blue from the goal (gamma = 1).
"""

from __future__ import annotations

import itertools
from typing import Any

import numpy as np
import scipy.sparse as sp
from reference.blocks import mdp_from_csr

from adgt._markov import _avoid_sets, _blue_entries, _first_in_segment, _terminal_mask
from adgt.best_response import _MDP, _policy_iteration
from adgt.policy import BluePolicy, RedPolicy, security_policy
from adgt.state_space import JointStateGraph


def _red_mdp(game: JointStateGraph, blue: BluePolicy) -> _MDP:
    A1, K, P = game.num_ammo, game.num_graphs, game.num_positions
    s, a, k, nxt = _blue_entries(game, blue)
    c = np.bincount(s, weights=blue.prob * blue.entry_cost, minlength=game.num_states)
    counts = np.array([len(game.red_rows(kk, aa)) for aa in range(A1) for kk in range(K)])
    base = np.concatenate([[0], np.cumsum(counts * P)])
    cptr = np.concatenate([base[b] + np.arange(P) * counts[b] for b in range(A1 * K)]
                          + [[base[-1]]])
    rows, cols, vals, label, r = [], [], [], np.empty(base[-1], np.int64), np.empty(base[-1])
    for b, (aa, kk) in enumerate(itertools.product(range(A1), range(K))):
        m = counts[b]
        sel = (a == aa) & (k == kk)
        p_e = game.split_index(s[sel])[2]
        block = c[game.flat_index(aa, kk, 0):game.flat_index(aa, kk, P)]
        for i, kp in enumerate(game.red_rows(kk, aa)):
            ap = aa - (kp != kk)
            rows.append(base[b] + p_e * m + i)
            cols.append(game.flat_index(ap, kp, nxt[sel]))
            vals.append(blue.prob[sel])
            ch = base[b] + np.arange(P) * m + i
            label[ch] = kp
            r[ch] = block
    Tc = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                       shape=(base[-1], game.num_states))
    return mdp_from_csr(Tc, r, cptr.astype(np.int64), label)


def _blue_choice(game: JointStateGraph, a: Any, k: Any, action: Any) -> Any:
    """Choice id of blue's global ``action`` in block (alpha, k) of :func:`_blue_mdp`: the
    choices are numbered by block, then by action (a choice address, not a state index)."""
    return (a * game.num_graphs + k) * game.num_actions + action


def _blue_mdp(game: JointStateGraph, red: RedPolicy) -> _MDP:
    A1, K, P, A = game.num_ammo, game.num_graphs, game.num_positions, game.num_actions
    p_of = np.repeat(np.arange(P), np.diff(game.act_ptr))
    rows, cols, vals = [], [], []
    for aa, kk in itertools.product(range(A1), range(K)):
        for kp in range(K):
            x = red.prob[aa, kk, p_of, kp]
            keep = x > 0
            ap = aa - (kp != kk)
            rows.append(_blue_choice(game, aa, kk, np.flatnonzero(keep)))
            cols.append(game.flat_index(ap, kp, game.act_next[keep]))
            vals.append(x[keep])
    n = A1 * K * A
    Tc = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                       shape=(n, game.num_states))
    cptr = np.concatenate([_blue_choice(game, aa, kk, game.act_ptr[:-1])
                           for aa, kk in itertools.product(range(A1), range(K))] + [[n]])
    r = np.concatenate([game.act_cost[:, kk] for _ in range(A1) for kk in range(K)])
    label = np.tile(np.arange(A), A1 * K)
    return mdp_from_csr(Tc, r, cptr.astype(np.int64), label)



def red_values(game: JointStateGraph, blue: BluePolicy, tol: float = 1e-12) -> np.ndarray:
    """Red's best-response values to ``blue`` by policy iteration on the full MDP."""
    gamma = game.model.discount
    mdp = _red_mdp(game, blue)
    target = _terminal_mask(game)
    _, sure, _ = _avoid_sets(mdp.Tc, mdp.cptr, target)
    S = game.num_states
    stay = mdp.label == np.repeat((np.arange(S) // game.num_positions) % game.num_graphs,
                                  np.diff(mdp.cptr))
    policy = _first_in_segment(stay, mdp.cptr)
    J = np.zeros(S)
    _policy_iteration(mdp, sure & ~target, J, policy, gamma, True, tol, 1000)
    rest = ~sure
    if rest.any():
        if gamma >= 1.0:
            J[rest] = np.inf
        else:
            _policy_iteration(mdp, rest, J, policy, gamma, True, tol, 1000)
    J[target] = 0.0
    return J.reshape(game.num_ammo, game.num_graphs, game.num_positions)


def blue_values(game: JointStateGraph, red: RedPolicy, tol: float = 1e-12) -> np.ndarray:
    """Blue's best-response values to ``red`` by policy iteration on the full MDP."""
    gamma = game.model.discount
    mdp = _blue_mdp(game, red)
    target = _terminal_mask(game)
    sec = security_policy(game)
    s = np.repeat(np.arange(game.num_states), np.diff(sec.ptr))
    a, k, _ = game.split_index(s)
    policy = _blue_choice(game, a, k, sec.act)
    J = np.zeros(game.num_states)
    _policy_iteration(mdp, ~target, J, policy, gamma, False, tol, 1000)
    J[target] = 0.0
    return J.reshape(game.num_ammo, game.num_graphs, game.num_positions)
