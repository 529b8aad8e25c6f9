"""Compiled (numba) kernels of the stage-game hot loop: the per-game simplex and the pruning.

Private module behind :mod:`adgt.matrix_games.exact`: every kernel loops over the games of a
CSR block (game g owns columns ``ptr[g]:ptr[g + 1]`` of a dense (m, A) payoff array), one game per
iteration, with work arrays allocated once per call (none per game). The functions are compiled
on first use and cached on disk (``cache=True``; the cache directory is ``__pycache__`` beside
this file, or ``NUMBA_CACHE_DIR`` when set). They release the GIL (``nogil=True``), so threads
over independent blocks run in parallel.

The simplex is the same method as the NumPy reference ``exact._solve_numpy`` (see the
:mod:`adgt.matrix_games.exact` docstring for the LP): Karlin's scaling to entries in [1, 2], warm
start from the previous basis where it is still primal feasible, Dantzig's rule while pivots make
progress and Bland's rule on a degenerate run, a fresh Gauss-Jordan inverse of the m x m basis
every pivot (no product-form drift), x from the simplex multipliers and y from the basic solution.
"""

from __future__ import annotations

import numpy as np
from numba import njit

#: Reduced-cost optimality tolerance in the scaled problem (same as ``exact._EPS_D``).
EPS_D = 1e-12
#: Smallest pivot element accepted in the ratio test.
EPS_PIV = 1e-11
#: Relative tolerance of ties in the ratio test.
EPS_TIE = 1e-12
#: Basis matrices with ``|det| <= DET_MIN`` count as singular (as ``exact._factor``).
DET_MIN = 1e-13


@njit(cache=True, nogil=True)
def _factor(S, n, bv, m, M, Binv, xB):  # pragma: no cover - compiled
    """Gauss-Jordan inverse of the basis ``[S | I][:, bv]`` into Binv; ``xB = Binv 1``.

    ``S`` is the game's scaled payoffs, (m, n) with n >= the game's columns. Returns False when the
    basis is numerically singular.
    """
    for r in range(m):
        v = bv[r]
        if v < n:
            for i in range(m):
                M[i, r] = S[i, v]
        else:
            for i in range(m):
                M[i, r] = 0.0
            M[v - n, r] = 1.0
    for i in range(m):
        for j in range(m):
            Binv[i, j] = 0.0
        Binv[i, i] = 1.0
    det = 1.0
    for c in range(m):
        p = c
        best = abs(M[c, c])
        for i in range(c + 1, m):
            if abs(M[i, c]) > best:
                best = abs(M[i, c])
                p = i
        if not best > 0.0:  # also catches nan
            return False
        if p != c:
            for j in range(m):
                t = M[c, j]
                M[c, j] = M[p, j]
                M[p, j] = t
                t = Binv[c, j]
                Binv[c, j] = Binv[p, j]
                Binv[p, j] = t
        piv = M[c, c]
        det *= piv
        inv = 1.0 / piv
        for j in range(m):
            M[c, j] *= inv
            Binv[c, j] *= inv
        for i in range(m):
            if i != c:
                f = M[i, c]
                if f != 0.0:
                    for j in range(m):
                        M[i, j] -= f * M[c, j]
                        Binv[i, j] -= f * Binv[c, j]
    if not abs(det) > DET_MIN:
        return False
    for i in range(m):
        s = 0.0
        for j in range(m):
            s += Binv[i, j]
        xB[i] = s
    return True


@njit(cache=True, nogil=True)
def _multipliers(Binv, bv, n, m, u):  # pragma: no cover - compiled
    """Simplex multipliers u = c_B^T B^{-1} (c_B = 1 on blue columns, 0 on slacks), into u."""
    for i in range(m):
        s = 0.0
        for r in range(m):
            if bv[r] < n:
                s += Binv[r, i]
        u[i] = s


@njit(cache=True, nogil=True)
def _price(S, n, m, u, inb, bland, d):  # pragma: no cover - compiled
    """Entering variable: Dantzig (largest reduced cost) or Bland (first positive); -1: optimal.

    Variables are the blue columns ``0..n-1`` then the slacks ``n..n+m-1``; the reduced cost of
    column j is ``d_j = 1 - u . S_j`` (computed row by row into the work array ``d``, which
    vectorises), that of slack i is ``-u_i``; basic variables are skipped.
    """
    for j in range(n):
        d[j] = 1.0
    for i in range(m):
        ui = u[i]
        for j in range(n):
            d[j] -= ui * S[i, j]
    best = EPS_D
    q = -1
    for j in range(n):
        if d[j] > best and not inb[j]:
            if bland:
                return j
            best = d[j]
            q = j
    for i in range(m):
        if inb[n + i]:
            continue
        dd = -u[i]
        if dd > best:
            if bland:
                return n + i
            best = dd
            q = n + i
    return q


@njit(cache=True, nogil=True)
def solve_block(V, nxt, cost, gamma, ptr, basis, has_basis, max_pivots, x, y, out_basis, ok,
                scale, lower, upper):  # pragma: no cover - compiled
    r"""Solve every game of a CSR block; writes x, y, out_basis, ok, scale, lower, upper.

    Parameters
    ----------
    V, nxt, cost, gamma
        The payoffs in factored form, :math:`Q_{ij} = \gamma V_{i, n_j} + c_j` (``V`` float64
        (m, P), ``nxt`` int64 (A,) in [0, P), ``cost`` float64 (A,); rounded as
        ``fl(fl(gamma v) + c)``, the bits of ``adgt.stage_games.stage_payoffs``): each game's
        columns are computed into a work array, never stored for the block. Red rows
        maximise. A dense (m, A) payoff array is ``V = Q``, ``nxt = 0..A-1``, ``cost = 0``,
        ``gamma = 1`` (exact).
    ptr : int64 (G + 1,)
        CSR pointer, every game non-empty.
    basis : int64 (G, m)
        Warm bases in local encoding (``j >= 0`` column j, ``-(i + 1)`` slack i); read only
        when ``has_basis``.
    has_basis : bool
    max_pivots : int
        Pivot limit per game.
    x : float64 (G, m); y : float64 (A,), zero on entry; out_basis : int64 (G, m);
    ok : bool (G,); scale : float64 (G,)
        Outputs (see ``exact.ExactBlockResult``).
    lower, upper : float64 (G,)
        Outputs: each game's certificate sums of x and y (:func:`bounds`, the same doubles).

    Returns
    -------
    (pivots, warm_hits) : (int, int)

    Notes
    -----
    Longer than 80 lines on purpose: the per-game loop (scaling, warm-basis check, pivots,
    read-off) is one compilation unit over work arrays allocated once per call, and it mirrors
    the NumPy reference ``exact._solve_chunk`` step by step, which is how the two are reviewed.
    It is kept whole so that numba compiles one frame that keeps its work arrays and scalars in
    registers, instead of calls that pass a dozen arrays per pivot.
    """
    m = V.shape[0]
    G = ptr.size - 1
    nmax = 1
    for g in range(G):
        nmax = max(nmax, ptr[g + 1] - ptr[g])
    Q = np.empty((m, nmax))  # the current game's payoffs
    vals = np.empty(nmax)
    offs = np.empty(nmax, dtype=np.int64)
    rows = np.empty(m, dtype=np.int64)
    lane = np.empty(8)
    stk = np.empty((64, 5), dtype=np.int64)
    acc = np.empty(64)
    S = np.empty((m, nmax))
    d = np.empty(nmax)
    inb = np.zeros(nmax + m, dtype=np.bool_)
    M = np.empty((m, m))
    Binv = np.empty((m, m))
    xB = np.empty(m)
    u = np.empty(m)
    dirn = np.empty(m)
    col = np.empty(m)
    bv = np.empty(m, dtype=np.int64)
    total = 0
    warm_hits = 0
    for g in range(G):
        a = ptr[g]
        n = ptr[g + 1] - a
        lo = np.inf
        hi = -np.inf
        for i in range(m):
            for j in range(n):
                q = gamma * V[i, nxt[a + j]] + cost[a + j]
                Q[i, j] = q
                if q < lo:
                    lo = q
                if q > hi:
                    hi = q
        scale[g] = max(abs(lo), abs(hi))
        if m == 1:  # blue's best column, first on ties
            jb = 0
            for j in range(1, n):
                if Q[0, j] < Q[0, jb]:
                    jb = j
            x[g, 0] = 1.0
            y[a + jb] = 1.0
            out_basis[g, 0] = jb
            ok[g] = True
            warm_hits += 1
            lower[g], upper[g] = _game_bounds(Q, 0, n, x, g, y, a, vals, offs, rows, lane,
                                              stk, acc)
            continue
        inv_span = 1.0 / (hi - lo) if hi > lo else 1.0
        for i in range(m):
            for j in range(n):
                S[i, j] = (Q[i, j] - lo) * inv_span + 1.0

        # ---- initial basis: the warm one where it is regular and primal feasible
        warm = False
        if has_basis:
            valid = True
            for r in range(m):
                b = basis[g, r]
                if b >= n or b < -m:
                    valid = False
                bv[r] = b if b >= 0 else n - b - 1
                for s in range(r):
                    if bv[s] == bv[r]:
                        valid = False
            if valid and _factor(S, n, bv, m, M, Binv, xB):
                warm = True
                for r in range(m):
                    if xB[r] < -1e-12:
                        warm = False
        if not warm:
            for r in range(m):
                bv[r] = n + r
                for s in range(m):
                    Binv[r, s] = 0.0
                Binv[r, r] = 1.0
                xB[r] = 1.0
        for r in range(m):
            inb[bv[r]] = True

        # ---- simplex
        done = False
        fresh = True  # Binv, xB belong to the current basis
        bland = False
        count = 0
        while True:
            if not fresh and not _factor(S, n, bv, m, M, Binv, xB):
                break  # numerically singular after a pivot: give up on this game
            fresh = False
            for r in range(m):
                xB[r] = max(xB[r], 0.0)
            _multipliers(Binv, bv, n, m, u)
            q = _price(S, n, m, u, inb, bland, d)
            if q < 0:
                done = True
                break
            if count >= max_pivots:
                break
            if q < n:
                for i in range(m):
                    col[i] = S[i, q]
            else:
                for i in range(m):
                    col[i] = 0.0
                col[q - n] = 1.0
            rmin = np.inf
            for i in range(m):
                s = 0.0
                for k in range(m):
                    s += Binv[i, k] * col[k]
                dirn[i] = s
                if s > EPS_PIV:
                    rmin = min(rmin, xB[i] / s)
            if not rmin < np.inf:  # unbounded: impossible for S > 0 except by round-off
                break
            lim = rmin * (1.0 + EPS_TIE) + 1e-15
            r = -1
            for i in range(m):
                if dirn[i] > EPS_PIV and xB[i] / dirn[i] <= lim:
                    if r < 0:
                        r = i
                    elif bland:
                        if bv[i] < bv[r]:
                            r = i
                    elif dirn[i] > dirn[r]:
                        r = i
            theta = xB[r] / dirn[r]
            inb[bv[r]] = False
            bv[r] = q
            inb[q] = True
            bland = theta <= 1e-14
            count += 1
        total += count

        # ---- strategies from the final basis
        good = True
        if not done:
            good = _factor(S, n, bv, m, M, Binv, xB)
            if good:
                _multipliers(Binv, bv, n, m, u)
        sx = 0.0
        sy = 0.0
        for i in range(m):
            sx += max(u[i], 0.0)
            if bv[i] < n:
                sy += max(xB[i], 0.0)
        if good and sx > 0.0 and sy > 0.0 and sx < np.inf and sy < np.inf:
            ok[g] = done
            for i in range(m):
                x[g, i] = max(u[i], 0.0) / sx
            for r in range(m):
                if bv[r] < n:
                    y[a + bv[r]] = max(xB[r], 0.0) / sy
        else:  # still probability vectors, flagged for the caller's fallback
            ok[g] = False
            for i in range(m):
                x[g, i] = 1.0 / m
            y[a] = 1.0
        for r in range(m):
            out_basis[g, r] = bv[r] if bv[r] < n else n - bv[r] - 1
            inb[bv[r]] = False
        if warm and count == 0 and ok[g]:
            warm_hits += 1
        lower[g], upper[g] = _game_bounds(Q, 0, n, x, g, y, a, vals, offs, rows, lane, stk,
                                          acc)
    return total, warm_hits


@njit(cache=True, nogil=True)
def undominated(ptr, nxt, cost, VL, VU, gamma, keep):  # pragma: no cover - compiled
    r"""Mask of the columns that the bracket cannot prove strictly dominated (in place).

    The payoffs are given in factored form and computed on the fly, never stored:
    :math:`QL_{rj} = \gamma\, VL_{r, n_j} + c_j` and :math:`QU_{rj} = \gamma\, VU_{r, n_j} + c_j`
    (``nxt`` int64 (A,), ``cost`` float64 (A,), ``VL``, ``VU`` float64 (m, P); rounded as
    ``fl(fl(gamma v) + c)``, the order of ``adgt.stage_games.stage_payoffs``). For each game,
    b is the column minimising :math:`\max_r QU_{rb}` (first on ties) and column j is dropped
    when :math:`QU_{rb} + 10^{-9}\max(1, |QU_{rb}|) < QL_{rj}` in every row r; b is always
    kept. A dense (m, A) pair is the case ``nxt = 0..A-1``, ``cost = 0``, ``gamma = 1``
    (exact: ``1 * v + 0 == v``). ``keep`` is bool (A,).
    """
    m = VL.shape[0]
    G = ptr.size - 1
    thr = np.empty(m)
    for g in range(G):
        a = ptr[g]
        e = ptr[g + 1]
        b = a
        wb = np.inf
        for j in range(a, e):
            n = nxt[j]
            c = cost[j]
            w = gamma * VU[0, n] + c
            for i in range(1, m):
                w = max(w, gamma * VU[i, n] + c)
            if w < wb:
                wb = w
                b = j
        nb = nxt[b]
        cb = cost[b]
        for i in range(m):
            ref = gamma * VU[i, nb] + cb
            thr[i] = ref + 1e-9 * max(1.0, abs(ref))
        for j in range(a, e):
            n = nxt[j]
            c = cost[j]
            dominated = True
            for i in range(m):
                if not thr[i] < gamma * VL[i, n] + c:
                    dominated = False
                    break
            keep[j] = not dominated
        keep[b] = True
    return keep


@njit(cache=True, nogil=True)
def _pairwise_leaf(vals, offs, t0, t1, lo, n, lane):  # pragma: no cover - compiled
    """One leaf (n <= 128) of :func:`_pairwise_sparse`: the sequential sum, or 8 lanes."""
    if n < 8:
        res = 0.0
        for t in range(t0, t1):
            res += vals[t]
        return res
    cut = lo + n - n % 8
    for i in range(8):
        lane[i] = 0.0
    for t in range(t0, t1):
        if offs[t] < cut:
            lane[(offs[t] - lo) % 8] += vals[t]
    res = ((lane[0] + lane[1]) + (lane[2] + lane[3])) + ((lane[4] + lane[5])
                                                         + (lane[6] + lane[7]))
    for t in range(t0, t1):
        if offs[t] >= cut:
            res += vals[t]
    return res


@njit(cache=True, nogil=True)
def _pairwise_sparse(vals, offs, t0, t1, lo, n, lane, stk, acc):  # pragma: no cover - compiled
    """NumPy's pairwise sum of ``a[lo:lo + n]`` for a vector a that is zero except
    ``vals[t]`` at ``offs[t]``.

    NumPy's order (``pairwise_sum`` of its float add loop, that of ``np.add.reduce`` on
    contiguous float64): below 8 entries a sequential sum; up to 128 eight running sums (lane
    ``i % 8``) combined as ``((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))``, then the
    remaining ``n % 8`` entries in turn; above, the two halves (the first rounded down to a
    multiple of 8) summed the same way and added. The terms ``t0 <= t < t1`` (offsets
    sorted, inside ``[lo, lo + n)``) are added in that association: adding an exact zero
    changes no partial sum (``s + 0 = s``, and a lane that holds only zeros contributes 0),
    so the result is the same double, at the cost of the non-zero terms only. The halving
    above 128 entries runs on an explicit stack (numba's cache mishandles recursion):
    ``lane`` is a work array of 8 doubles, ``stk`` int64 (64, 5), ``acc`` float64 (64,).
    """
    if n <= 128:
        return _pairwise_leaf(vals, offs, t0, t1, lo, n, lane)
    sp = 1
    stk[0, 0], stk[0, 1], stk[0, 2], stk[0, 3], stk[0, 4] = lo, n, t0, t1, 0
    rp = 0
    while sp > 0:
        q = sp - 1
        lo_, n_, u0, u1 = stk[q, 0], stk[q, 1], stk[q, 2], stk[q, 3]
        if u0 == u1:  # no non-zero term: the dense sum is 0
            acc[rp] = 0.0
            rp += 1
            sp -= 1
        elif n_ <= 128:
            acc[rp] = _pairwise_leaf(vals, offs, u0, u1, lo_, n_, lane)
            rp += 1
            sp -= 1
        elif stk[q, 4] == 0:
            stk[q, 4] = 1
            n2 = n_ // 2
            n2 -= n2 % 8
            tm = u0
            while tm < u1 and offs[tm] < lo_ + n2:
                tm += 1
            # right half below the left one on the stack: the left result comes first
            stk[sp, 0], stk[sp, 1], stk[sp, 2], stk[sp, 3] = lo_ + n2, n_ - n2, tm, u1
            stk[sp, 4] = 0
            stk[sp + 1, 0], stk[sp + 1, 1], stk[sp + 1, 2], stk[sp + 1, 3] = lo_, n2, u0, tm
            stk[sp + 1, 4] = 0
            sp += 2
        else:
            acc[rp - 2] = acc[rp - 2] + acc[rp - 1]
            rp -= 1
            sp -= 1
    return acc[0]


@njit(cache=True, nogil=True)
def _game_bounds(Q, c0, n, x, g, y, a, vals, offs, rows, lane, stk, acc
                 ):  # pragma: no cover - compiled
    """:func:`bounds` of one game: its payoffs are ``Q[:, c0:c0 + n]``, its blue strategy
    ``y[a:a + n]``, red's ``x[g]``; the rest are work arrays (of at least n, m, 8 entries
    and the stack of :func:`_pairwise_sparse`). Returns ``(lower, upper)``."""
    m = Q.shape[0]
    nr = 0
    for i in range(m):
        if x[g, i] != 0.0:
            rows[nr] = i
            nr += 1
    lo = np.inf
    for j in range(n):
        s = 0.0
        for t in range(nr):
            i = rows[t]
            s += x[g, i] * Q[i, c0 + j]
        lo = min(lo, s)
    ns = 0
    for j in range(1, n):
        if y[a + j] != 0.0:
            offs[ns] = j
            ns += 1
    hi = -np.inf
    for i in range(m):
        for t in range(ns):
            vals[t] = Q[i, c0 + offs[t]] * y[a + offs[t]]
        s = Q[i, c0] * y[a]
        if n > 1:
            s += _pairwise_sparse(vals, offs, 0, ns, 1, n - 1, lane, stk, acc)
        hi = max(hi, s)
    return lo, hi


@njit(cache=True, nogil=True)
def bounds(Q, ptr, x, y, lower, upper):  # pragma: no cover - compiled
    r"""Certificate sums of every game, in place: :math:`\min_j (x^TQ)_j`, :math:`\max_i (Qy)_i`.

    ``Q`` float64 (m, A), ``x`` (G, m), ``y`` (A,), ``lower``, ``upper`` (G,). Both are
    floating-point sums of the products (the contract of the outward rounding in
    ``adgt.shapley._step``), in the order of the NumPy formulas they replaced (kept in
    ``tests/test_kernel.py``, which compares them bit for bit): :math:`x^TQ` row by row,
    :math:`Qy` as ``np.add.reduceat`` sums (the first product, plus the pairwise sum of the
    others). Only the non-zero entries of x and y are multiplied: a zero product adds
    nothing to a sum (:func:`_pairwise_sparse`), so the doubles are the same (for finite Q).
    """
    m = Q.shape[0]
    nmax = 1
    for g in range(ptr.size - 1):
        nmax = max(nmax, ptr[g + 1] - ptr[g])
    vals = np.empty(nmax)
    offs = np.empty(nmax, dtype=np.int64)
    rows = np.empty(m, dtype=np.int64)
    lane = np.empty(8)
    stk = np.empty((64, 5), dtype=np.int64)
    acc = np.empty(64)
    for g in range(ptr.size - 1):
        a = ptr[g]
        lower[g], upper[g] = _game_bounds(Q, a, ptr[g + 1] - a, x, g, y, a, vals, offs, rows,
                                          lane, stk, acc)
    return lower, upper
