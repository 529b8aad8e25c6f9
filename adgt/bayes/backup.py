"""Point-based backups of the belief bounds: one linear program each, then a certificate.

The homogeneous Shapley equation of the public game at state :math:`s = (p, k, c)` and prior
weights :math:`b` (red's stage strategy :math:`y_\\theta`, the posterior weights
:math:`w_r(\\theta) = b_\\theta y_\\theta(r)` that red's pick r leaves, the next state
:math:`s'_{jr} = (p^+_j, r, c + [r \\ne k])`) is

.. math:: V(s, b) = \\min_{x \\in \\Delta} \\max_{y} \\sum_j x_j \\Big[C_j \\textstyle\\sum_\\theta
          b_\\theta + \\gamma \\sum_r V(s'_{jr}, w_r)\\Big].

* **Lower backup** (red's side): :math:`\\max_{y, \\lambda} t` subject to
  :math:`t \\le C_j \\sum b + \\gamma \\sum_{r,m} \\lambda_{jrm} l_m` for every blue action j
  and :math:`\\sum_m \\lambda_{jrm} b_m \\le w_r`: a max-min, so at most the min-max and, for
  the fixed y it returns, a proved lower bound once :func:`certify_lower` has rounded it
  (y normalised exactly, the multipliers scaled to feasibility, every sum rounded down).
* **Upper backup** (blue's side): :math:`\\min \\sum_\\theta b_\\theta t_\\theta` over blue's
  mixture x and the continuation mixtures :math:`z_{jri} \\ge 0`, :math:`\\sum_i z_{jri} =
  x_j`, of the alpha-vectors of :math:`s'_{jr}`, subject to :math:`t_\\theta \\ge \\sum_j x_j
  C_j + \\gamma \\sum_{j,i} z_{jri} \\alpha_i(\\theta)` for every pick r of type
  :math:`\\theta`. The strategy "play x, then continue with the strategy of alpha-vector i
  with probability :math:`z_{jri}/x_j`" costs at most :func:`certify_upper`'s vector against
  every strategy of every type: a new alpha-vector, valid at every belief.

The LPs and their backends are those of :mod:`adgt.bayes.lp`; all go through the same
certificates, so they agree to the LP solvers' accuracy and are all proved.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from ..certify import round_down, round_up
from .bounds import BeliefBounds, certified_hull
from .lp import BACKENDS, LPBuilder, solve_lp

__all__ = ["BACKENDS", "LowerBackup", "UpperBackup", "lower_backup", "upper_backup"]

@dataclass
class LowerBackup:
    """A proved lower backup: the value at ``b`` and red's stage strategy per type.

    ``y[r, t]`` is type t's probability of picking graph r; ``weights[r]`` the posterior
    weights :math:`b_\\theta y_\\theta(r)` (red's split of the belief); ``blue_x`` blue's
    mixture against that bound (the LP's multipliers), which the search follows.
    """

    value: float
    y: NDArray[np.float64]
    weights: NDArray[np.float64]
    blue_x: NDArray[np.float64] | None = None
    short: NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, dtype=np.int64))


@dataclass
class UpperBackup:
    """A proved upper backup: the new alpha-vector and blue's strategy behind it.

    ``acts`` are global action indices with probabilities ``x``; ``cont[(i, r)]`` is the pair
    (controller nodes, probabilities) blue continues with after action ``acts[i]`` and red's
    pick r (empty where the next position is the goal). ``red_weights[r]`` is red's split of
    the belief against the upper bound (the LP's multipliers), which the search follows.
    """

    alpha: NDArray[np.float64]
    value: float
    acts: NDArray[np.int64]
    x: NDArray[np.float64]
    cont: dict[tuple[int, int], tuple[NDArray[np.int64], NDArray[np.float64]]]
    red_weights: NDArray[np.float64] | None = None


def _support(B: NDArray[np.float64], ok: NDArray[np.bool_]) -> NDArray[np.bool_]:
    """Rows of B that put weight only on the types in ok."""
    return np.all(B[:, ~ok] == 0, axis=1)


#: Rounds of column generation in a lower backup: blue actions left out of the LP whose
#: certified value (with corner interpolation) falls below the LP's are added and it is solved
#: again; after the last round they simply enter the minimum with that value.
LOWER_ROUNDS = 3


def lower_backup(bounds: BeliefBounds, c: int, k: int, p: int, b: NDArray[np.float64],
                 backend: str = "simplex", candidates: NDArray[np.int64] | None = None
                 ) -> LowerBackup | None:
    """The lower backup at public state (c, k, p) and weights b (None if the LP failed).

    ``candidates`` (local action indices) restricts the LP to those blue actions; the others
    still enter the proved minimum, bounded by the corners' interpolation at their next
    states, and those that would lower it are added and the LP solved again
    (:data:`LOWER_ROUNDS`). The value is proved either way.
    """
    n = bounds.pg.actions(p)[0].size
    use = np.arange(n) if candidates is None else np.unique(candidates)
    res = None
    for _ in range(LOWER_ROUNDS):
        res = _lower_lp(bounds, c, k, p, b, backend, use)
        if res is None or res.short.size == 0 or use.size == n:
            break
        use = np.union1d(use, res.short)
    return res


def _lower_lp(bounds: BeliefBounds, c: int, k: int, p: int, b: NDArray[np.float64],
              backend: str, use: NDArray[np.int64]) -> LowerBackup | None:
    """One lower-backup LP over the blue actions ``use`` (local indices), certified over all."""
    pg = bounds.pg
    T, K, gamma = pg.num_types, pg.num_graphs, pg.model.discount
    pos = b > 0
    allowed = pg.allowed(c, k) & pos[None, :]
    acts, nxt = pg.actions(p)
    bl = LPBuilder()
    t_var = bl.var(1, lb=0.0)
    wvar = -np.ones((K, T), dtype=np.int64)
    for r, t in zip(*np.nonzero(allowed), strict=False):
        wvar[r, t] = bl.var()
    for t in np.flatnonzero(pos):
        cols = wvar[:, t][wvar[:, t] >= 0]
        bl.row(bl.eq, [cols], [np.ones(cols.size)], float(b[t]))
    sb = float(b.sum())
    blocks, t_rows = [], []
    picks = np.flatnonzero(allowed.any(axis=1))
    for i in use:
        j, q = acts[i], nxt[i]
        row_cols, row_vals = [t_var], [1.0]
        for r in picks if not pg.is_terminal(int(q)) else ():
            c2, k2, p2 = pg.successor(c, k, int(q), int(r))
            B, lv = bounds.points(c2, k2, p2)
            fits = _support(B, allowed[r])
            B, lv = B[fits], lv[fits]
            if not lv.size:
                continue
            lam = bl.var(lv.size)
            idx = np.arange(lam, lam + lv.size)
            row_cols.append(idx)
            row_vals.append(-gamma * lv)
            for t in np.flatnonzero(allowed[r]):
                bl.row(bl.ub, [idx, wvar[r, t]], [B[:, t], -1.0], 0.0)
            blocks.append((int(i), int(r), lam, B, lv))
        t_rows.append(bl.row(bl.ub, row_cols, row_vals, float(pg.cost_down[j, k]) * sb))
    cvec = np.zeros(bl.n)
    cvec[t_var] = -1.0
    out = solve_lp(bl.lp(cvec), backend)
    if out is None:
        return None
    res = certify_lower(bounds, c, k, p, b, out[0], wvar, blocks, use)
    x = np.zeros(acts.size)
    x[use] = out[1][t_rows] if out[1].size else 0.0
    res.blue_x = x / x.sum() if x.sum() > 0 else np.where(np.isin(np.arange(x.size), use),
                                                        1.0 / use.size, 0.0)
    return res


def certify_lower(bounds: BeliefBounds, c: int, k: int, p: int, b: NDArray[np.float64],
                  sol: NDArray[np.float64], wvar: NDArray[np.int64], blocks: list,
                  use: NDArray[np.int64]) -> LowerBackup:
    """Round a lower backup's LP solution into a proved value (see the module notes): blue's
    actions in ``use`` with their LP multipliers, the others with the corners' interpolation
    at their next states."""
    pg = bounds.pg
    T, K, gamma = pg.num_types, pg.num_graphs, pg.model.discount
    w = np.where(wvar >= 0, np.maximum(sol[np.maximum(wvar, 0)], 0.0), 0.0)
    S = w.sum(axis=0)
    y = np.zeros((K, T))
    for t in range(T):
        if b[t] > 0 and S[t] <= 0:  # no split found: the type stays (always allowed)
            w[:, t] = 0.0
            w[k, t] = b[t]
            S[t] = b[t]
        if S[t] > 0:
            y[:, t] = w[:, t] / S[t]
    f = np.where(S > 0, np.minimum(1.0, round_down(b / np.where(S > 0, round_up(S, K), 1.0),
                                                   1)), 0.0)
    w_low = round_down(w * f[None, :], 1)
    acts, nxt = pg.actions(p)
    cont = np.zeros(acts.size)
    for i, r, lam, B, lv in blocks:
        cont[i] += certified_hull(sol[lam:lam + lv.size], B, lv, w_low[r])
    rest = np.setdiff1d(np.arange(acts.size), use)
    picks = np.flatnonzero(w_low.sum(axis=1) > 0)
    live = rest[~np.isin(nxt[rest], [pg.game.terminal])]
    for r in picks:  # left out of the LP: the corners' interpolation bounds their next states
        c2, k2 = pg.successor(c, k, 0, int(r))[:2]
        corner = pg.lower_corner[c2, k2, nxt[live]]  # (actions, T)
        cont[live] += round_down(corner @ w_low[r], T + 1)
    sb = float(round_down(b.sum(), T))
    stage = round_down(pg.cost_down[acts, k] * sb, 1)
    future = round_down(gamma * round_down(cont, K + 1), 1)
    total = round_down(stage + future, 1)
    value = float(np.min(total)) if acts.size else 0.0
    inside = float(np.min(total[use])) if use.size else np.inf
    short = rest[total[rest] < inside]
    return LowerBackup(value=value, y=y, weights=b[None, :] * y, short=short)


def upper_backup(bounds: BeliefBounds, c: int, k: int, p: int, b: NDArray[np.float64],
                 backend: str = "simplex", candidates: NDArray[np.int64] | None = None
                 ) -> UpperBackup | None:
    """The upper backup at public state (c, k, p) and weights b (None if the LP failed).

    ``candidates`` (local action indices) restricts blue to those actions: any subset gives a
    valid strategy, hence a proved alpha-vector (only, perhaps, a looser one).
    """
    pg = bounds.pg
    T, K, gamma = pg.num_types, pg.num_graphs, pg.model.discount
    pos = b > 0
    allowed_all = pg.allowed(c, k)
    allowed = allowed_all & pos[None, :]
    acts, nxt = pg.actions(p)
    if candidates is not None:
        keep = np.unique(candidates)
        acts, nxt = acts[keep], nxt[keep]
    n = acts.size
    bl = LPBuilder()
    x0 = bl.var(n)
    xs = np.arange(x0, x0 + n)
    bl.row(bl.eq, [xs], [np.ones(n)], 1.0)
    tvar = {int(t): bl.var(1, lb=-np.inf) for t in np.flatnonzero(pos)}
    # the rows (t, r): sum_j x_j C_j + gamma sum z alpha - t_t <= 0
    rows = {(int(t), int(r)): ([xs, tvar[int(t)]], [pg.cost_up[acts, k], -1.0])
            for r, t in zip(*np.nonzero(allowed), strict=False)}
    blocks = []
    picks = np.flatnonzero(allowed.any(axis=1))
    for i, q in enumerate(nxt):
        if pg.is_terminal(int(q)):
            continue
        for r in picks:
            c2, k2, p2 = pg.successor(c, k, int(q), int(r))
            sbd = bounds.at(c2, k2, p2)
            need = allowed[r]
            A = sbd.alpha
            ok = np.all(np.isfinite(A[:, need]), axis=1)
            A, nodes = A[ok], np.asarray(sbd.nodes)[ok]
            z0 = bl.var(A.shape[0])
            zs = np.arange(z0, z0 + A.shape[0])
            bl.row(bl.eq, [zs, x0 + i], [np.ones(zs.size), -1.0], 0.0)
            for t in np.flatnonzero(need):
                cols, vals = rows[(int(t), int(r))]
                cols.append(zs)
                vals.append(gamma * A[:, t])
            blocks.append((i, int(r), z0, A, nodes))
    for cols, vals in rows.values():
        bl.row(bl.ub, cols, vals, 0.0)
    cvec = np.zeros(bl.n)
    for t, v in tvar.items():
        cvec[v] = b[t]
    out = solve_lp(bl.lp(cvec), backend)
    if out is None:
        return None
    sol, duals = out
    # the rows' multipliers are red's split of b against the upper bound
    split = np.zeros((K, T))
    for (t, r), d in zip(rows, duals, strict=False):
        split[r, t] = d
    res = certify_upper(bounds, c, k, p, b, sol[x0:x0 + n], sol, blocks, allowed_all,
                        acts, nxt)
    res.red_weights = split
    return res


def certify_upper(bounds: BeliefBounds, c: int, k: int, p: int, b: NDArray[np.float64],
                  x: NDArray[np.float64], sol: NDArray[np.float64], blocks: list,
                  allowed_all: NDArray[np.bool_], acts: NDArray[np.int64],
                  nxt: NDArray[np.int64]) -> UpperBackup:
    """Round an upper backup's LP solution into a proved alpha-vector (see the module notes);
    ``acts`` and ``nxt`` are the LP's blue actions (global indices) and next positions."""
    pg = bounds.pg
    T, K, gamma = pg.num_types, pg.num_graphs, pg.model.discount
    n = acts.size
    x = np.maximum(x, 0.0)
    sx = float(round_down(x.sum(), n))
    alive = pg.alive(c)
    # cont[i, r, t]: the continuation bound after action i and pick r (0 at the goal)
    contv = np.zeros((n, K, T))
    have = np.zeros((n, K), dtype=bool)
    cont: dict = {}
    for i, r, z0, A, nodes in blocks:
        z = np.maximum(sol[z0:z0 + A.shape[0]], 0.0)
        sz = float(round_down(z.sum(), z.size))
        if sz <= 0:  # blue's choice is free here: continue as the most capable red's
            z, sz = (nodes == 0).astype(np.float64), 1.0
        zA = np.where(z[:, None] > 0, z[:, None] * A, 0.0)
        contv[i, r] = round_up(round_up(zA.sum(axis=0), z.size + 1) / sz, 1)
        have[i, r] = True
        keep = z > 0
        cont[(i, r)] = (nodes[keep].astype(np.int64), z[keep] / z[keep].sum())
    for i, q in enumerate(nxt):  # picks no type makes at this belief: bound them as well
        if pg.is_terminal(int(q)):
            continue
        for r in range(K):
            if not have[i, r] and allowed_all[r].any():
                c2, k2, p2 = pg.successor(c, k, int(q), r)
                contv[i, r] = np.where(pg.alive(c2), pg.upper_capable[c2, k2, p2], 0.0)
                cont[(i, r)] = (np.zeros(1, dtype=np.int64), np.ones(1))
    alpha = np.zeros(T)
    if sx <= 0:
        alpha[alive] = np.inf
    else:
        for t in np.flatnonzero(alive):
            best = 0.0
            for r in np.flatnonzero(allowed_all[:, t]):
                inner = round_up(pg.cost_up[acts, k] + round_up(gamma * contv[:, r, t], 1), 1)
                terms = np.where(x > 0, x * inner, 0.0)
                best = max(best, float(round_up(round_up(terms.sum(), n + 1) / sx, 1)))
            alpha[t] = best
    pos = b > 0
    value = float(round_up(alpha[pos] @ b[pos], int(pos.sum()) + 1)) \
        if np.all(np.isfinite(alpha[pos])) else np.inf
    return UpperBackup(alpha=alpha, value=value, acts=acts, x=x / x.sum() if sx > 0 else x,
                       cont=cont)
