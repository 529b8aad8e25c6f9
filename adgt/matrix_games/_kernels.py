"""Compiled (numba) kernels of the stage-game hot loop: the per-game simplex and the pruning.

Private module behind :mod:`adgt.matrix_games.exact`: every kernel loops over the games of a
CSR block (game g owns columns ``ptr[g]:ptr[g + 1]`` of a dense (m, A) payoff array), one game per
iteration, with work arrays allocated once per call (none per game). The functions are compiled
on first use and cached on disk (``cache=True``; the cache directory is ``__pycache__`` beside
this file, or ``NUMBA_CACHE_DIR`` when set). They release the GIL (``nogil=True``), so threads
over independent blocks run in parallel. Helpers only called from compiled code have no
CPython wrapper (``no_cpython_wrapper=True``: less to compile on a cold cache).

The simplex is the same method as the tests' NumPy reference
(``tests/reference/numpy_simplex.py``; see the :mod:`adgt.matrix_games.exact` docstring for the
LP): Karlin's scaling to entries in [1, 2], warm start from the previous basis where it is still
primal feasible, Dantzig's rule while pivots make progress and Bland's rule on a degenerate run,
a fresh Gauss-Jordan inverse of the m x m basis every pivot (no product-form drift), x from the
simplex multipliers and y from the basic solution.

The two simplex methods, :func:`solve_block` (scaled payoffs) and :func:`refine_block` (the
original payoffs, refined solves), are built from shared pivoting steps: the pivot-row search
and row swap of both factorisations, a variable's column, the basis encoding, the primal ratio
test, the basis exchange and the read-off of the strategies. The helpers are inlined into
their callers (``inline="always"``: calls that pass a dozen work arrays per pivot cost run
time), except the factorisation, the multipliers and the pricing of the scaled simplex and the
refined solves, which are compiled once and called.
"""

from __future__ import annotations

import numpy as np

from .._jit import njit_for

njit = njit_for(__name__)  # numba's, or the identity in the Python copy (adgt._jit)

#: Reduced-cost optimality tolerance in the scaled problem (entries of Q' lie in [1, 2]).
EPS_D = 1e-12
#: Smallest pivot element accepted in the ratio test.
EPS_PIV = 1e-11
#: Relative tolerance of ties in the ratio test.
EPS_TIE = 1e-12
#: Basis matrices with ``|det| <= DET_MIN`` count as singular.
DET_MIN = 1e-13
#: Iterative-refinement steps of ``_refined_solve`` at most (each gains -log10(cond * 2^-53)
#: digits; it stops when the correction no longer changes the solution).
REFINE_STEPS = 8
#: ``refine_block``: reduced costs (over ``max(1, max |Q_g|)``) below ``-EPS_OPT`` may enter.
EPS_OPT = 1e-13
#: ``refine_block``: a start basis may have basic values down to ``-EPS_FEAS`` (slacks over
#: ``max(1, max |Q_g|)``).
EPS_FEAS = 1e-14
#: ``refine_block`` stops where its negative reduced costs and basic values together leave
#: less than this to the certificate, relative (the caller accepts 1e-10): no pivoting on
#: round-off.
EPS_GOOD = 1e-12


#: Options of the compiled helpers that only compiled code calls: no CPython wrapper (less to
#: compile on a cold cache); ``_inline``: inlined into each caller.
_helper = njit(cache=True, nogil=True, no_cpython_wrapper=True)
_inline = njit(cache=True, nogil=True, no_cpython_wrapper=True, inline="always")


@_inline
def _pivot_row(A, c, k):  # pragma: no cover - compiled
    """Partial pivoting: the row p in ``[c, k)`` of the largest ``|A[p, c]|`` (the first on
    ties), and that magnitude."""
    p = c
    best = abs(A[c, c])
    for i in range(c + 1, k):
        if abs(A[i, c]) > best:
            best = abs(A[i, c])
            p = i
    return p, best


@_inline
def _swap_rows(A, c, p, k):  # pragma: no cover - compiled
    """Exchange rows c and p of ``A[:, :k]``."""
    for j in range(k):
        t = A[c, j]
        A[c, j] = A[p, j]
        A[p, j] = t


@_inline
def _identity(A, m):  # pragma: no cover - compiled
    """``A[:m, :m] = I``."""
    for i in range(m):
        for j in range(m):
            A[i, j] = 0.0
        A[i, i] = 1.0


@_inline
def _variable_column(A, c0, v, n, m, k, out, c):  # pragma: no cover - compiled
    """Column of variable v of ``[A_g | I]`` into column c of ``out`` (k rows): game column v
    (``A[:, c0 + v]``, then a 1 in row m when ``k > m``: the convexity row of
    :func:`_basis_system`) or, for ``v >= n``, the unit vector of slack ``v - n``. (Column c
    of a matrix, not a column view: the view's strided layout costs time in the pivots.)"""
    if v < n:
        for i in range(m):
            out[i, c] = A[i, c0 + v]
        if k > m:
            out[m, c] = 1.0
    else:
        for i in range(k):
            out[i, c] = 0.0
        out[v - n, c] = 1.0


@_inline
def _decode_basis(basis, g, n, m, bv):  # pragma: no cover - compiled
    """Variables of ``basis[g]`` (local encoding: ``j >= 0`` column j, ``-(i + 1)`` slack i)
    into bv (columns ``0..n-1``, slacks ``n..n+m-1``); False where an entry is out of range
    or repeated."""
    valid = True
    for r in range(m):
        v = basis[g, r]
        if v >= n or v < -m:
            valid = False
        bv[r] = v if v >= 0 else n - v - 1
        for s in range(r):
            if bv[s] == bv[r]:
                valid = False
    return valid


@_inline
def _encode_basis(bv, n, m, basis, g):  # pragma: no cover - compiled
    """The inverse of :func:`_decode_basis`: bv into ``basis[g]``."""
    for r in range(m):
        basis[g, r] = bv[r] if bv[r] < n else n - bv[r] - 1


@_inline
def _mark(bv, m, inb, value):  # pragma: no cover - compiled
    """``inb[bv[r]] = value`` for the m basic variables."""
    for r in range(m):
        inb[bv[r]] = value


@_inline
def _exchange(bv, inb, r, q):  # pragma: no cover - compiled
    """The pivot's basis change: variable q enters in row r, ``bv[r]`` leaves."""
    inb[bv[r]] = False
    bv[r] = q
    inb[q] = True


@_inline
def _ratio_test(val, dirn, bv, m, bland, slack):  # pragma: no cover - compiled
    """Primal ratio test: the leaving row and the step ``min max(val_r, 0) / dirn_r`` over
    the pivot elements ``dirn_r > EPS_PIV``.

    Ties (ratios up to the minimum times ``1 + EPS_TIE``, plus ``slack``) go to the largest
    pivot element, or under Bland's rule to the smallest basic variable. Returns
    ``(-1, inf)`` when no pivot element qualifies (unbounded).
    """
    rmin = np.inf
    for r in range(m):
        if dirn[r] > EPS_PIV:
            rmin = min(rmin, max(val[r], 0.0) / dirn[r])
    if not rmin < np.inf:
        return -1, rmin
    lim = rmin * (1.0 + EPS_TIE) + slack
    p = -1
    for r in range(m):
        if dirn[r] > EPS_PIV and max(val[r], 0.0) / dirn[r] <= lim:
            if p < 0:
                p = r
            elif bland:
                if bv[r] < bv[p]:
                    p = r
            elif dirn[r] > dirn[p]:
                p = r
    return p, rmin


@_inline
def _read_strategies(u, xB, bv, n, m, x, g, y, a):  # pragma: no cover - compiled
    """Red's strategy ``max(u, 0)`` and blue's (the basic columns' ``max(xB, 0)``), each
    normalised, into ``x[g]`` and ``y[a:a + n]`` (zero off blue's basic columns); False,
    writing nothing, when either total is not positive and finite."""
    sx = 0.0
    sy = 0.0
    for i in range(m):
        sx += max(u[i], 0.0)
        if bv[i] < n:
            sy += max(xB[i], 0.0)
    if not (sx > 0.0 and sy > 0.0 and sx < np.inf and sy < np.inf):
        return False
    for i in range(m):
        x[g, i] = max(u[i], 0.0) / sx
    for j in range(n):
        y[a + j] = 0.0
    for r in range(m):
        if bv[r] < n:
            y[a + bv[r]] = max(xB[r], 0.0) / sy
    return True


@_helper
def _factor(S, n, bv, m, M, Binv, xB):  # pragma: no cover - compiled
    """Gauss-Jordan inverse of the basis ``[S | I][:, bv]`` into Binv; ``xB = Binv 1``.

    ``S`` is the game's scaled payoffs, (m, n) with n >= the game's columns. Returns False when the
    basis is numerically singular.
    """
    for r in range(m):
        _variable_column(S, 0, bv[r], n, m, m, M, r)
    _identity(Binv, m)
    det = 1.0
    for c in range(m):
        p, best = _pivot_row(M, c, m)
        if not best > 0.0:  # also catches nan
            return False
        if p != c:
            _swap_rows(M, c, p, m)
            _swap_rows(Binv, c, p, m)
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


@_helper
def _multipliers(Binv, bv, n, m, u):  # pragma: no cover - compiled
    """Simplex multipliers u = c_B^T B^{-1} (c_B = 1 on blue columns, 0 on slacks), into u."""
    for i in range(m):
        s = 0.0
        for r in range(m):
            if bv[r] < n:
                s += Binv[r, i]
        u[i] = s


@_helper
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


@_inline
def _game_payoffs(V, nxt, cost, gamma, a, n, m, Q):  # pragma: no cover - compiled
    r"""The game's payoffs :math:`\gamma V_{i, n_j} + c_j` (columns ``a..a+n-1``) into
    ``Q[:, :n]``; returns their minimum and maximum."""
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
    return lo, hi


@_inline
def _scaled(Q, n, m, lo, hi, S):  # pragma: no cover - compiled
    """Karlin's scaling of ``Q[:, :n]`` (entries from lo to hi) to [1, 2], into S."""
    inv_span = 1.0 / (hi - lo) if hi > lo else 1.0
    for i in range(m):
        for j in range(n):
            S[i, j] = (Q[i, j] - lo) * inv_span + 1.0


@_inline
def _start_basis(S, n, m, basis, g, has_basis, bv, M, Binv, xB):  # pragma: no cover - compiled
    """Initial basis of the scaled simplex into bv, Binv, xB: ``basis[g]`` where it is regular
    and primal feasible (``xB >= -1e-12``), else the slack basis. Returns whether warm."""
    if has_basis and _decode_basis(basis, g, n, m, bv) and _factor(S, n, bv, m, M, Binv, xB):
        warm = True
        for r in range(m):
            if xB[r] < -1e-12:
                warm = False
        if warm:
            return True
    for r in range(m):
        bv[r] = n + r
        xB[r] = 1.0
    _identity(Binv, m)
    return False


@_inline
def _simplex(S, n, m, bv, inb, max_pivots, M, Binv, xB, u, d, col, dirn
             ):  # pragma: no cover - compiled
    """The scaled simplex from the basis bv (Binv and xB belong to it), at most max_pivots
    pivots: each round refactorises the basis, prices (:func:`_price`) and pivots. Dantzig's
    rule, Bland's after a degenerate pivot (step <= 1e-14). Returns ``(optimal, pivots)``;
    on optimality u holds the multipliers and xB the basic solution (clipped at 0)."""
    fresh = True  # Binv, xB belong to the current basis
    bland = max_pivots < 0  # False, typed as a run-time bool: _price compiles once
    count = 0
    while True:
        if not fresh and not _factor(S, n, bv, m, M, Binv, xB):
            return False, count  # numerically singular after a pivot: give up on this game
        fresh = False
        for r in range(m):
            xB[r] = max(xB[r], 0.0)
        _multipliers(Binv, bv, n, m, u)
        q = _price(S, n, m, u, inb, bland, d)
        if q < 0:
            return True, count
        if count >= max_pivots:
            return False, count
        if q < n:  # q's column of [S | I], written here: through a (m, 1) matrix or a
            for i in range(m):  # reshaped view (_variable_column) it costs ~20 % of the pivots
                col[i] = S[i, q]
        else:
            for i in range(m):
                col[i] = 0.0
            col[q - n] = 1.0
        for i in range(m):
            s = 0.0
            for k in range(m):
                s += Binv[i, k] * col[k]
            dirn[i] = s
        r, _ = _ratio_test(xB, dirn, bv, m, bland, 1e-15)
        if r < 0:  # unbounded: impossible for S > 0 except by round-off
            return False, count
        bland = xB[r] / dirn[r] <= 1e-14
        _exchange(bv, inb, r, q)
        count += 1


@_inline
def _one_row_game(Q, n, g, a, x, y, out_basis):  # pragma: no cover - compiled
    """A game with one red row: blue's best column (the first on ties); returns its payoff."""
    jb = 0
    for j in range(1, n):
        if Q[0, j] < Q[0, jb]:
            jb = j
    x[g, 0] = 1.0
    y[a + jb] = 1.0
    out_basis[g, 0] = jb
    return Q[0, jb]


@_inline
def _left_out(games, ptr, basis, has_basis, x, y, out_basis, ok, scale, lower, upper
              ):  # pragma: no cover - compiled
    """The outputs of :func:`solve_block` for the games not in ``games``: the warm basis
    (``basis[g]``, or the slack basis), pure strategies (red's row 0, blue's first column),
    ``ok``, scale 1 and NaN certificate sums. False, writing nothing, when ``games`` repeats
    a game."""
    G = ptr.size - 1
    m = x.shape[1]
    listed = np.zeros(G, dtype=np.bool_)
    for gi in range(games.size):
        if listed[games[gi]]:
            return False
        listed[games[gi]] = True
    for g in range(G):
        if listed[g]:
            continue
        for i in range(m):
            x[g, i] = 0.0
            out_basis[g, i] = basis[g, i] if has_basis else -(i + 1)
        x[g, 0] = 1.0
        y[ptr[g]] = 1.0
        ok[g] = True
        scale[g] = 1.0
        lower[g] = np.nan
        upper[g] = np.nan
    return True


@njit(cache=True, nogil=True)
def solve_block(V, nxt, cost, gamma, ptr, basis, has_basis, max_pivots, x, y, out_basis, ok,
                scale, lower, upper, gs_row, gs_pos, gs_upper, gs_n, bound, games
                ):  # pragma: no cover - compiled
    r"""Solve the listed games of a CSR block; writes x, y, out_basis, ok, scale, lower, upper.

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
    gs_row, gs_pos, gs_upper, gs_n, bound
        Gauss-Seidel in place (``gs_row >= 0``): game g is the state whose own value is
        ``V[gs_row, gs_pos + g]``, and each game whose certificate closes (``ok`` and a gap
        of at most 1e-10 relative) has its certified bound written to ``bound[g]``
        (:func:`gs_bound`: red's for the lower iterate, blue's for the upper one when
        ``gs_upper``, with ``gs_n`` roundings of the payoffs) and, where it improves on it,
        to ``V[gs_row, gs_pos + g]``, which the games solved after it read. ``bound`` is NaN
        for the other games. ``gs_row = -1``: Jacobi, ``bound`` untouched.
    games : int64 (k,)
        The games to solve, in this order (distinct, in ``[0, G)``); the others are filled
        in by :func:`_left_out`.

    Returns
    -------
    (pivots, warm_hits) : (int, int)
        ``(-1, 0)``, solving nothing, when ``games`` repeats a game.

    Notes
    -----
    Per game: the payoffs and their scaling (:func:`_game_payoffs`, :func:`_scaled`), the
    start basis (:func:`_start_basis`), the simplex (:func:`_simplex`) and the read-off of
    both strategies from the final basis (:func:`_read_strategies`), over work arrays
    allocated once per call.
    """
    m = V.shape[0]
    G = ptr.size - 1
    if not _left_out(games, ptr, basis, has_basis, x, y, out_basis, ok, scale, lower, upper):
        return -1, 0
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
    col = np.empty(m)  # the entering column
    bv = np.empty(m, dtype=np.int64)
    total = 0
    warm_hits = 0
    for gi in range(games.size):
        g = games[gi]
        a = ptr[g]
        n = ptr[g + 1] - a
        lo, hi = _game_payoffs(V, nxt, cost, gamma, a, n, m, Q)
        scale[g] = max(abs(lo), abs(hi))
        if m == 1:
            lower[g] = upper[g] = _one_row_game(Q, n, g, a, x, y, out_basis)  # exact bounds
            ok[g] = True
            warm_hits += 1
            closes = True
        else:
            _scaled(Q, n, m, lo, hi, S)
            warm = _start_basis(S, n, m, basis, g, has_basis, bv, M, Binv, xB)
            _mark(bv, m, inb, True)
            done, count = _simplex(S, n, m, bv, inb, max_pivots, M, Binv, xB, u, d, col, dirn)
            total += count
            good = True
            if not done:  # strategies from the final basis all the same
                good = _factor(S, n, bv, m, M, Binv, xB)
                if good:
                    _multipliers(Binv, bv, n, m, u)
            if good and _read_strategies(u, xB, bv, n, m, x, g, y, a):
                ok[g] = done
            else:  # still probability vectors, flagged for the caller's fallback
                ok[g] = False
                for i in range(m):
                    x[g, i] = 1.0 / m
                y[a] = 1.0
            _encode_basis(bv, n, m, out_basis, g)
            _mark(bv, m, inb, False)
            if warm and count == 0 and ok[g]:
                warm_hits += 1
            lower[g], upper[g] = _game_bounds(Q, 0, n, x, g, y, a, vals, offs, rows, lane, stk,
                                              acc)
            closes = ok[g] and (upper[g] - lower[g]) / max(1.0, scale[g]) <= 1e-10
        if gs_row >= 0 and closes:  # one call site of each inlined helper (compile time)
            _gs_write(V, gs_row, gs_pos + g, gs_upper, gs_n, g, x, y, a, n, lower, upper,
                      bound)
    return total, warm_hits


#: The unit roundoff and the smallest subnormal (``adgt.certify.UNIT_ROUNDOFF``, ``_TINY``).
UNIT_ROUNDOFF = 2.0**-53
TINY = 2.0**-1074


@njit(cache=True, nogil=True, inline="always")
def gs_bound(v, n, up):  # pragma: no cover - compiled
    """``adgt.certify.round_up(v, n)`` when ``up``, else ``round_down(v, n)``, bit for bit."""
    if up:
        return np.nextafter(v * (1.0 + (2 * n + 2) * UNIT_ROUNDOFF) + (n + 1) * TINY, np.inf)
    return max(np.nextafter(v * (1.0 - (2 * n + 2) * UNIT_ROUNDOFF) - (n + 1) * TINY, -np.inf),
               0.0)


@njit(cache=True, nogil=True, inline="always")
def _gs_write(V, row, p, up, nq, g, x, y, a, n, lower, upper, bound
              ):  # pragma: no cover - compiled
    """The certified bound of game g (``adgt.shapley._step``'s rounding: the certificate sum
    over the strategy's total, with 4 (nq + 2 s + 6) roundings for s red rows, resp. blue's
    support) into ``bound[g]``, and into ``V[row, p]`` where it improves on it."""
    t = 0.0
    if up:
        s = 0
        for j in range(n):
            t += y[a + j]
            if y[a + j] > 0.0:
                s += 1
        v = upper[g]
    else:
        s = x.shape[1]
        for i in range(s):
            t += x[g, i]
        v = lower[g]
    b = gs_bound(v / t, 4 * (nq + 2 * s + 6), up)  # one call site: one inlined copy
    bound[g] = b
    if b <= V[row, p] if up else b >= V[row, p]:
        V[row, p] = b


@njit(cache=True, nogil=True)
def _two_sum(a, b):  # pragma: no cover - compiled
    """Knuth's TwoSum: ``s + e == a + b`` exactly, with ``s = fl(a + b)``."""
    s = a + b
    bb = s - a
    return s, (a - (s - bb)) + (b - bb)


@njit(cache=True, nogil=True)
def _two_prod(a, b):  # pragma: no cover - compiled
    """Dekker's TwoProduct (Veltkamp splitting, no FMA): ``p + e == a * b`` exactly."""
    p = a * b
    c = 134217729.0 * a  # 2**27 + 1
    ah = c - (c - a)
    al = a - ah
    c = 134217729.0 * b
    bh = c - (c - b)
    bl = b - bh
    return p, ((ah * bh - p) + ah * bl + al * bh) + al * bl


@njit(cache=True, nogil=True)
def _lu(A, k, perm):  # pragma: no cover - compiled
    """In-place LU with partial pivoting of ``A[:k, :k]`` (``P A = L U``); False if singular."""
    for c in range(k):
        perm[c] = c
    for c in range(k):
        p, best = _pivot_row(A, c, k)
        if not best > 0.0:  # also catches nan
            return False
        if p != c:
            _swap_rows(A, c, p, k)
            t = perm[c]
            perm[c] = perm[p]
            perm[p] = t
        for i in range(c + 1, k):
            f = A[i, c] / A[c, c]
            A[i, c] = f
            for j in range(c + 1, k):
                A[i, j] -= f * A[c, j]
    return True


@njit(cache=True, nogil=True)
def _lu_solve(LU, perm, k, b, z):  # pragma: no cover - compiled
    """``z = A^{-1} b`` from the factors of :func:`_lu`."""
    for i in range(k):
        s = b[perm[i]]
        for j in range(i):
            s -= LU[i, j] * z[j]
        z[i] = s
    for i in range(k - 1, -1, -1):
        s = z[i]
        for j in range(i + 1, k):
            s -= LU[i, j] * z[j]
        z[i] = s / LU[i, i]


@njit(cache=True, nogil=True)
def _refined_solve(K, k, b, LU, perm, z, res, dz):  # pragma: no cover - compiled
    """Solve ``K z = b`` to working accuracy: LU, then iterative refinement with residuals
    ``b - K z`` summed in double-double (TwoSum / TwoProduct), which converges to the
    correctly rounded solution whenever ``cond(K) * 2^-53 < 1`` (Higham, *Accuracy and
    Stability of Numerical Algorithms*, section 12.1). False if ``K`` is singular."""
    for i in range(k):
        for j in range(k):
            LU[i, j] = K[i, j]
    if not _lu(LU, k, perm):
        return False
    _lu_solve(LU, perm, k, b, z)
    for _ in range(REFINE_STEPS):
        for i in range(k):
            s = b[i]
            e = 0.0
            for j in range(k):
                p, ep = _two_prod(K[i, j], z[j])
                s, es = _two_sum(s, -p)
                e += es - ep
            res[i] = s + e
        _lu_solve(LU, perm, k, res, dz)
        big = 0.0
        step = 0.0
        for i in range(k):
            z[i] += dz[i]
            big = max(big, abs(z[i]))
            step = max(step, abs(dz[i]))
        if not step > 1e-17 * big:  # converged (or nan, which the caller rejects)
            break
    return True


@njit(cache=True, nogil=True)
def _basis_system(Q, a, n, m, bv, K, KT):  # pragma: no cover - compiled
    r"""The basis matrix of blue's LP in the payoffs of the game at column ``a``, and its transpose.

    Blue's LP: :math:`\min v` s.t. :math:`Q y + s - v \mathbf 1 = 0`, :math:`\mathbf 1^T y = 1`,
    :math:`y, s \ge 0`. Basic variable r is ``bv[r]`` (columns ``0..n-1``, slacks ``n..n+m-1``),
    v is always basic (last), so :math:`K = \begin{pmatrix} B & -\mathbf 1 \\ c^T & 0
    \end{pmatrix}` with B the basic columns of ``[Q_g | I]`` and c = 1 on blue columns.
    """
    for r in range(m):
        _variable_column(Q, a, bv[r], n, m, m + 1, K, r)
    for i in range(m):
        K[i, m] = -1.0
    K[m, m] = 0.0
    for i in range(m + 1):
        for j in range(m + 1):
            KT[i, j] = K[j, i]


@_inline
def _basic_values(Q, a, n, m, bv, K, KT, b, LU, perm, z, res, dz):  # pragma: no cover - compiled
    """Blue's weights, slacks and value of the basis bv, ``K z = e_{m+1}`` (:func:`_refined_solve`),
    with K and KT rebuilt for it (:func:`_basis_system`); b is a work vector. False if K is
    singular."""
    _basis_system(Q, a, n, m, bv, K, KT)
    for i in range(m + 1):
        b[i] = 0.0
    b[m] = 1.0
    return _refined_solve(K, m + 1, b, LU, perm, z, res, dz)


@njit(cache=True, nogil=True)
def _pure_start(Q, a, n, m, bv):  # pragma: no cover - compiled
    """A feasible basis of blue's LP: her best pure column jb (the first minimising
    ``max_i Q_ij``), basic in the first row ib attaining that maximum, slacks elsewhere."""
    jb = 0
    wb = np.inf
    for j in range(n):
        w = Q[0, a + j]
        for i in range(1, m):
            w = max(w, Q[i, a + j])
        if w < wb:
            wb = w
            jb = j
    ib = 0
    for i in range(1, m):
        if Q[i, a + jb] > Q[ib, a + jb]:
            ib = i
    for r in range(m):
        bv[r] = n + r
    bv[ib] = jb


@_inline
def _row_combination(Q, a, n, m, w, out):  # pragma: no cover - compiled
    """``out_j = w_m + sum_i w_i Q[i, a + j]`` for the game's n columns (row by row)."""
    for j in range(n):
        out[j] = w[m]
    for i in range(m):
        wi = w[i]
        for j in range(n):
            out[j] += wi * Q[i, a + j]


@_inline
def _refine_price(d, t, inb, n, m, sc, bland):  # pragma: no cover - compiled
    """Entering variable of :func:`refine_block` and the most negative reduced cost.

    Reduced costs: ``d_j / sc`` for the columns, ``t_i`` (red's weight) for the slacks;
    Dantzig's rule takes the most negative below ``-EPS_OPT``, Bland's the first one; basic
    variables are skipped. Returns ``(q, dmin)``, q = -1 where none qualifies.
    """
    best = -EPS_OPT
    dmin = 0.0
    q = -1
    for j in range(n):
        if inb[j]:
            continue
        dj = d[j] / sc
        dmin = min(dmin, dj)
        if dj < best and not (bland and q >= 0):
            best = dj
            q = j
    for i in range(m):
        if inb[n + i]:
            continue
        dmin = min(dmin, t[i])
        if t[i] < best and not (bland and q >= 0):
            best = t[i]
            q = n + i
    return q, dmin


@_inline
def _worst_basic(z, bv, n, m, sc):  # pragma: no cover - compiled
    """The row of the most negative basic value (weights; slacks over sc), -1 if none, and
    the sum of the negative parts."""
    p = -1
    worst = 0.0
    infeas = 0.0
    for r in range(m):
        zr = z[r] if bv[r] < n else z[r] / sc
        if zr < worst:
            worst = zr
            p = r
        infeas -= min(zr, 0.0)
    return p, infeas


@_inline
def _dual_ratio_test(Q, a, n, m, p, inb, d, t, KT, LU, perm, b, dirn, res, dz, alpha
                     ):  # pragma: no cover - compiled
    """Entering variable of the dual pivot on row p: row p of ``K^{-1}`` (into dirn) gives
    the pivot row alpha; among the non-basic variables with ``alpha_j < -EPS_TIE max(-alpha)``
    the first to bring its reduced cost (d, t; clipped at 0) to zero, ties to the most
    negative alpha. -1 where none can (infeasible, impossible) or K is singular."""
    k = m + 1
    for i in range(k):
        b[i] = 0.0
    b[p] = 1.0
    if not _refined_solve(KT, k, b, LU, perm, dirn, res, dz):
        return -1
    _row_combination(Q, a, n, m, dirn, alpha)
    amax = 0.0
    for j in range(n):
        if not inb[j]:
            amax = max(amax, -alpha[j])
    for i in range(m):
        if not inb[n + i]:
            amax = max(amax, -dirn[i])
    rmin = np.inf
    q = -1
    for j in range(n + m):
        if inb[j]:
            continue
        aj = alpha[j] if j < n else dirn[j - n]
        if aj < -EPS_TIE * amax:
            dj = max(d[j] if j < n else t[j - n], 0.0) / -aj
            if dj < rmin or (dj == rmin and aj < (alpha[q] if q < n else dirn[q - n])):
                rmin = dj
                q = j
    return q


@_inline
def _refine_start(Q, a, n, m, basis, g, sc, bv, K, KT, b, LU, perm, z, res, dz
                  ):  # pragma: no cover - compiled
    """Start basis of :func:`refine_block` into bv, with its basic values z: ``basis[g]``
    where regular and primal feasible (basic values >= ``-EPS_FEAS``, slacks in the units
    of Q), else :func:`_pure_start`. Returns ``(given, solved)``: whether the given basis was
    taken, and False for solved where K is singular."""
    given = _decode_basis(basis, g, n, m, bv)
    if given:
        given = _basic_values(Q, a, n, m, bv, K, KT, b, LU, perm, z, res, dz)
        for r in range(m):  # weights, or slacks in the units of Q
            if not z[r] >= -EPS_FEAS * (1.0 if bv[r] < n else sc):
                given = False
    if given:
        return True, True
    _pure_start(Q, a, n, m, bv)
    return False, _basic_values(Q, a, n, m, bv, K, KT, b, LU, perm, z, res, dz)


@_inline
def _refine_simplex(Q, a, n, m, sc, start, bv, inb, max_pivots, K, KT, LU, perm, b, z, t,
                    col, dirn, res, dz, d, alpha):  # pragma: no cover - compiled
    """The pivots of :func:`refine_block` on one game from the basis bv (z its basic values;
    ``start``: it is the given one). Returns ``(optimal, pivots)``; on optimality z and t
    hold blue's and red's solutions of the final basis."""
    k = m + 1
    bland = False
    count = 0
    while True:
        for i in range(k):
            b[i] = 0.0
        b[m] = -1.0
        if not _refined_solve(KT, k, b, LU, perm, t, res, dz):
            return False, count
        _row_combination(Q, a, n, m, t, d)
        q, dmin = _refine_price(d, t, inb, n, m, sc, bland)
        p, infeas = _worst_basic(z, bv, n, m, sc)
        if infeas - dmin <= EPS_GOOD:  # what is left costs the certificate less than
            return True, count         # EPS_GOOD (relative): done
        if q >= 0 and -dmin < infeas:  # repair the larger defect first
            q = -1
        if start and q >= 0:  # pivot only from a basis with no negative basic value
            start = False
            for r in range(m):
                start |= z[r] < 0.0
            if start:
                start = False
                _mark(bv, m, inb, False)
                _pure_start(Q, a, n, m, bv)
                _mark(bv, m, inb, True)
                if not _basic_values(Q, a, n, m, bv, K, KT, b, LU, perm, z, res, dz):
                    return False, count
                continue
        start = False
        if count >= max_pivots:
            return False, count
        if q >= 0:  # primal pivot: q enters, the first basic value to reach 0 leaves
            _variable_column(Q, a, q, n, m, k, col.reshape((k, 1)), 0)
            if not _refined_solve(K, k, col, LU, perm, dirn, res, dz):
                return False, count
            p, rmin = _ratio_test(z, dirn, bv, m, bland, 0.0)
            if p < 0:  # unbounded: impossible (v >= min Q)
                return False, count
            bland = rmin <= 1e-14
        else:  # dual pivot: negative basic p leaves, the first reduced cost to reach 0 enters
            q = _dual_ratio_test(Q, a, n, m, p, inb, d, t, KT, LU, perm, b, dirn, res, dz,
                                 alpha)
            if q < 0:
                return False, count
            bland = False
        _exchange(bv, inb, p, q)
        count += 1
        if not _basic_values(Q, a, n, m, bv, K, KT, b, LU, perm, z, res, dz):
            return False, count


@njit(cache=True, nogil=True)
def refine_block(Q, ptr, games, basis, max_pivots, x, y, fixed):  # pragma: no cover - compiled
    r"""Re-solve the listed games in their own payoffs ``Q``, from their bases, to working accuracy.

    :func:`solve_block` pivots on the scaled payoffs and reads x and y off its basis inverse.
    On a nearly singular optimal basis (rows or columns that agree up to ~1e-9, as the discount
    1 - 1e-9 produces) the round-off of the scaling, amplified by the condition number, leaves
    certificate gaps of ~1e-8, and reduced costs of that accuracy can stall the pivoting. This
    is a second simplex for such games, on blue's LP in the original payoffs
    (:func:`_basis_system`): every basis solve, blue's weights and value
    :math:`K (w, v) = e_{m+1}`, red's strategy :math:`K^T (x, -v) = -e_{m+1}` and the pivot
    column, is done by :func:`_refined_solve` (iterative refinement with double-double
    residuals against the exact payoffs), so x, y and the reduced costs
    :math:`x^T Q_j - v` (columns) and :math:`x_i` (slacks) are correct to working accuracy as
    long as ``cond(K) < 2^53``.

    It starts from ``basis[g]`` (local encoding of :func:`solve_block`) where that is regular
    and primal feasible (basic values >= ``-EPS_FEAS``): a final basis of the scaled simplex
    usually is, and is then usually optimal already. Otherwise, and also where that basis is
    not optimal and has a negative basic value (which a degenerate pivot on a small element
    would divide by), it starts from :func:`_pure_start` (:func:`_refine_start`).

    Pivoting (:func:`_refine_simplex`). A primal pivot while a reduced cost is below
    ``-EPS_OPT``: Dantzig's rule (reduced costs of columns over ``max(1, max |Q_g|)``, of
    slacks x_i), Bland's rule on a run of degenerate pivots; ratio-test ties go to the largest
    pivot element (Bland: the smallest variable), which keeps ``det K`` (it changes by the
    pivot element) as far from 0 as the ties allow (:func:`_ratio_test`, shared with the
    scaled simplex). The ratio test skips pivot elements below ``EPS_PIV``, so a basic value
    can end slightly negative; where that is the larger defect, a dual pivot (the most
    negative basic value leaves, :func:`_dual_ratio_test` picks the column) repairs it. It
    stops when the negative reduced costs and basic values together cost the certificate
    less than ``EPS_GOOD`` (relative), or at ``max_pivots``.

    ``games`` int64 (k,): the games to redo; ``basis`` int64 (G, m); ``max_pivots`` per game.
    Where the method ends optimal, ``x[g]``, ``y`` over the game's columns (clipped to >= 0,
    normalised) and ``basis[g]`` are rewritten and ``fixed[g]`` (bool (G,)) is set. Nothing
    here is trusted: the caller's certificate (:func:`bounds`) decides.

    Returns the number of pivots.
    """
    m = Q.shape[0]
    k = m + 1
    nmax = 1
    for gi in range(games.size):
        g = games[gi]
        nmax = max(nmax, ptr[g + 1] - ptr[g])
    K = np.empty((k, k))
    KT = np.empty((k, k))
    LU = np.empty((k, k))
    perm = np.empty(k, dtype=np.int64)
    b = np.zeros(k)
    z = np.empty(k)
    t = np.empty(k)
    col = np.empty(k)
    dirn = np.empty(k)
    res = np.empty(k)
    dz = np.empty(k)
    d = np.empty(nmax)
    alpha = np.empty(nmax)
    inb = np.zeros(nmax + m, dtype=np.bool_)
    bv = np.empty(m, dtype=np.int64)
    total = 0
    for gi in range(games.size):
        g = games[gi]
        a = ptr[g]
        n = ptr[g + 1] - a
        sc = 1.0
        for i in range(m):
            for j in range(n):
                sc = max(sc, abs(Q[i, a + j]))
        start, solved = _refine_start(Q, a, n, m, basis, g, sc, bv, K, KT, b, LU, perm, z, res,
                                      dz)
        if not solved:
            continue  # cannot happen: det K = -1
        _mark(bv, m, inb, True)
        optimal, count = _refine_simplex(Q, a, n, m, sc, start, bv, inb, max_pivots, K, KT, LU,
                                         perm, b, z, t, col, dirn, res, dz, d, alpha)
        total += count
        if optimal and _read_strategies(t, z, bv, n, m, x, g, y, a):
            _encode_basis(bv, n, m, basis, g)
            fixed[g] = True
        _mark(bv, m, inb, False)
    return total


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


@njit(cache=True, nogil=True, inline="always")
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


@njit(cache=True, nogil=True, inline="always")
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
    sp = 1  # n <= 128: the loop's first pass is the leaf (one inlined copy of it)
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


@njit(cache=True, nogil=True, inline="always")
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
    ``adgt.shapley._step``), in the order of NumPy's formulas (written out in
    ``tests/test_matrix_games_kernels.py``, which compares them bit for bit):
    :math:`x^TQ` row by row, :math:`Qy` as ``np.add.reduceat`` sums (the first product, plus
    the pairwise sum of the others). Only the non-zero entries of x and y are multiplied: a
    zero product adds nothing to a sum (:func:`_pairwise_sparse`), so the doubles are the
    same (for finite Q).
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


@njit(cache=True, nogil=True)
def segment_argmin(cost, V, nxt, scale, ptr, factored, out):  # pragma: no cover - compiled
    """Global index of the minimum of each CSR segment into ``out`` (G,).

    ``factored``: the values are ``cost[j] + scale * V[nxt[j]]`` (rounded in that order) and
    ties go to the smallest ``V[nxt[j]]``, then to the first; else the values are ``cost``
    and ties go to the first. Every segment must be non-empty.
    """
    for g in range(ptr.size - 1):
        a = ptr[g]
        best = a
        if factored:
            bt = V[nxt[a]]
            bv = cost[a] + scale * bt
        else:
            bt = 0.0
            bv = cost[a]
        for j in range(a + 1, ptr[g + 1]):
            if factored:
                t = V[nxt[j]]
                v = cost[j] + scale * t
            else:
                t = 0.0
                v = cost[j]
            if v < bv or (v == bv and t < bt):
                best = j
                bv = v
                bt = t
        out[g] = best
