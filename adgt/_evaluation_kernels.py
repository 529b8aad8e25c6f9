"""Compiled loops of the block policy iteration of :mod:`adgt.evaluation` (numba).

Compiled on first use and cached on disk (``cache=True``). The choices of an MDP are in CSR
form (``indptr``, ``indices``, ``data``: the transition probabilities of choice c to the
block's states), the choices of state s are ``cptr[s]:cptr[s + 1]``. The floating-point
operations and their order are those of the numpy/scipy expressions they replace
(``r + gamma * (Tc @ J)``, the segment reductions, the COO assembly of ``I - gamma T``), so
the values are the same to the bit.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["blue_block", "improve", "system", "functional_solve", "functional_iteration"]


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
def functional_solve(indptr, indices, data, r, policy, free, J, gamma):  # pragma: no cover
    """Solve ``J = r_pi + gamma T_pi J`` on ``free`` (J holds the others), in place, when each
    choice has at most one successor in the block: the policy's graph is functional.

    Each path of the graph is followed to a state already solved (or off ``free``, or without
    a successor) and solved back from there; a cycle ``c_0 -> ... -> c_{L-1} -> c_0`` gives
    ``J(c_0) = sum_i (prod_{j<i} gamma T_j) r_i / (1 - prod_j gamma T_j)``. Returns False when
    some ``1 - prod`` is not positive (a singular system).
    """
    n = policy.size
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
            c = policy[s]
            if indptr[c + 1] == indptr[c]:
                break
            t = indices[indptr[c]]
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
                c = policy[u]
                num += prod * r[c]
                prod *= gamma * data[indptr[c]]
            den = 1.0 - prod
            if not den > 0.0:
                return False
            J[cyc] = num / den
            state[cyc] = 2
            for i in range(L - 1, i0, -1):  # back along the cycle: successors solved
                u = path[i]
                c = policy[u]
                J[u] = r[c] + (gamma * data[indptr[c]]) * J[indices[indptr[c]]]
                state[u] = 2
            end = i0
        for i in range(end - 1, -1, -1):
            u = path[i]
            c = policy[u]
            if indptr[c + 1] == indptr[c]:
                J[u] = r[c]
            else:
                J[u] = r[c] + (gamma * data[indptr[c]]) * J[indices[indptr[c]]]
            state[u] = 2
    return True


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
