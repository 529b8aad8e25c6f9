"""The compiled loops of the joint state graph builder of :mod:`adgt.state_space` (numba).

Compiled on first use and cached on disk (``cache=True``). :func:`expand` expands a batch of
joint positions: it enumerates each position's moves from the per-node tables of multisets of
successors, sorts the next rows (reduced games), keys them, merges the moves to the same next
position (the cheapest cost per graph kept; through a table over the keys as they are
enumerated, or by sorting all of them) and numbers the new positions. Costs are summed
group after group in a fixed order, so every stage cost is the same to the bit whatever the
batch or the thread. One function of plain loops, no allocations or slice assignments, the
output and scratch arrays passed in (the radix sort and the candidate entry are inlined
helpers): numba's compile time grows quickly with all of these.
:func:`number` is the dense numbering of :func:`expand` on its own, for the threaded build
(positions expanded in parallel without a table, then numbered in order).
"""

from __future__ import annotations

import numpy as np

from ._jit import njit_for

njit = njit_for(__name__)  # numba's, or the identity in the Python copy (adgt._jit)

__all__ = ["expand", "number"]


@njit(cache=True, nogil=True, no_cpython_wrapper=True, inline="always")
def _radix_sort(ckey, order, s, skey, tkey, torder, bucket):  # pragma: no cover
    """Stable LSD radix sort of ``order[:s]`` by ``ckey`` (digits of up to 11 bits, fewer
    for few keys); ``skey``, ``tkey``, ``torder`` (s) and ``bucket`` (2049) are scratch.
    One call site, inlined: :func:`expand` compiles as one function."""
    kmin, kmax = ckey[0], ckey[0]
    for t in range(s):
        skey[t] = ckey[t]
        kmin = min(kmin, ckey[t])
        kmax = max(kmax, ckey[t])
    bits, width = 0, 4
    while (kmax - kmin) >> bits:
        bits += 1
    while width < 11 and (s >> width):
        width += 1
    mask = (1 << width) - 1
    for shift in range(0, bits, width):
        for d in range(mask + 2):
            bucket[d] = 0
        for j in range(s):
            bucket[(((skey[j] - kmin) >> shift) & mask) + 1] += 1
        for d in range(mask + 1):
            bucket[d + 1] += bucket[d]
        for j in range(s):
            d = ((skey[j] - kmin) >> shift) & mask
            tkey[bucket[d]] = skey[j]
            torder[bucket[d]] = order[j]
            bucket[d] += 1
        for j in range(s):
            skey[j] = tkey[j]
            order[j] = torder[j]


@njit(cache=True, nogil=True, no_cpython_wrapper=True, inline="always")
def _enter(merge, key, t, nd, slot, ckey, order, ccost, cand, K):  # pragma: no cover
    """Enter candidate ``t`` (key ``key``, costs ``cand``, ``K`` of them) for the sort;
    returns the number of distinct keys so far. With ``merge``: the key's first candidate
    takes the next distinct row ``nd`` (``slot[key]``); a later one is merged into that row
    as the sorted loop of :func:`expand` merges a later equal key. One call site, inlined."""
    if merge:
        e = np.int64(slot[key])
        if e < 0:
            slot[key] = nd
            ckey[nd] = key
            order[nd] = nd
            for k in range(K):
                ccost[nd, k] = cand[k]
            return nd + 1
        for k in range(K):
            a = ccost[e, k]
            if not (a < cand[k] or a != a):
                ccost[e, k] = cand[k]
        return nd
    ckey[t] = key
    order[t] = t
    for k in range(K):
        ccost[t, k] = cand[k]
    return nd


@njit(cache=True, nogil=True)
def expand(rows, start, size, count, tgt, cost, reduce, positional, base, with_cost, table,
           num_pos, counts, out, nxt, acost, fresh, work, crow, ccost, bucket, prow,
           pcost, slot):  # pragma: no cover
    """Blue's moves from the positions ``rows`` (b, M); returns ``(A_b, nf)``, having written
    ``counts`` (moves per position), the first ``A_b`` entries of ``out``, ``nxt`` (rows) and
    ``acost`` (K rows) and the first ``nf`` rows of ``fresh``.

    Slot j of position i starts a group of ``count[i, j]`` robots on one node (0: no group
    starts there, ``size[i, j]`` 1) moving by one of the multisets ``start[i, j]:start[i, j]
    + size[i, j]`` of ``tgt`` (targets in the first c columns) and ``cost``. A position's
    candidates are the Cartesian product of its groups' multisets, the first group slowest,
    their costs summed group after group, left to right. Reduced, the next rows are sorted and
    the candidates to the same next position merged (sorted by key, stable; per graph the cost
    kept as ``np.minimum`` keeps it, the later of equal ones, so a -0.0 and a 0.0
    come out as in ``np.minimum.reduceat``). Keys are ``row @ base``
    (``positional``) or ``base[row].sum()``.

    With a dense ``table`` (key -> position index, -1 unknown; size 0 for none) ``out`` gets
    the next positions' indices, the new ones numbered from ``num_pos`` in order of first
    appearance, entered in the table and their rows written to ``fresh``; without one
    ``out`` gets the keys and ``nxt`` the next rows. ``work`` (6, S), ``crow`` (S, M) and
    ``ccost`` (S, K) (S at least M and one position's candidates; ``ccost`` and ``acost``
    may be empty without ``with_cost``), ``bucket`` (2049), ``prow`` (M) and ``pcost``
    (M, K) are scratch.

    Reduced, with a ``slot`` table over the keys (every entry -1; size 0 for none) the
    candidates are merged as they are enumerated instead: the first of a key takes the next
    row of ``crow``/``ccost`` (``slot[key]``), a later one is merged into it by the same rule
    in the same order (the candidates' order, which the stable sort keeps within a key), and
    only the distinct keys are sorted; ``slot`` is reset to -1 before the next position. The
    same moves and costs to the bit, without writing every candidate and sorting them all.
    """
    b, M = rows.shape
    K = cost.shape[1]
    dense = table.size > 0
    merge = reduce and slot.size > 0
    ckey, order, torder, skey, tkey, digit = work[0], work[1], work[2], work[3], work[4], work[5]
    at, nfresh = 0, 0
    for i in range(b):
        s = 1
        for j in range(M):
            s *= size[i, j]
        for j in range(M):
            digit[j] = 0
        level = 0  # the first slot whose multiset changed
        nd = 0  # distinct keys so far (merge)
        for t in range(s):
            for j in range(level, M):
                c = count[i, j]
                r = start[i, j] + digit[j]
                for h in range(c):
                    prow[j + h] = tgt[r, h]
                if with_cost:  # pcost[j]: the cost of the groups up to slot j
                    for k in range(K):
                        if j == 0:
                            pcost[0, k] = cost[r, k]
                        elif c == 0:
                            pcost[j, k] = pcost[j - 1, k]
                        else:
                            pcost[j, k] = pcost[j - 1, k] + cost[r, k]
            u = nd if merge else t  # the row of crow the candidate is sorted into
            key = 0
            for j in range(M):
                v = prow[j]
                h = j - 1
                while reduce and h >= 0 and crow[u, h] > v:  # insertion sort of the row
                    crow[u, h + 1] = crow[u, h]
                    h -= 1
                crow[u, h + 1] = v
            for j in range(M):
                key += crow[u, j] * base[j] if positional else base[crow[u, j]]
            nd = _enter(merge, key, t, nd, slot, ckey, order, ccost, pcost[M - 1],
                        K if with_cost else 0)
            level = M - 1  # the next candidate: carry from the last slot
            while level > 0 and digit[level] + 1 == size[i, level]:
                digit[level] = 0
                level -= 1
            digit[level] += 1
        if merge:
            for t in range(nd):
                slot[ckey[t]] = -1
            s = nd
        if reduce and s > 1:
            _radix_sort(ckey, order, s, skey, tkey, torder, bucket)
        first = at
        j = 0
        while j < s:
            t = order[j]
            key = ckey[t]
            for k in range(K if with_cost else 0):
                acost[k, at] = ccost[t, k]
            j += 1
            while reduce and j < s and ckey[order[j]] == key:
                for k in range(K if with_cost else 0):
                    a = acost[k, at]
                    if not (a < ccost[order[j], k] or a != a):
                        acost[k, at] = ccost[order[j], k]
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
        counts[i] = at - first
    return at, nfresh


@njit(cache=True, nogil=True)
def number(keys, rows, table, num_pos, nfresh, fresh):  # pragma: no cover
    """Number the next positions ``keys`` (rows ``rows``) of moves found by :func:`expand`
    without a table, as :func:`expand` numbers them with the dense ``table``: in place (each
    key replaced by its position's index), the new ones numbered from ``num_pos + nfresh``
    in order of first appearance, entered in ``table`` and their rows written to ``fresh``
    from row ``nfresh``. Returns the new ``nfresh``."""
    M = rows.shape[1]
    for a in range(keys.size):
        key = keys[a]
        e = np.int64(table[key])
        if e < 0:
            e = num_pos + nfresh
            table[key] = e
            for h in range(M):
                fresh[nfresh, h] = rows[a, h]
            nfresh += 1
        keys[a] = e
    return nfresh
