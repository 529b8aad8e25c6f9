"""Compiled residual loops of :mod:`adgt.certify` (numba; imported on the first check).

``u`` is the unit roundoff and ``tiny`` the smallest subnormal; the operations and their order
per term are those the module notes of :mod:`adgt.certify` analyse.

Screening (:func:`lower`). The rounding margin of a term sum is ``fl(nextafter(e, inf) + a)``
with ``e = fl(E * coef)`` and ``a`` a small multiple of ``tiny``; ``nextafter`` is a library
call, and calling it for every blue action was about half the time of the check. For every
``e >= 0`` (zero of either sign, subnormal, normal, ``inf``) the bound
``M' = fl(fl(e * (1 + 2u)) + (a + tiny))`` is never below the margin: for a normal e in
``[2^q, 2^(q+1))`` the exact product ``e + e 2^-52`` is at least ``e + 2^(q-52) =
nextafter(e, inf)`` (a double, or the overflow to ``inf``, which is then also
``nextafter(max, inf)``), so its rounding is too (rounding to nearest is monotone); for a
subnormal or zero e, ``fl(e (1 + 2u)) >= e`` and ``nextafter(e, inf) = e + tiny``; ``a + tiny``
is exact (a small multiple of tiny); and ``fl(x + y)`` is monotone in x and y. So a sum that
clears ``M'`` clears the margin, and only the others (a NaN or a negative e fails the screen,
so they are among them) are checked with the exact expression: the outputs are bit-identical
to checking every action with ``nextafter`` (tested against a plain-Python loop). Blocks of
:data:`CHUNK` actions are screened with a branch-free loop (the common case: every action
clears its margin), and a block is checked action by action only when one does not.
:func:`upper` runs over blue's support only and keeps the plain loop.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["lower", "upper", "CHUNK"]

#: Blue actions screened together by :func:`lower` before any of them is checked exactly.
CHUNK = 16


@njit(cache=True, nogil=True, inline="always")
def _term(xr, vn, vs, C, omg):  # pragma: no cover - compiled
    """``(x_r R, x_r B, x_r > 0 and B > 0)`` of one (action, red move) term.

    The same operations, in the same order per term as the module notes of
    :mod:`adgt.certify` describe: ``R = (C - t2) + t3``, ``B = C + t2 + |t3|`` with
    ``t2 = (1 - gamma) V(n)``, ``t3 = V(n) - V(s)`` (numba keeps IEEE semantics: no
    fast-math, so no reassociation).
    """
    t2 = omg * vn
    t3 = vn - vs
    R = (C - t2) + t3
    B = C + t2 + abs(t3)
    return xr * R, xr * B, (xr > 0) & (B > 0)


@njit(cache=True, nogil=True, inline="always")
def _sums3(c, nxt, cost, vs, V0, V1, V2, x0, x1, x2, omg):  # pragma: no cover - compiled
    """``(S, E, nz)`` of blue action c over three red moves, ``S = ((0 + a_0) + a_1) + a_2``.

    The order of ``S = 0; S += x_r R_r`` over r (:func:`_sums`), written out.
    """
    C = cost[c]
    j = nxt[c]
    a0, b0, z0 = _term(x0, V0[j], vs, C, omg)
    a1, b1, z1 = _term(x1, V1[j], vs, C, omg)
    a2, b2, z2 = _term(x2, V2[j], vs, C, omg)
    return ((0.0 + a0) + a1) + a2, ((0.0 + b0) + b1) + b2, z0 | z1 | z2


@njit(cache=True, nogil=True, inline="always")
def _sums2(c, nxt, cost, vs, V0, V1, x0, x1, omg):  # pragma: no cover - compiled
    """:func:`_sums3` for two red moves."""
    C = cost[c]
    j = nxt[c]
    a0, b0, z0 = _term(x0, V0[j], vs, C, omg)
    a1, b1, z1 = _term(x1, V1[j], vs, C, omg)
    return (0.0 + a0) + a1, (0.0 + b0) + b1, z0 | z1


@njit(cache=True, nogil=True, inline="always")
def _sums1(c, nxt, cost, vs, V0, x0, omg):  # pragma: no cover - compiled
    """:func:`_sums3` for one red move."""
    a0, b0, z0 = _term(x0, V0[nxt[c]], vs, cost[c], omg)
    return 0.0 + a0, 0.0 + b0, z0


@njit(cache=True, nogil=True, inline="always")
def _sums(c, p, nxt, cost, vs, Vrows, X, omg):  # pragma: no cover - compiled
    """``(S, E, nz)`` of blue action c at position p over any number of red moves."""
    C = cost[c]
    j = nxt[c]
    S = 0.0
    E = 0.0
    nz = False
    for i in range(Vrows.shape[0]):
        a, b, z = _term(X[p, i], Vrows[i, j], vs, C, omg)
        S += a
        E += b
        nz |= z
    return S, E, nz


@njit(cache=True, nogil=True, inline="always")
def _screen_constants(absolute, u, tiny):  # pragma: no cover - compiled
    """``(1 + 2u, absolute + tiny)``: the factor and the addend of the bound M' (module notes)."""
    return 1.0 + 2.0 * u, absolute + tiny


@njit(cache=True, nogil=True, inline="always")
def _bound(e, up1, absolute1):  # pragma: no cover - compiled
    """``M' = fl(fl(e (1 + 2u)) + (absolute + tiny))``, at least the margin where ``e >= 0``."""
    return e * up1 + absolute1


@njit(cache=True, nogil=True, inline="always")
def _clears(S, E, nz, coef, up1, absolute1):  # pragma: no cover - compiled
    """Whether the computed sum S surely clears its margin (the screen, module notes)."""
    if nz:
        e = E * coef
        return (e >= 0.0) & (_bound(e, up1, absolute1) <= S)
    return S >= 0.0


@njit(cache=True, nogil=True, inline="always")
def _deficit(S, E, nz, coef, absolute):  # pragma: no cover - compiled
    """How far S misses its exact margin ``fl(nextafter(E coef) + absolute)``; <= 0: passes."""
    margin = np.nextafter(E * coef, np.inf) + absolute if nz else 0.0
    if margin <= S:
        return 0.0
    return margin - S if margin > S else np.inf  # (a NaN fails too)


@njit(cache=True, nogil=True)
def lower(ptr, nxt, cost, Vs, Vrows, X, omg, n, u, tiny, miss_out,
          need_out):  # pragma: no cover - compiled
    """Per position: worst deficit of ``sum_r x_r R_rj`` against its rounding margin.

    ``miss_out[p]`` is the largest deficit over blue's actions (0 where all pass),
    ``need_out[p]`` the largest ``deficit / C`` (``inf`` for a failing free action). Blocks of
    :data:`CHUNK` actions are screened first with a branch-free loop (module notes), and only
    a block with an action that does not clear the screen is checked action by action. The
    sums are written out for up to three red moves (:func:`_sums3`), in the order of the loop
    :func:`_sums`.
    """
    P = ptr.size - 1
    m = Vrows.shape[0]
    coef = (2 * n + 4) * u
    absolute = (n + 4) * 16 * tiny
    up1, absolute1 = _screen_constants(absolute, u, tiny)
    V0 = Vrows[0]
    V1 = Vrows[min(1, m - 1)]
    V2 = Vrows[min(2, m - 1)]
    dS = np.empty(CHUNK)  # one block's exact deficits
    for p in range(P):
        vs = Vs[p]
        x0 = X[p, 0]
        x1 = X[p, min(1, m - 1)]
        x2 = X[p, min(2, m - 1)]
        worst = 0.0
        need = 0.0
        hi = ptr[p + 1]
        for lo in range(ptr[p], hi, CHUNK):
            top = min(lo + CHUNK, hi)
            bad = False
            if m == 3:
                for c in range(lo, top):
                    S, E, nz = _sums3(c, nxt, cost, vs, V0, V1, V2, x0, x1, x2, omg)
                    bad |= not _clears(S, E, nz, coef, up1, absolute1)
                if bad:
                    for c in range(lo, top):
                        S, E, nz = _sums3(c, nxt, cost, vs, V0, V1, V2, x0, x1, x2, omg)
                        dS[c - lo] = (0.0 if _clears(S, E, nz, coef, up1, absolute1)
                                      else _deficit(S, E, nz, coef, absolute))
            elif m == 2:
                for c in range(lo, top):
                    S, E, nz = _sums2(c, nxt, cost, vs, V0, V1, x0, x1, omg)
                    bad |= not _clears(S, E, nz, coef, up1, absolute1)
                if bad:
                    for c in range(lo, top):
                        S, E, nz = _sums2(c, nxt, cost, vs, V0, V1, x0, x1, omg)
                        dS[c - lo] = (0.0 if _clears(S, E, nz, coef, up1, absolute1)
                                      else _deficit(S, E, nz, coef, absolute))
            elif m == 1:
                for c in range(lo, top):
                    S, E, nz = _sums1(c, nxt, cost, vs, V0, x0, omg)
                    bad |= not _clears(S, E, nz, coef, up1, absolute1)
                if bad:
                    for c in range(lo, top):
                        S, E, nz = _sums1(c, nxt, cost, vs, V0, x0, omg)
                        dS[c - lo] = (0.0 if _clears(S, E, nz, coef, up1, absolute1)
                                      else _deficit(S, E, nz, coef, absolute))
            else:
                bad = True
                for c in range(lo, top):
                    S, E, nz = _sums(c, p, nxt, cost, vs, Vrows, X, omg)
                    dS[c - lo] = (0.0 if _clears(S, E, nz, coef, up1, absolute1)
                                  else _deficit(S, E, nz, coef, absolute))
            if not bad:
                continue
            for c in range(lo, top):
                d = dS[c - lo]
                if d > 0.0:
                    worst = max(worst, d)
                    C = cost[c]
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
