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
clears its margin; written out for three red moves, fewer padded), and a block is checked
action by action only when one does not.
:func:`upper` runs over blue's support only and keeps the plain loop.
"""

from __future__ import annotations

import numpy as np

from ._jit import njit_for

njit = njit_for(__name__)  # numba's, or the identity in the Python copy (adgt._jit)

__all__ = ["lower", "lower_slack", "upper", "CHUNK"]

#: Blue actions screened together by :func:`lower` before any of them is checked exactly.
CHUNK = 16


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
def _lower_sums(C, j, vs, X, p, Vrows, m, omg):  # pragma: no cover - compiled
    """``(S, E, nz)`` of blue's action (cost C, next position j) at position p: the residual
    sum ``sum_r x_r R_rj``, its bound ``sum_r x_r B_rj`` and whether a term is positive."""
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
    return S, E, nz


@njit(cache=True, nogil=True, inline="always")
def _margin(E, nz, coef, absolute):  # pragma: no cover - compiled
    """The rounding margin of a term sum with bound E (0 where no term is positive)."""
    return np.nextafter(E * coef, np.inf) + absolute if nz else 0.0


@njit(cache=True, nogil=True)
def lower(ptr, nxt, cost, Vs, Vrows, X, omg, n, u, tiny, miss_out,
          need_out):  # pragma: no cover - compiled
    """Per position: worst deficit of ``sum_r x_r R_rj`` against its rounding margin.

    ``miss_out[p]`` is the largest deficit over blue's actions (0 where all pass),
    ``need_out[p]`` the largest ``deficit / C`` (``inf`` for a failing free action).

    Each term is computed with the same operations, in the same order as the module notes of
    :mod:`adgt.certify` describe: ``R = (C - t2) + t3``, ``B = C + t2 + |t3|`` with
    ``t2 = (1 - gamma) V(n)``, ``t3 = V(n) - V(s)``, and ``S = 0; S += x_r R_r`` over the red
    moves in order (numba keeps IEEE semantics: no fast-math, so no reassociation). Blocks of
    :data:`CHUNK` actions are first screened (module notes) by a branch-free loop written out
    for three red moves; with fewer, the missing moves are padded with ``x = 0`` and row 0's
    values: a padded product ``0 * R`` is a signed zero, which leaves both sums bit for bit as
    they are (``0 + a`` is never ``-0``, and ``s + (+-0) = s`` otherwise), or NaN where R is not
    finite, which fails the screen. A block with an action that does not clear the screen is
    checked action by action with the plain loop (with more than three moves, every block).
    """
    P = ptr.size - 1
    m = Vrows.shape[0]
    coef = (2 * n + 4) * u
    absolute = (n + 4) * 16 * tiny
    up1, absolute1 = _screen_constants(absolute, u, tiny)
    V0 = Vrows[0]
    V1 = Vrows[min(1, m - 1)]
    V2 = Vrows[min(2, m - 1)]
    for p in range(P):
        vs = Vs[p]
        x0 = X[p, 0]
        x1 = X[p, 1] if m > 1 else 0.0
        x2 = X[p, 2] if m > 2 else 0.0
        worst = 0.0
        need = 0.0
        hi = ptr[p + 1]
        for lo in range(ptr[p], hi, CHUNK):
            top = min(lo + CHUNK, hi)
            bad = m > 3
            if not bad:
                for c in range(lo, top):  # the screen
                    C = cost[c]
                    j = nxt[c]
                    vn = V0[j]
                    t2 = omg * vn
                    t3 = vn - vs
                    B0 = C + t2 + abs(t3)
                    S = 0.0 + x0 * ((C - t2) + t3)
                    E = 0.0 + x0 * B0
                    vn = V1[j]
                    t2 = omg * vn
                    t3 = vn - vs
                    B1 = C + t2 + abs(t3)
                    S += x1 * ((C - t2) + t3)
                    E += x1 * B1
                    vn = V2[j]
                    t2 = omg * vn
                    t3 = vn - vs
                    B2 = C + t2 + abs(t3)
                    S += x2 * ((C - t2) + t3)
                    E += x2 * B2
                    nz = ((x0 > 0) & (B0 > 0)) | ((x1 > 0) & (B1 > 0)) | ((x2 > 0) & (B2 > 0))
                    bad |= not _clears(S, E, nz, coef, up1, absolute1)
            if not bad:
                continue
            for c in range(lo, top):  # the plain check
                C = cost[c]
                S, E, nz = _lower_sums(C, nxt[c], vs, X, p, Vrows, m, omg)
                if _clears(S, E, nz, coef, up1, absolute1):
                    continue  # (the exact margin below is not smaller)
                margin = _margin(E, nz, coef, absolute)
                if not margin <= S:  # (a NaN fails too)
                    d = margin - S if margin > S else np.inf
                    worst = max(worst, d)
                    need = max(need, d / C if C > 0 else np.inf)
        miss_out[p] = worst
        need_out[p] = need


@njit(cache=True, nogil=True)
def lower_slack(ptr, nxt, cost, Vs, Vrows, X, omg, n, u, tiny, out):  # pragma: no cover
    """Per blue action c: ``out[c] = (margin - S, margin)`` of :func:`lower`'s plain check
    (``margin - S > 0``: the deficit; ``inf`` where it is NaN), every action, no screen.

    The widening by propagation of :func:`adgt.certify.inflate_lower` needs each action's
    shortfall, not only each position's worst one.
    """
    P = ptr.size - 1
    m = Vrows.shape[0]
    coef = (2 * n + 4) * u
    absolute = (n + 4) * 16 * tiny
    for p in range(P):
        vs = Vs[p]
        for c in range(ptr[p], ptr[p + 1]):
            S, E, nz = _lower_sums(cost[c], nxt[c], vs, X, p, Vrows, m, omg)
            margin = _margin(E, nz, coef, absolute)
            if margin <= S:  # it passes, by S - margin (0 where both are inf)
                d = margin - S
                out[c, 0] = d if d == d else 0.0
            else:  # the deficit (inf where it is NaN)
                out[c, 0] = margin - S if margin > S else np.inf
            out[c, 1] = margin


@njit(cache=True, nogil=True)
def upper(seg, act, q, pos_of, nxt, cost, Vs, Vrows, omg, n0, u, tiny, miss_out,
          need_out, keep_rows, rows_out):  # pragma: no cover
    """Per position with a blue strategy: worst excess of ``sum_j y_j R_rj`` over the rows.

    With ``keep_rows``, ``rows_out[p, i]`` (shape (P, m, 2)) receives ``(S + margin, margin)``
    of red's i-th move (``S + margin > 0``: the excess; ``inf`` where it is NaN), for the
    widening by propagation of :func:`adgt.certify.inflate_upper` (else it is not touched).
    """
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
            margin = _margin(E, nz, coef, (n + 4) * absolute_base)
            t = S + margin
            worst = max(worst, t) if t == t else np.inf  # (a NaN fails)
            if keep_rows:
                rows_out[p, i, 0] = t if t == t else np.inf
                rows_out[p, i, 1] = margin
        if worst > 0:
            miss_out[p] = worst
            need_out[p] = worst / paid if paid > 0 else np.inf
