"""Compiled residual loops of :mod:`adgt.certify` (numba; imported on the first check).

``u`` is the unit roundoff and ``tiny`` the smallest subnormal; the operations and their order
per term are those the module notes of :mod:`adgt.certify` analyse.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["lower", "upper"]


@njit(cache=True, nogil=True)
def lower(ptr, nxt, cost, Vs, Vrows, X, omg, n, u, tiny, miss_out, need_out):  # pragma: no cover
    """Per position: worst deficit of ``sum_r x_r R_rj`` against its rounding margin.

    The same operations, in the same order per term as the module notes describe:
    ``R = (C - t2) + t3``, ``B = C + t2 + |t3|`` with ``t2 = (1 - gamma) V(n)``,
    ``t3 = V(n) - V(s)`` (numba keeps IEEE semantics: no fast-math, so no reassociation).
    """
    P = ptr.size - 1
    m = Vrows.shape[0]
    coef = (2 * n + 4) * u
    absolute = (n + 4) * 16 * tiny
    for p in range(P):
        vs = Vs[p]
        worst = 0.0
        need = 0.0
        for c in range(ptr[p], ptr[p + 1]):
            C = cost[c]
            j = nxt[c]
            S = 0.0
            E = 0.0
            nz = False
            for i in range(m):
                xr = X[p, i]
                vn = Vrows[i, j]
                t2 = omg * vn
                t3 = vn - vs
                R = (C - t2) + t3
                B = C + t2 + abs(t3)
                S += xr * R
                E += xr * B
                if xr > 0 and B > 0:
                    nz = True
            margin = np.nextafter(E * coef, np.inf) + absolute if nz else 0.0
            if not margin <= S:  # (a NaN fails too)
                d = margin - S if margin > S else np.inf
                worst = max(worst, d)
                need = max(need, d / C if C > 0 else np.inf)
        miss_out[p] = worst
        need_out[p] = need


@njit(cache=True, nogil=True)
def upper(seg, act, q, pos_of, nxt, cost, Vs, Vrows, omg, n0, u, tiny, miss_out,
          need_out):  # pragma: no cover
    """Per position with a blue strategy: worst excess of ``sum_j y_j R_rj`` over the rows."""
    P = seg.size - 1
    m = Vrows.shape[0]
    absolute_base = 16 * tiny
    for p in range(P):
        lo, hi = seg[p], seg[p + 1]
        if hi == lo:
            continue
        vs = Vs[pos_of[p]]
        n = n0 + (hi - lo)
        coef = (2 * n + 4) * u
        paid = 0.0
        for e in range(lo, hi):
            paid += q[e] * cost[act[e]]
        worst = -np.inf
        for i in range(m):
            S = 0.0
            E = 0.0
            nz = False
            for e in range(lo, hi):
                C = cost[act[e]]
                vn = Vrows[i, nxt[act[e]]]
                t2 = omg * vn
                t3 = vn - vs
                R = (C - t2) + t3
                B = C + t2 + abs(t3)
                S += q[e] * R
                E += q[e] * B
                if q[e] > 0 and B > 0:
                    nz = True
            margin = np.nextafter(E * coef, np.inf) + (n + 4) * absolute_base if nz else 0.0
            t = S + margin
            worst = max(worst, t) if t == t else np.inf  # (a NaN fails)
        if worst > 0:
            miss_out[p] = worst
            need_out[p] = worst / paid if paid > 0 else np.inf
