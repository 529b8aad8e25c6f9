"""Compiled loops of the block policy iteration of :mod:`adgt.best_response` (numba).

Compiled on first use and cached on disk (``cache=True``). The choices of an MDP are in CSR
form (``indptr``, ``indices``, ``data``: the transition probabilities of choice c to the
block's states), the choices of state s are ``cptr[s]:cptr[s + 1]``. The floating-point
operations and their order are those of the numpy/scipy expressions
``r + gamma * (Tc @ J)``, the segment reductions and the COO assembly of ``I - gamma T``
(``tests/legacy_best_response.py`` checks it to the bit). :func:`scc_solve` solves the linear
systems of policy iteration by strongly connected components: a backward-stable direct
solve, which rounds differently from SuperLU.
"""

from __future__ import annotations

import numpy as np

from ._jit import njit_for

njit = njit_for(__name__)  # numba's, or the identity in the Python copy (adgt._jit)

__all__ = ["blue_block", "improve", "system", "scc_solve", "functional_solve",
           "functional_iteration", "red_block", "blue_iteration"]


@njit(cache=True, nogil=True)
def blue_block(act_ptr, act_next, act_cost, x, Jprev, k, gamma, below):  # pragma: no cover
    """Blue's MDP on one block against red's probabilities ``x`` (P, K) there.

    Returns ``(r, indptr, indices, data)``: the reward of each joint action (its cost, plus
    ``gamma * x[p, k'] * Jprev[k', next]`` for every switch k' != k with positive
    probability when ``below``, in the order of k'), and the CSR rows of the stay (at most
    one entry: ``x[p, k]`` to the next position when positive).
    """
    P, K = x.shape
    n = act_next.size
    r = np.empty(n)
    indptr = np.empty(n + 1, dtype=np.int64)
    indices = np.empty(n, dtype=np.int64)
    data = np.empty(n)
    nnz = 0
    indptr[0] = 0
    for p in range(P):
        stay = x[p, k]
        for c in range(act_ptr[p], act_ptr[p + 1]):
            j = act_next[c]
            rc = act_cost[c, k]
            if below:
                for kp in range(K):
                    w = x[p, kp]
                    if kp != k and w > 0:
                        rc += gamma * w * Jprev[kp, j]
            r[c] = rc
            if stay > 0:
                indices[nnz] = j
                data[nnz] = stay
                nnz += 1
            indptr[c + 1] = nnz
    return r, indptr, indices[:nnz], data[:nnz]


@njit(cache=True, nogil=True)
def improve(indptr, indices, data, r, cptr, J, gamma, free, policy, maximise,
            tol):  # pragma: no cover
    """One improvement step of policy iteration, in place on ``policy``.

    For every state of ``free``: the Q values ``r[c] + gamma * sum_j T_cj J_j`` of its
    choices, the best one (max or min; NaN propagates) and the first choice attaining it;
    the choice replaces the current one only if it improves its Q value by more than
    ``tol * max(|Q_cur|, 1e-300)``. Returns ``(changed, residual)``: the number of states
    that switched and :math:`\\max_{free} |best - J|`.
    """
    sign = 1.0 if maximise else -1.0
    changed = 0
    res = 0.0
    for s in range(cptr.size - 1):
        if not free[s]:
            continue
        best = 0.0
        arg = -1
        cur = 0.0
        pc = policy[s]
        for c in range(cptr[s], cptr[s + 1]):
            acc = 0.0
            for jj in range(indptr[c], indptr[c + 1]):
                acc += data[jj] * J[indices[jj]]
            q = r[c] + gamma * acc
            if c == pc:
                cur = q
            if c == cptr[s]:
                best = q
                arg = c
            elif best == best:  # not NaN
                if q != q:
                    best = q
                    arg = -1
                elif (q > best) if maximise else (q < best):
                    best = q
                    arg = c
        if pc < cptr[s] or pc >= cptr[s + 1]:  # a choice of another state (none in practice)
            acc = 0.0
            for jj in range(indptr[pc], indptr[pc + 1]):
                acc += data[jj] * J[indices[jj]]
            cur = r[pc] + gamma * acc
        d = abs(best - J[s])
        if res == res and not d <= res:  # the largest; NaN propagates
            res = d
        if arg >= 0 and sign * (best - cur) > tol * max(abs(cur), 1e-300):
            policy[s] = arg
            changed += 1
    return changed, res


@njit(cache=True, nogil=True)
def system(indptr, indices, data, policy, free, gamma):  # pragma: no cover
    """CSR arrays of ``I - gamma T_policy`` on the rows ``free``, identity rows elsewhere.

    Row s holds the entries of choice ``policy[s]`` (``-gamma * T`` on ``free``, ``-0.0``
    elsewhere: the structure does not depend on ``free``) with the diagonal 1 merged in, by
    increasing column (the canonical CSR that scipy's COO assembly gives).
    """
    n = policy.size
    nnz = 0
    for s in range(n):
        c = policy[s]
        nnz += indptr[c + 1] - indptr[c] + 1
    Aptr = np.empty(n + 1, dtype=np.int32)
    Aind = np.empty(nnz, dtype=np.int32)
    Adat = np.empty(nnz)
    Aptr[0] = 0
    t = 0
    for s in range(n):
        c = policy[s]
        f = 1.0 if free[s] else 0.0
        diag = False
        for jj in range(indptr[c], indptr[c + 1]):
            j = indices[jj]
            v = -gamma * data[jj] * f
            if not diag and j >= s:
                if j == s:
                    Aind[t] = s
                    Adat[t] = v + 1.0
                    t += 1
                    diag = True
                    continue
                Aind[t] = s
                Adat[t] = 1.0
                t += 1
                diag = True
            Aind[t] = j
            Adat[t] = v
            t += 1
        if not diag:
            Aind[t] = s
            Adat[t] = 1.0
            t += 1
        Aptr[s + 1] = t
    return Aptr, Aind[:t], Adat[:t]


@njit(cache=True, nogil=True)
def scc_solve(indptr, indices, data, b, limit):  # pragma: no cover
    """Solve the square CSR system ``A x = b`` by its strongly connected components.

    The graph has an edge s -> j for every nonzero ``A[s, j]``, j != s (explicit zeros, such
    as the ``-0.0`` of :func:`system`'s identity rows, are skipped: the same system).
    Iterative Tarjan (no recursion: numba's disk cache does not support it) gives the
    components with every component after those it depends on; each is then solved given
    the values already known: one state by a division, m <= ``limit`` states by dense
    Gaussian elimination with partial pivoting of its m x m block (backward stable, as the
    sparse LU it replaces). Returns ``(x, status)``: 0 solved; 1 a component has more than
    ``limit`` states (nothing solved: the caller falls back to a sparse LU of the whole
    system); 2 an exactly zero pivot (singular). Non-finite values are left to the caller.
    """
    n = indptr.size - 1
    x = np.zeros(n)
    index = np.empty(n, dtype=np.int64)  # Tarjan's numbering, -1: not visited
    low = np.empty(n, dtype=np.int64)  # (after the search: a state's place in its component)
    comp = np.empty(n, dtype=np.int64)  # -1 while visited and on Tarjan's stack
    for i in range(n):
        index[i] = -1
        comp[i] = -1
    stack = np.empty(n, dtype=np.int64)  # Tarjan's stack
    path = np.empty(n, dtype=np.int64)  # the depth-first path
    edge = np.empty(n, dtype=np.int64)  # a visited state's next entry to look at
    order = np.empty(n, dtype=np.int64)  # the states, component after component
    cstart = np.empty(n + 1, dtype=np.int64)
    counter = 0
    top = 0
    nout = 0
    ncomp = 0
    big = 1
    for root in range(n):
        if index[root] >= 0:
            continue
        depth = 0
        path[0] = root
        while depth >= 0:
            v = path[depth]
            if index[v] < 0:  # first visit
                index[v] = counter
                low[v] = counter
                counter += 1
                edge[v] = indptr[v]
                stack[top] = v
                top += 1
            e = edge[v]
            if e < indptr[v + 1]:  # one entry of row v
                edge[v] = e + 1
                w = indices[e]
                if w != v and data[e] != 0.0:
                    if index[w] < 0:
                        depth += 1
                        path[depth] = w
                    elif comp[w] < 0 and index[w] < low[v]:  # (on the stack)
                        low[v] = index[w]
                continue
            depth -= 1  # v done
            if low[v] == index[v]:  # v roots a component: pop it
                cstart[ncomp] = nout
                while True:
                    top -= 1
                    w = stack[top]
                    comp[w] = ncomp
                    low[w] = nout - cstart[ncomp]  # (now: the place in the component)
                    order[nout] = w
                    nout += 1
                    if w == v:
                        break
                if nout - cstart[ncomp] > limit:
                    return x, 1
                big = max(big, nout - cstart[ncomp])
                ncomp += 1
            elif low[v] < low[path[depth]]:  # (a root has low == index: depth >= 0 here)
                low[path[depth]] = low[v]
    cstart[ncomp] = n
    D = np.empty(big * big)  # a component's block, row-major
    y = np.empty(big)
    for c in range(ncomp):  # in the order Tarjan closed them: dependencies first
        lo = cstart[c]
        m = cstart[c + 1] - lo
        for k in range(m * m):
            D[k] = 0.0
        for k in range(m):
            i = order[lo + k]
            acc = b[i]
            for e in range(indptr[i], indptr[i + 1]):
                j = indices[e]
                if comp[j] == c:
                    D[k * m + low[j]] += data[e]
                elif data[e] != 0.0:
                    acc -= data[e] * x[j]
            y[k] = acc
        for p in range(m):  # Gaussian elimination with partial pivoting
            piv = p
            for r in range(p + 1, m):
                if abs(D[r * m + p]) > abs(D[piv * m + p]):
                    piv = r
            if D[piv * m + p] == 0.0:
                return x, 2
            if piv != p:
                for q in range(p, m):
                    t = D[p * m + q]
                    D[p * m + q] = D[piv * m + q]
                    D[piv * m + q] = t
                t = y[p]
                y[p] = y[piv]
                y[piv] = t
            for r in range(p + 1, m):
                f = D[r * m + p] / D[p * m + p]
                if f != 0.0:
                    for q in range(p + 1, m):
                        D[r * m + q] -= f * D[p * m + q]
                    y[r] -= f * y[p]
        for p in range(m - 1, -1, -1):
            acc = y[p]
            for q in range(p + 1, m):
                acc -= D[p * m + q] * y[q]
            y[p] = acc / D[p * m + p]
            x[order[lo + p]] = y[p]
    return x, 0


@njit(cache=True, nogil=True, inline="always")
def _functional_walk(succ, prob, rew, free, J, gamma):  # pragma: no cover
    """Solve ``J(s) = rew[s] + gamma prob[s] J(succ[s])`` on ``free`` (J holds the others), in
    place; ``succ[s] < 0``: no successor, ``J(s) = rew[s]``. The graph is functional.

    Each path of the graph is followed to a state already solved (or off ``free``, or without
    a successor) and solved back from there; a cycle ``c_0 -> ... -> c_{L-1} -> c_0`` gives
    ``J(c_0) = sum_i (prod_{j<i} gamma T_j) r_i / (1 - prod_j gamma T_j)``. Returns False when
    some ``1 - prod`` is not positive (a singular system).
    """
    n = succ.size
    state = np.zeros(n, dtype=np.int8)  # 0 new, 1 on the current path, 2 solved
    path = np.empty(n, dtype=np.int64)
    for s in range(n):
        if not free[s]:
            state[s] = 2
    for s0 in range(n):
        if state[s0] == 2:
            continue
        L = 0
        s = s0
        cyc = -1
        while True:  # walk until a solved state, the end of the path, or a cycle
            state[s] = 1
            path[L] = s
            L += 1
            t = succ[s]
            if t < 0:
                break
            if state[t] == 2:
                break
            if state[t] == 1:
                cyc = t
                break
            s = t
        end = L
        if cyc >= 0:
            i0 = 0
            while path[i0] != cyc:
                i0 += 1
            num = 0.0
            prod = 1.0
            for i in range(i0, L):
                u = path[i]
                num += prod * rew[u]
                prod *= gamma * prob[u]
            den = 1.0 - prod
            if not den > 0.0:
                return False
            J[cyc] = num / den
            state[cyc] = 2
            for i in range(L - 1, i0, -1):  # back along the cycle: successors solved
                u = path[i]
                J[u] = rew[u] + (gamma * prob[u]) * J[succ[u]]
                state[u] = 2
            end = i0
        for i in range(end - 1, -1, -1):
            u = path[i]
            if succ[u] < 0:
                J[u] = rew[u]
            else:
                J[u] = rew[u] + (gamma * prob[u]) * J[succ[u]]
            state[u] = 2
    return True


@njit(cache=True, nogil=True)
def functional_solve(indptr, indices, data, r, policy, free, J, gamma):  # pragma: no cover
    """Solve ``J = r_pi + gamma T_pi J`` on ``free`` (J holds the others), in place, when each
    choice has at most one successor in the block: the policy's graph is functional
    (:func:`_functional_walk`). Returns False for a singular system."""
    n = policy.size
    succ = np.empty(n, dtype=np.int64)
    prob = np.empty(n)
    rew = np.empty(n)
    for s in range(n):
        c = policy[s]
        rew[s] = r[c]
        if indptr[c + 1] == indptr[c]:
            succ[s] = -1
            prob[s] = 0.0
        else:
            succ[s] = indices[indptr[c]]
            prob[s] = data[indptr[c]]
    return _functional_walk(succ, prob, rew, free, J, gamma)


@njit(cache=True, nogil=True)
def functional_iteration(indptr, indices, data, r, cptr, J, gamma, free, policy, maximise,
                         tol, max_iter):  # pragma: no cover
    """Policy iteration with :func:`functional_solve` evaluations and :func:`improve` steps,
    in place on ``J`` and ``policy``. Returns ``(steps, status, residual)``: status 0 when
    converged, 1 when ``max_iter`` stopped it, 2 for a singular evaluation, 3 for a
    non-finite value."""
    it = 0
    res = 0.0
    while it < max_iter:
        it += 1
        if not functional_solve(indptr, indices, data, r, policy, free, J, gamma):
            return it, 2, res
        for s in range(free.size):
            if free[s] and not np.isfinite(J[s]):
                return it, 3, res
        changed, res = improve(indptr, indices, data, r, cptr, J, gamma, free, policy,
                               maximise, tol)
        if changed == 0:
            return it, 0, res
    return it, 1, res


@njit(cache=True, nogil=True)
def red_block(seg, nxt_e, y_e, c_e, moves, k, Jprev, gamma, P):  # pragma: no cover
    """Red's MDP on one block against blue's entries (``seg``: their CSR pointer over the P
    positions, from 0; ``nxt_e``, ``y_e``, ``c_e``: next position, probability, cost).

    Returns ``(indptr, indices, data, r)``: the canonical CSR rows (by increasing column, no
    duplicates) and rewards of ``best_response._red_block``. A position's stage cost and
    continuation are sums of its entries in entry order from 0.0 (as ``np.bincount``); entries
    of a position with the same next position make one entry of the stay move's row, their
    probabilities summed in entry order.
    """
    m = moves.size
    n = P * m
    ne = nxt_e.size
    c = np.zeros(P)
    for p in range(P):
        for e in range(seg[p], seg[p + 1]):
            c[p] += y_e[e] * c_e[e]
    nnz = 2
    for i in range(m):
        nnz += ne if moves[i] == k else P
    indptr = np.empty(n + 3, dtype=np.int64)
    indices = np.empty(nnz, dtype=np.int64)
    data = np.empty(nnz)
    r = np.empty(n + 2)
    order = np.empty(ne, dtype=np.int64)
    for p in range(P):  # each position's entries by increasing next position (insertion sort)
        lo, hi = seg[p], seg[p + 1]
        for e in range(lo, hi):
            order[e] = e
            t = e
            while t > lo and nxt_e[order[t - 1]] > nxt_e[e]:
                order[t] = order[t - 1]
                t -= 1
            order[t] = e
    t = 0
    indptr[0] = 0
    for p in range(P):
        for i in range(m):
            kp = moves[i]
            ch = p * m + i
            if kp == k:
                for e in range(seg[p], seg[p + 1]):
                    j = nxt_e[order[e]]
                    if e > seg[p] and j == indices[t - 1]:  # a repeated next position
                        data[t - 1] += y_e[order[e]]
                    else:
                        indices[t] = j
                        data[t] = y_e[order[e]]
                        t += 1
                r[ch] = c[p]
            else:
                cont = 0.0
                bad = False
                for e in range(seg[p], seg[p + 1]):
                    v = Jprev[kp, nxt_e[e]]
                    if not np.isfinite(v) and y_e[e] > 0:
                        bad = True
                        cont += 0.0
                    else:
                        cont += y_e[e] * v
                indices[t] = P + 1 if bad else P
                data[t] = 1.0
                t += 1
                r[ch] = np.inf if bad else c[p] + gamma * cont
            indptr[ch + 1] = t
    for i in range(2):
        indices[t] = P + i
        data[t] = 1.0
        t += 1
        indptr[n + i + 1] = t
        r[n + i] = 0.0
    return indptr, indices[:t], data[:t], r


@njit(cache=True, nogil=True)
def _blue_solve(act_next, rw, stay, policy, free, J, gamma):  # pragma: no cover
    """:func:`functional_solve` on blue's block MDP without its CSR arrays: the choice
    ``policy[s]`` of state s has the one successor ``act_next[policy[s]]`` with probability
    ``stay[s]`` when ``stay[s] > 0`` (red stays), none otherwise (the same operations);
    ``rw``: the rewards' data (:func:`_reward`)."""
    n = policy.size
    succ = np.empty(n, dtype=np.int64)
    rew = np.empty(n)
    for s in range(n):
        c = policy[s]
        rew[s] = _reward(c, s, act_next, rw)
        succ[s] = act_next[c] if stay[s] > 0 else -1
    return _functional_walk(succ, stay, rew, free, J, gamma)


@njit(cache=True, nogil=True, no_cpython_wrapper=True, inline="always")
def _reward(c, p, act_next, rw):  # pragma: no cover
    """Blue's reward of action c at position p: its stage cost plus red's switches' known
    values, ``act_cost[c, k] + gw[p, 0] * Jprev[ks[p, 0], j] + ...`` (``j`` its next
    position), summed left to right as :func:`blue_block` sums them;
    ``rw = (act_cost, k, Jprev, ks, gw, nks)``. Computed where it is used, so that no array
    of one reward per joint action is held."""
    act_cost, k, Jprev, ks, gw, nks = rw
    rc = act_cost[c, k]
    j = act_next[c]
    for i in range(nks[p]):
        rc += gw[p, i] * Jprev[ks[p, i], j]
    return rc


@njit(cache=True, nogil=True)
def _blue_improve(act_ptr, act_next, rw, stay, J, gamma, free, policy,
                  tol):  # pragma: no cover
    """:func:`improve` (minimising) on blue's block MDP without its CSR arrays: the same Q
    values ``r[c] + gamma * (0.0 + stay * J[next])`` (``r[c] + gamma * 0.0`` without a
    successor; ``r[c]`` from ``rw``, :func:`_reward`), the first minimum, NaN propagated as
    there; every ``policy[s]`` of ``free`` must be a choice of s."""
    changed = 0
    res = 0.0
    for s in range(act_ptr.size - 1):
        if not free[s]:
            continue
        lo, hi = act_ptr[s], act_ptr[s + 1]
        pc = policy[s]
        st = stay[s]
        if st > 0:
            best = _reward(lo, s, act_next, rw) + gamma * (0.0 + st * J[act_next[lo]])
            arg = lo
            nan = best != best
            for c in range(lo + 1, hi):
                q = _reward(c, s, act_next, rw) + gamma * (0.0 + st * J[act_next[c]])
                if q < best:
                    best = q
                    arg = c
                elif q != q:
                    nan = True
            cur = _reward(pc, s, act_next, rw) + gamma * (0.0 + st * J[act_next[pc]])
        else:
            z = gamma * 0.0
            best = _reward(lo, s, act_next, rw) + z
            arg = lo
            nan = best != best
            for c in range(lo + 1, hi):
                q = _reward(c, s, act_next, rw) + z
                if q < best:
                    best = q
                    arg = c
                elif q != q:
                    nan = True
            cur = _reward(pc, s, act_next, rw) + z
        if nan:
            best = np.nan
        d = abs(best - J[s])
        if res == res and not d <= res:  # the largest; NaN propagates
            res = d
        if not nan and -1.0 * (best - cur) > tol * max(abs(cur), 1e-300):
            policy[s] = arg
            changed += 1
    return changed, res


@njit(cache=True, nogil=True)
def blue_iteration(act_ptr, act_next, act_cost, x, Jprev, k, gamma, below, free, policy, J,
                   tol, max_iter):  # pragma: no cover
    """Blue's block (:func:`blue_block`) and its policy iteration
    (:func:`functional_iteration`, minimising) in one call, without the block's CSR arrays:
    the same rewards, evaluations, Q values and steps, so the same bits.

    Returns ``(steps, status)`` as :func:`functional_iteration`, and the residual; status 4
    (nothing done) when some ``policy[s]`` of ``free`` is not a choice of s.
    """
    P, K = x.shape
    for s in range(P):
        if free[s] and not (act_ptr[s] <= policy[s] < act_ptr[s + 1]):
            return 0, 4, 0.0
    stay = np.empty(P)
    ks = np.zeros((P, max(K - 1, 1)), dtype=np.int64)
    gw = np.zeros((P, max(K - 1, 1)))
    nks = np.zeros(P, dtype=np.int64)
    for p in range(P):
        stay[p] = x[p, k]
        nk = 0
        if below:
            for kp in range(K):
                w = x[p, kp]
                if kp != k and w > 0:
                    ks[p, nk] = kp
                    gw[p, nk] = gamma * w
                    nk += 1
        nks[p] = nk
    rw = (act_cost, k, Jprev, ks, gw, nks)
    it = 0
    res = 0.0
    while it < max_iter:
        it += 1
        if not _blue_solve(act_next, rw, stay, policy, free, J, gamma):
            return it, 2, res
        for s in range(free.size):
            if free[s] and not np.isfinite(J[s]):
                return it, 3, res
        changed, res = _blue_improve(act_ptr, act_next, rw, stay, J, gamma, free, policy, tol)
        if changed == 0:
            return it, 0, res
    return it, 1, res

