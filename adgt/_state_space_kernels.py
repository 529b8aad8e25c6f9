"""The compiled loop of the joint state graph builder of :mod:`adgt.state_space` (numba).

Compiled on first use and cached on disk (``cache=True``). One function expands a batch of
joint positions: it enumerates each position's moves from the per-node tables of multisets of
successors, sorts the next rows (reduced games), keys them, merges the moves to the same next
position (the cheapest cost per graph kept) and numbers the new positions. Costs are summed
group after group in the order of the NumPy construction it replaced, so every stage cost is
the same to the bit.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["expand"]


@njit(cache=True, nogil=True)
def expand(rows, reduce, positional, base, off, size, tgt, cost, with_cost, budget, table,
           num_pos):  # pragma: no cover
    """Blue's moves from the first b of ``rows`` (W, M), at most ``budget`` candidates (b >= 1).

    The c robots on one node (a run of equal nodes of a sorted row when ``reduce``, else each
    robot alone, c = 1) move by a multiset of c successors: rows ``off[c, v]:off[c, v] +
    size[c, v]`` of ``tgt`` (targets in the first c columns) and ``cost`` (R, K). A position's
    candidates are the Cartesian product of its groups' multisets, the first group slowest;
    a candidate's cost is the sum of its groups' costs, left to right. Reduced, the next rows
    are sorted, and the candidates to the same next position merged (sorted by key, stable;
    per graph the cost kept as ``np.minimum`` keeps it, the first of equal ones). Keys are
    ``row @ base`` (``positional``) or ``base[row].sum()``.

    With a dense ``table`` (key -> position index, -1 unknown; size 0 for none) the new next
    positions are numbered from ``num_pos`` in order of first appearance, entered in the
    table and returned as ``fresh``, and ``out`` holds the next position indices; without
    one ``out`` holds the keys and ``nxt`` the next rows.

    Returns ``(b, counts, out, nxt, cost, fresh)``: moves per position, then each move's
    index or key, next row, costs (A_b, K) (empty without ``with_cost``) and the new rows.
    """
    W, M = rows.shape
    K = cost.shape[1]
    dense = table.size > 0
    gstart = np.empty((W, M), dtype=np.int64)  # a group's first table row
    gsize = np.empty((W, M), dtype=np.int64)  # its number of multisets
    gcount = np.empty((W, M), dtype=np.int64)  # its number of robots
    ngroups = np.empty(W, dtype=np.int64)
    b, total, smax = 0, 0, 1
    for i in range(W):
        g, s, m = 0, 1, 0
        while m < M:
            v = rows[i, m]
            c = 1
            if reduce:
                while m + c < M and rows[i, m + c] == v:
                    c += 1
            gstart[i, g] = off[c, v]
            gsize[i, g] = size[c, v]
            gcount[i, g] = c
            s *= size[c, v]
            g += 1
            m += c
        ngroups[i] = g
        if i > 0 and total + s > budget:
            break
        total += s
        smax = max(smax, s)
        b = i + 1
    counts = np.zeros(b, dtype=np.int64)
    out = np.empty(total, dtype=np.int64)
    nxt = np.empty((0 if dense else total, M), dtype=np.int64)
    acost = np.empty((total if with_cost else 0, K))
    fresh = np.empty((total if dense else 0, M), dtype=np.int64)
    ckey = np.empty(smax, dtype=np.int64)  # one position's candidates
    crow = np.empty((smax, M), dtype=np.int64)
    ccost = np.empty((smax if with_cost else 0, K))
    order = np.empty(smax, dtype=np.int64)
    skey = np.empty(smax, dtype=np.int64)
    tkey = np.empty(smax, dtype=np.int64)
    torder = np.empty(smax, dtype=np.int64)
    digit = np.zeros(M, dtype=np.int64)
    at, nfresh = 0, 0
    for i in range(b):
        G = ngroups[i]
        s = 1
        for g in range(G):
            s *= gsize[i, g]
        digit[:] = 0
        for t in range(s):
            m = 0
            for g in range(G):
                r = gstart[i, g] + digit[g]
                for j in range(gcount[i, g]):
                    crow[t, m] = tgt[r, j]
                    m += 1
                if with_cost:
                    if g == 0:
                        for k in range(K):
                            ccost[t, k] = cost[r, k]
                    else:
                        for k in range(K):
                            ccost[t, k] += cost[r, k]
            if reduce:  # insertion sort of the next row
                for j in range(1, M):
                    v = crow[t, j]
                    h = j - 1
                    while h >= 0 and crow[t, h] > v:
                        crow[t, h + 1] = crow[t, h]
                        h -= 1
                    crow[t, h + 1] = v
            key = 0
            if positional:
                for j in range(M):
                    key += crow[t, j] * base[j]
            else:
                for j in range(M):
                    key += base[crow[t, j]]
            ckey[t] = key
            order[t] = t
            g = G - 1  # the next candidate: the last group runs fastest
            while g >= 0:
                digit[g] += 1
                if digit[g] < gsize[i, g]:
                    break
                digit[g] = 0
                g -= 1
        if reduce:  # stable sort of the candidates by key: runs of 16, then merges
            for lo in range(0, s, 16):
                hi = min(lo + 16, s)
                for j in range(lo + 1, hi):
                    t = order[j]
                    key = ckey[t]
                    h = j - 1
                    while h >= lo and ckey[order[h]] > key:
                        order[h + 1] = order[h]
                        h -= 1
                    order[h + 1] = t
            for j in range(s):
                skey[j] = ckey[order[j]]
            width = 16
            while width < s:
                for lo in range(0, s, 2 * width):
                    mid = min(lo + width, s)
                    hi = min(lo + 2 * width, s)
                    p, q, o = lo, mid, lo
                    while p < mid and q < hi:
                        if skey[q] < skey[p]:
                            tkey[o] = skey[q]
                            torder[o] = order[q]
                            q += 1
                        else:
                            tkey[o] = skey[p]
                            torder[o] = order[p]
                            p += 1
                        o += 1
                    while p < mid:
                        tkey[o] = skey[p]
                        torder[o] = order[p]
                        p += 1
                        o += 1
                    while q < hi:
                        tkey[o] = skey[q]
                        torder[o] = order[q]
                        q += 1
                        o += 1
                for j in range(s):
                    skey[j] = tkey[j]
                    order[j] = torder[j]
                width *= 2
        start = at
        j = 0
        while j < s:
            t = order[j]
            key = ckey[t]
            if with_cost:
                for k in range(K):
                    acost[at, k] = ccost[t, k]
            j += 1
            if reduce:
                while j < s and ckey[order[j]] == key:
                    u = order[j]
                    if with_cost:
                        for k in range(K):
                            a = acost[at, k]
                            if not (a <= ccost[u, k] or a != a):
                                acost[at, k] = ccost[u, k]
                    j += 1
            if dense:
                e = np.int64(table[key])
                if e < 0:
                    e = num_pos + nfresh
                    table[key] = e
                    for h in range(M):
                        fresh[nfresh, h] = crow[t, h]
                    nfresh += 1
                out[at] = e
            else:
                out[at] = key
                for h in range(M):
                    nxt[at, h] = crow[t, h]
            at += 1
        counts[i] = at - start
    return (b, counts, out[:at].copy(), nxt[:at].copy() if not dense else nxt,
            acost[:at].copy() if with_cost else acost, fresh[:nfresh].copy())
