"""The NumPy reference of the exact stage-game solver: the simplex of
:mod:`adgt.matrix_games._kernels` batched over the games of a block in NumPy.

The same method as the compiled kernel (see :mod:`adgt.matrix_games.exact` for the LP and the
pivot rules): Karlin's scaling to [1, 2], warm start where the old basis is still primal
feasible, Dantzig's rule while pivots make progress and Bland's on a degenerate run, a fresh
inverse of every basis each round. The tests solve blocks with both and compare them.

It first checks the warm bases of all games in one pass over the flat CSR columns (no
padding): a game whose old basis is still primal feasible and has no positive reduced cost is
solved by it. Only the other games are gathered, sorted by size, into padded dense chunks (at
most half padding) for the simplex iterations.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from adgt.matrix_games.exact import ExactBlockResult, _segment_argmin, block_bounds

__all__ = ["NumpyBlockSolver"]

#: Reduced-cost optimality tolerance in the scaled problem (entries of Q' lie in [1, 2]).
_EPS_D = 1e-12
#: Smallest pivot element accepted in the ratio test.
_EPS_PIV = 1e-11
#: Relative tolerance of ties in the ratio test.
_EPS_TIE = 1e-12
#: Target number of padded columns per chunk (memory ~ 8 * m * this bytes per array).
_CHUNK_COLUMNS = 1 << 17


@dataclass
class NumpyBlockSolver:
    """:class:`adgt.matrix_games.exact.ExactBlockSolver` with the batched NumPy simplex.

    Parameters
    ----------
    max_pivots : int
        Pivot limit per game.
    chunk_columns : int
        Target number of padded columns per dense chunk.
    """

    max_pivots: int = 200
    chunk_columns: int = _CHUNK_COLUMNS

    def _chunks(self, games: NDArray[np.int64], sizes: NDArray[np.int64]):
        """Split ``games`` (sorted by size) into chunks of similar size within the budget."""
        order = games[np.argsort(sizes[games], kind="stable")]
        sz = sizes[order]
        start, G = 0, order.size
        while start < G:
            first = int(sz[start])
            stop = start + 1
            while stop < G and sz[stop] <= 2 * first + 4 \
                    and sz[stop] * (stop + 1 - start) <= self.chunk_columns:
                stop += 1
            yield order[start:stop]
            start = stop

    def solve(self, Q: NDArray[np.float64], ptr: NDArray[np.int64],
              basis: NDArray[np.int64] | None = None) -> ExactBlockResult:
        """``ExactBlockSolver.solve``: every game of the block; no certificate sums."""
        Q = np.ascontiguousarray(Q, dtype=np.float64)  # row reductions are slow on F order
        ptr = np.ascontiguousarray(ptr, dtype=np.int64)
        return self._solve_numpy(Q, ptr, basis)

    def solve_factored(self, V: NDArray[np.float64], nxt: NDArray[np.int64],
                       cost: NDArray[np.float64], gamma: float, ptr: NDArray[np.int64],
                       basis: NDArray[np.int64] | None = None,
                       gauss_seidel: tuple[int, int, bool, int] | None = None,
                       games: NDArray[np.int64] | None = None) -> ExactBlockResult:
        """``ExactBlockSolver.solve_factored`` on the materialised payoffs, with the
        certificate sums; Gauss-Seidel is ignored (Jacobi; ``bound`` all NaN), and the games
        left out of ``games`` are solved too but reported as left out (NaN sums, their warm
        basis)."""
        V = np.ascontiguousarray(V, dtype=np.float64)
        nxt = np.ascontiguousarray(nxt, dtype=np.int64)
        cost = np.ascontiguousarray(cost, dtype=np.float64)
        if nxt.size and (nxt.min() < 0 or nxt.max() >= V.shape[1]):
            raise ValueError(f"nxt: indices must lie in [0, {V.shape[1]})")
        Q = gamma * np.take(V, nxt, axis=1)
        Q += cost
        ptr = np.ascontiguousarray(ptr, dtype=np.int64)
        res = self._solve_numpy(Q, ptr, basis)
        res.lower, res.upper = block_bounds(Q, ptr, res.x, res.y)
        if gauss_seidel is not None:
            res.bound = np.full(ptr.size - 1, np.nan)
        if games is not None:
            left = np.ones(ptr.size - 1, dtype=bool)
            left[games] = False
            res.lower[left] = res.upper[left] = np.nan
            res.basis[left] = basis[left] if basis is not None else -np.arange(1, V.shape[0] + 1)
        return res

    def _solve_numpy(self, Q: NDArray[np.float64], ptr: NDArray[np.int64],
                     basis: NDArray[np.int64] | None) -> ExactBlockResult:
        """The batched numpy reference of :meth:`solve` (same arguments)."""
        m, A = Q.shape
        G = ptr.size - 1
        starts = ptr[:-1]
        sizes = np.diff(ptr)
        x = np.zeros((G, m))
        y = np.zeros(A)
        out_basis = np.empty((G, m), dtype=np.int64)
        ok = np.ones(G, dtype=bool)
        lo = np.minimum.reduceat(Q.min(axis=0), starts)
        hi = np.maximum.reduceat(Q.max(axis=0), starts)
        scale = np.maximum(np.abs(lo), np.abs(hi))
        if m == 1:
            j = _segment_argmin(Q[0], ptr)
            x[:, 0] = 1.0
            y[j] = 1.0
            out_basis[:, 0] = j - starts
            return ExactBlockResult(x, y, out_basis, ok, 0, G, scale)
        span = np.where(hi > lo, hi - lo, 1.0)
        # scaled payoffs S = (Q - lo) / span + 1, entries in [1, 2], flat CSR (m, A)
        S = Q - np.repeat(lo, sizes)
        S *= np.repeat(1.0 / span, sizes)
        S += 1.0
        todo = np.ones(G, dtype=bool)
        warm = 0
        if basis is not None:
            done = _check_warm(S, starts, sizes, basis, x, y, out_basis)
            warm = int(done.sum())
            todo = ~done
        pivots = 0
        games_todo = np.flatnonzero(todo)
        if games_todo.size:
            ST = S.T
            for games in self._chunks(games_todo, sizes):
                nmax = int(sizes[games].max())
                local = np.arange(nmax)[None, :]
                valid = local < sizes[games][:, None]
                gather = starts[games][:, None] + np.where(valid, local, 0)
                Sc = np.ascontiguousarray(ST[gather].transpose(0, 2, 1))  # (g, m, n)
                wb = None if basis is None else basis[games]
                xs, ys, bs, oks, piv = _solve_chunk(Sc, sizes[games], wb, self.max_pivots)
                x[games] = xs
                y[gather[valid]] = ys[valid]
                out_basis[games] = bs
                ok[games] = oks
                pivots += piv
        return ExactBlockResult(x, y, out_basis, ok, pivots, warm, scale)


def _check_warm(S: NDArray[np.float64], starts: NDArray[np.int64], sizes: NDArray[np.int64],
                basis: NDArray[np.int64], x: NDArray, y: NDArray, out_basis: NDArray
                ) -> NDArray[np.bool_]:
    """Games whose warm basis is still optimal for the scaled payoffs ``S`` (flat, (m, A)).

    For those games the strategies are written to ``x``, ``y`` and the basis to ``out_basis``.
    """
    m = S.shape[0]
    fine = np.all((basis < 0) | (basis < sizes[:, None]), axis=1)
    blue = (basis >= 0) & fine[:, None]
    gcol = np.where(blue, starts[:, None] + basis, 0)
    B = np.transpose(S[:, gcol], (1, 0, 2))  # (G, m, m): B[g, :, r] = column of basic r
    unit = np.eye(m)[:, np.clip(-basis - 1, 0, m - 1)].transpose(1, 0, 2)
    B = np.where(blue[:, None, :], B, unit)
    Binv, xB, good = _factor(B)
    good &= fine & np.all(xB >= -1e-12, axis=1)
    cB = blue.astype(np.float64)
    u = (cB[:, None, :] @ Binv)[:, 0, :]
    d = 1.0 - np.einsum("ia,ai->a", S, np.repeat(u, sizes, axis=0))
    dmax = np.maximum.reduceat(d, starts)
    opt = good & (dmax <= _EPS_D) & np.all(u >= -_EPS_D, axis=1)
    xs = np.maximum(u[opt], 0.0)
    w = np.where(blue[opt], np.maximum(xB[opt], 0.0), 0.0)
    sx, sw = xs.sum(axis=1), w.sum(axis=1)
    pos = (sx > 0) & (sw > 0)
    opt[np.flatnonzero(opt)[~pos]] = False
    xs, w, sx, sw = xs[pos], w[pos], sx[pos], sw[pos]
    idx = np.flatnonzero(opt)
    x[idx] = xs / sx[:, None]
    cols = gcol[idx]
    np.add.at(y, cols[blue[idx]], (w / sw[:, None])[blue[idx]])
    out_basis[idx] = basis[idx]
    return opt


def _solve_chunk(S: NDArray[np.float64], sizes: NDArray[np.int64],
                 warm_basis: NDArray[np.int64] | None, max_pivots: int):
    """Batched revised simplex on one padded chunk of scaled payoffs (entries in [1, 2]).

    ``S`` has shape (G, m, n); game g has ``sizes[g]`` real columns and its padding columns
    repeat its column 0. Variables are numbered ``0..n-1`` (blue columns w) then ``n..n+m-1``
    (slacks); Bland's rule uses this order. A padding column is a copy of column 0, so when a
    rule picks it (its reduced cost may round differently) column 0 enters instead.
    """
    G, m, n = S.shape
    rows = np.arange(m)
    eye = np.eye(m)

    def columns(Sg: NDArray, idx: NDArray) -> NDArray:
        """Columns ``idx`` (g, k) of [S | I] for each game, shape (g, m, k)."""
        blue = np.take_along_axis(Sg, np.minimum(idx, n - 1)[:, None, :], axis=2)
        unit = eye[:, np.maximum(idx - n, 0)].transpose(1, 0, 2)
        return np.where((idx < n)[:, None, :], blue, unit)

    # ---- initial bases: warm where still feasible, slack basis elsewhere
    slack = np.broadcast_to(n + rows, (G, m)).copy()
    basis = slack.copy()
    if warm_basis is not None:
        fine = np.all((warm_basis < 0) | (warm_basis < sizes[:, None]), axis=1)
        basis = np.where(fine[:, None], np.where(warm_basis < 0, n - warm_basis - 1, warm_basis),
                         slack)
    Binv, xB, good = _factor(columns(S, basis))
    good &= np.all(xB >= -1e-12, axis=1)
    bad = ~good
    if bad.any():
        basis[bad] = slack[bad]
        Binv[bad] = eye
        xB[bad] = 1.0
    xB = np.maximum(xB, 0.0)
    cB = (basis < n).astype(np.float64)
    bland = np.zeros(G, dtype=bool)
    done = np.zeros(G, dtype=bool)
    count = np.zeros(G, dtype=np.int64)
    total = 0

    # working set (compacted when it shrinks to half): ids into the chunk
    ids = np.arange(G)
    Sw = S
    while ids.size:
        # refactorise every round (m x m, cheap next to the m x n pricing): no drift of the
        # inverse through product-form updates on nearly parallel columns
        bw = basis[ids]
        Bw, xw, gw = _factor(columns(Sw, bw))
        Binv[ids] = Bw
        xB[ids] = np.maximum(xw, 0.0)
        if not gw.all():  # numerically singular after a pivot: give up on those games
            count[ids[~gw]] = max_pivots
        u = (cB[ids][:, None, :] @ Bw)[:, 0, :]  # simplex multipliers (g, m)
        d = np.empty((ids.size, n + m))
        np.subtract(1.0, (u[:, None, :] @ Sw)[:, 0, :], out=d[:, :n])
        np.negative(u, out=d[:, n:])
        np.put_along_axis(d, bw, -np.inf, axis=1)
        dmax = d.max(axis=1)
        finished = (dmax <= _EPS_D) & gw
        done[ids[finished]] = True
        go = ~finished & (count[ids] < max_pivots)
        if not go.any():
            break
        if go.sum() * 2 <= ids.size:  # compact the working set
            ids, Sw, d, Bw = ids[go], Sw[go], d[go], Bw[go]
            go = np.ones(ids.size, dtype=bool)
        sel = np.flatnonzero(go)
        act = ids[sel]
        dg = d[sel]
        Bi = Bw[sel]
        q = np.where(bland[act], np.argmax(dg > _EPS_D, axis=1), np.argmax(dg, axis=1))
        # a padding column equals column 0 but matmul may round its reduced cost differently
        q = np.where((q < n) & (q >= sizes[act]), 0, q)
        col = columns(Sw[sel], q[:, None])[:, :, 0]  # (g, m)
        dirn = (Bi @ col[:, :, None])[:, :, 0]
        xa = xB[act]
        can = dirn > _EPS_PIV
        ratio = np.where(can, xa / np.where(can, dirn, 1.0), np.inf)
        rmin = ratio.min(axis=1)
        fin = np.isfinite(rmin)  # always true for Q' > 0 except through round-off
        if not fin.all():
            count[act[~fin]] = max_pivots
            act, q, dirn, xa, ratio, rmin, Bi = (act[fin], q[fin], dirn[fin], xa[fin],
                                                  ratio[fin], rmin[fin], Bi[fin])
            if not act.size:
                continue
        g = np.arange(act.size)
        tie = ratio <= rmin[:, None] * (1.0 + _EPS_TIE) + 1e-15
        # Bland: smallest basic variable index among ties; else the largest pivot element
        key_bland = np.where(tie, basis[act], np.iinfo(np.int64).max)
        key_dantzig = np.where(tie, dirn, -np.inf)
        r = np.where(bland[act], np.argmin(key_bland, axis=1), np.argmax(key_dantzig, axis=1))
        theta = xa[g, r] / dirn[g, r]
        basis[act, r] = q
        cB[act, r] = (q < n).astype(np.float64)
        bland[act] = theta <= 1e-14
        count[act] += 1
        total += int(act.size)

    # ---- refactorise the final bases and read off the strategies
    cB = (basis < n).astype(np.float64)
    Binv, xB, good = _factor(columns(S, basis))
    u = (cB[:, None, :] @ Binv)[:, 0, :]
    ok = done & good & np.all((basis >= n) | (basis < sizes[:, None]), axis=1)
    x = np.maximum(u, 0.0)
    sx = x.sum(axis=1)
    wy = np.where(basis < n, np.maximum(xB, 0.0), 0.0)
    sy = wy.sum(axis=1)
    bad = (sx <= 0) | (sy <= 0) | ~np.isfinite(sx) | ~np.isfinite(sy)
    ok &= ~bad
    x = np.where(bad[:, None], 1.0 / m, x / np.where(bad, 1.0, sx)[:, None])
    y = np.zeros((G, n + m))
    # a basis has no repeated variable, so plain fancy assignment is safe
    np.put_along_axis(y, basis, wy / np.where(bad, 1.0, sy)[:, None], axis=1)
    y = y[:, :n]
    if bad.any():  # a pure column keeps y a distribution
        y[bad] = 0.0
        y[bad, 0] = 1.0
    local = np.where(basis < n, basis, -(basis - n) - 1)
    return x, y, local, ok, total


def _factor(B: NDArray[np.float64]):
    """Batched inverse of the basis matrices and ``B^{-1} 1``; ``good`` marks regular ones."""
    G, m, _ = B.shape
    det = np.linalg.det(B)
    good = np.isfinite(det) & (np.abs(det) > 1e-13)
    Binv = np.broadcast_to(np.eye(m), (G, m, m)).copy()
    if good.any():
        Binv[good] = np.linalg.inv(B[good])
    xB = Binv.sum(axis=2)  # B^{-1} @ ones
    return Binv, xB, good
