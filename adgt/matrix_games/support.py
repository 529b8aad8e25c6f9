"""Square-support warm starts and purification of matrix-game solutions.

For a square support (R, C) of a game :math:`\\mathcal Q` the equalising strategies solve two
small linear systems (:func:`_support_systems`); if they are non-negative and their
certificate closes, they are an exact (vertex) equilibrium. Between sweeps of value iteration
most states keep their support, so the cvxpy backends try the previous supports first
(:func:`try_supports`) and solve an LP only where they fail; an LP's interior-point solution is
then *purified* to a vertex equilibrium when a square support reproduces it (:func:`purify`).
"""

from __future__ import annotations

import itertools

import numpy as np
from numpy.typing import NDArray

from .solution import MatrixGameSolution, Support, certify

__all__ = ["purify", "try_supports", "support_of"]


def _support_systems(Qs: NDArray[np.float64]) -> tuple[NDArray, NDArray, NDArray, NDArray]:
    """Solve equalising systems on a stack of square supports, shape (B, s, s).

    Returns (x, y, value, ok) with x, y of shape (B, s).
    """
    B, s, _ = Qs.shape
    one = np.ones((B, s, 1))
    top_y = np.concatenate([Qs, -one], axis=2)
    top_x = np.concatenate([np.transpose(Qs, (0, 2, 1)), -one], axis=2)
    bottom = np.concatenate([np.ones((B, 1, s)), np.zeros((B, 1, 1))], axis=2)
    My = np.concatenate([top_y, bottom], axis=1)
    Mx = np.concatenate([top_x, bottom], axis=1)
    rhs = np.zeros((B, s + 1))
    rhs[:, -1] = 1.0
    scale = np.abs(Qs).reshape(B, -1).max(axis=1) + 1.0
    ok = (np.abs(np.linalg.det(My / scale[:, None, None])) > 1e-12) & \
         (np.abs(np.linalg.det(Mx / scale[:, None, None])) > 1e-12)
    x = np.full((B, s), np.nan)
    y = np.full((B, s), np.nan)
    v = np.full(B, np.nan)
    if ok.any():
        sy = np.linalg.solve(My[ok], rhs[ok][..., None])[..., 0]
        sx = np.linalg.solve(Mx[ok], rhs[ok][..., None])[..., 0]
        y[ok] = sy[:, :s]
        x[ok] = sx[:, :s]
        v[ok] = sy[:, s]
    return x, y, v, ok


def purify(Q: NDArray[np.float64], sol: MatrixGameSolution,
           max_tries: int = 64) -> MatrixGameSolution | None:
    """Turn an (interior-point) solution into an exact vertex equilibrium, if one is found.

    Candidate supports are square subsets of the rows and columns that are (nearly) active
    in ``sol``; the first whose equalising strategies are non-negative and whose certificate
    is at round-off level wins. Returns ``None`` when none does.
    """
    m, n = Q.shape
    scale = max(1.0, float(np.abs(Q).max()))
    tol = 1e-9 * scale
    col_vals = sol.row_strategy @ Q
    row_vals = Q @ sol.col_strategy
    rows = [r for r in np.argsort(-sol.row_strategy)
            if row_vals[r] >= row_vals.max() - 1e-6 * scale]
    cols = [c for c in np.argsort(-sol.col_strategy)
            if col_vals[c] <= col_vals.min() + 1e-6 * scale]
    cols = cols[: max(8, m + 2)]
    # the supports the solver itself reports come first: usually square and right
    R0 = tuple(int(r) for r in np.flatnonzero(sol.row_strategy > 1e-6))
    C0 = tuple(int(c) for c in np.flatnonzero(sol.col_strategy > 1e-6))
    first = [(R0, C0)] if 0 < len(R0) == len(C0) <= m else []
    tries = 0

    def candidates():
        yield from first
        for s in range(1, min(len(rows), len(cols)) + 1):
            for R in itertools.combinations(rows, s):
                for C in itertools.combinations(cols, s):
                    yield R, C

    for R, C in candidates():
        tries += 1
        if tries > max_tries:
            return None
        sub = Q[np.ix_(R, C)][None]
        x, y, v, ok = _support_systems(sub)
        if not ok[0] or x.min() < -1e-12 or y.min() < -1e-12:
            continue
        xf = np.zeros(m)
        yf = np.zeros(n)
        xf[list(R)] = np.maximum(x[0], 0.0)
        yf[list(C)] = np.maximum(y[0], 0.0)
        xf /= xf.sum()
        yf /= yf.sum()
        cand = certify(Q, xf, yf)
        if cand.gap <= tol:
            return cand
    return None


def try_supports(Q: NDArray[np.float64], ptr: NDArray[np.int64], supports: list[Support],
                 games: NDArray[np.int64], x: NDArray[np.float64], y: NDArray[np.float64]
                 ) -> NDArray[np.bool_]:
    """Equalising strategies on the square supports of ``games``; True where non-negative."""
    G = ptr.size - 1
    solved = np.zeros(G, dtype=bool)
    by_size: dict[int, list[int]] = {}
    for g in games.tolist():
        sup = supports[g]
        if sup is not None:
            by_size.setdefault(len(sup[0]), []).append(g)
    for group in by_size.values():
        gi = np.array(group)
        R = np.array([supports[g][0] for g in group])  # (B, s)
        C = np.array([supports[g][1] for g in group]) + ptr[gi][:, None]  # global cols
        end = ptr[gi + 1][:, None]
        inside = np.all(C - end < 0, axis=1)  # False: a support of another column layout
        if not inside.all():
            gi, R, C = gi[inside], R[inside], C[inside]
        sub = Q[R[:, :, None], C[:, None, :]]  # (B, s, s)
        xs, ys, _, ok = _support_systems(sub)
        ok &= np.all(xs > -1e-12, axis=1) & np.all(ys > -1e-12, axis=1)
        for b in np.flatnonzero(ok):
            g = gi[b]
            xg = np.maximum(xs[b], 0.0)
            yg = np.maximum(ys[b], 0.0)
            x[g, R[b]] = xg / xg.sum()
            y[C[b]] = yg / yg.sum()
            solved[g] = True
    return solved


def support_of(sol: MatrixGameSolution) -> Support:
    """The square support ``(rows, cols)`` of a (purified) solution, or None if not square."""
    R = tuple(int(r) for r in np.flatnonzero(sol.row_strategy > 0))
    C = tuple(int(c) for c in np.flatnonzero(sol.col_strategy > 0))
    return (R, C) if len(R) == len(C) else None
