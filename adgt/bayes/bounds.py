"""Certified bounds on the value over the belief simplex, state by state.

With the prior's weights :math:`w \\in \\mathbb R^T_{\\ge 0}` (a belief times its mass), the
value of a public state extends to :math:`V(s, w) = \\min_\\sigma \\sum_\\theta w_\\theta
J_\\theta(\\sigma)`: concave, non-decreasing in every weight (costs are non-negative) and
positively homogeneous, hence superadditive. Two representations bound it:

* **Lower** :math:`L(s, w) = \\max\\{\\sum_m \\lambda_m l_m : \\lambda \\ge 0,
  \\sum_m \\lambda_m b_m \\le w\\}` over *points* :math:`(b_m, l_m)` with :math:`l_m \\le V(s,
  b_m)` proved: the corners :math:`(e_\\theta, \\underline V_\\theta)` (the full-information
  brackets) and the point-based backups. Any feasible :math:`\\lambda` proves
  :math:`V(s, w) \\ge V(s, \\sum_m \\lambda_m b_m) \\ge \\sum_m \\lambda_m l_m` (monotone, then
  superadditive), so an inequality, not an equality, has to hold, and a floating-point
  :math:`\\lambda` is made feasible by scaling it down (:func:`certified_hull`).
* **Upper** :math:`U(s, w) = \\min_i \\alpha_i \\cdot w` over *alpha-vectors*, each the proved
  worst-case cost, type by type, of an explicit blue strategy from ``s`` (a node of
  :class:`~adgt.bayes.controller.BlueController`); ``inf`` where a strategy is not bounded
  against a type (it is then used only where that type has weight 0).

Every number is rounded outwards (:func:`adgt.certify.round_down`, ``round_up``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from ..certify import round_down, round_up
from .lp import LinearProgram, solve_lp
from .public_game import PublicGame

__all__ = ["StateBounds", "BeliefBounds", "certified_hull"]


def certified_hull(lam: NDArray[np.float64], B: NDArray[np.float64], lv: NDArray[np.float64],
                   w: NDArray[np.float64]) -> float:
    """A proved lower bound of :math:`V(s, w)` from multipliers ``lam`` of the points (B, lv).

    ``lam`` is scaled down until :math:`\\sum_m \\lambda_m b_m \\le w` holds in exact
    arithmetic; the result is :math:`\\sum_m \\lambda_m l_m` rounded down.
    """
    lam = np.maximum(lam, 0.0)
    if not lam.size or not np.any(lam > 0):
        return 0.0
    n = lam.size + 1
    # exact zeros stay zero (a product with a zero factor is exact); the rest rounds up
    pos = np.any((lam[:, None] > 0) & (B > 0), axis=0)
    u = np.where(pos, round_up(lam @ B, n), 0.0)
    if not np.any(pos):
        return 0.0
    g = min(1.0, float(np.min(round_down(w[pos] / u[pos], 1))))
    if g <= 0.0:
        return 0.0
    return float(round_down(g * float(round_down(lam @ np.maximum(lv, 0.0), n)), 1))


@dataclass
class StateBounds:
    """The points and alpha-vectors stored at one public state (beyond its corners)."""

    B: NDArray[np.float64]
    lv: NDArray[np.float64]
    alpha: NDArray[np.float64]
    nodes: list[int] = field(default_factory=list)


class BeliefBounds:
    """The lower points and upper alpha-vectors of every public state met so far.

    Each state starts from its corners (the full-information brackets of the types alive at
    it) and one alpha-vector per full-information equilibrium (the most capable red's, node
    ``0`` of the controller, and each type's, node ``1 + t``), evaluated exactly against every
    type.
    """

    def __init__(self, pg: PublicGame) -> None:
        self.pg = pg
        self.T = pg.num_types
        self.states: dict[tuple[int, int, int], StateBounds] = {}

    # ------------------------------------------------------------------ storage
    def at(self, c: int, k: int, p: int) -> StateBounds:
        """The stored bounds of state ``(c, k, p)``, created from its corners."""
        key = (c, k, p)
        sb = self.states.get(key)
        if sb is None:
            pg, T = self.pg, self.T
            # node h plays the full-information equilibrium of the most capable red (h = 0)
            # or of type h - 1: its alpha-vector is its proved cost against every type
            rows = pg.upper_assumed[:, c, k, p, :].copy()
            nodes = list(range(rows.shape[0]))
            sb = StateBounds(B=np.zeros((0, T)), lv=np.zeros(0), alpha=np.array(rows),
                             nodes=nodes)
            self.states[key] = sb
        return sb

    def points(self, c: int, k: int, p: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """All lower points of the state, corners first: ``(B, lv)`` of shapes (m, T), (m,)."""
        pg, T = self.pg, self.T
        alive = np.flatnonzero(pg.alive(c))
        B = np.zeros((alive.size, T))
        B[np.arange(alive.size), alive] = 1.0
        lv = pg.lower_corner[c, k, p, alive]
        sb = self.states.get((c, k, p))
        if sb is not None and sb.lv.size:
            B, lv = np.vstack([B, sb.B]), np.concatenate([lv, sb.lv])
        return B, lv

    def add_point(self, c: int, k: int, p: int, b: NDArray[np.float64], value: float) -> bool:
        """Store a proved point; returns whether it raised the bound at ``b``."""
        sb = self.at(c, k, p)
        if value <= self.lower(c, k, p, b) * (1 + 1e-15):
            return False
        same = np.flatnonzero(np.all(b == sb.B, axis=1)) if sb.lv.size else np.zeros(0, int)
        if same.size:
            sb.lv[same[0]] = max(sb.lv[same[0]], value)
        else:
            sb.B = np.vstack([sb.B, b])
            sb.lv = np.append(sb.lv, value)
        return True

    def add_alpha(self, c: int, k: int, p: int, alpha: NDArray[np.float64], node: int) -> bool:
        """Store a proved alpha-vector unless another is at most it everywhere."""
        sb = self.at(c, k, p)
        if np.any(np.all(sb.alpha <= alpha, axis=1)):
            return False
        keep = ~np.all(alpha <= sb.alpha, axis=1)
        keep[: 1 + self.T] = True  # the full-information strategies stay
        sb.alpha = np.vstack([sb.alpha[keep], alpha])
        sb.nodes = [n for n, kp in zip(sb.nodes, keep, strict=False) if kp] + [node]
        return True

    # ------------------------------------------------------------------ values
    def upper(self, c: int, k: int, p: int, w: NDArray[np.float64]) -> tuple[float, int]:
        """Proved :math:`U(s, w)` and the controller node that achieves it."""
        if self.pg.is_terminal(p):
            return 0.0, 0
        sb = self.at(c, k, p)
        pos = w > 0
        A = sb.alpha[:, pos]
        ok = np.all(np.isfinite(A), axis=1)
        vals = np.full(A.shape[0], np.inf)
        if int(pos.sum()) == 1 and w[pos][0] == 1.0:  # a corner: the entries, exactly
            vals[ok] = A[ok, 0]
        else:
            vals[ok] = round_up(A[ok] @ w[pos], int(pos.sum()) + 1)
        i = int(np.argmin(vals))
        return float(vals[i]), sb.nodes[i]

    def lower(self, c: int, k: int, p: int, w: NDArray[np.float64]) -> float:
        """Proved :math:`L(s, w)` (a small LP over the points)."""
        if self.pg.is_terminal(p):
            return 0.0
        B, lv = self.points(c, k, p)
        pos = w > 0
        use = np.all(B[:, ~pos] == 0, axis=1)
        B, lv = B[use], lv[use]
        if lv.size == 0:
            return 0.0
        if int(pos.sum()) == 1:  # one type: the best point on its ray
            t = int(np.flatnonzero(pos)[0])
            i = int(np.argmax(lv / B[:, t]))
            if w[t] == B[i, t]:  # the point itself: no arithmetic, no rounding
                return float(max(lv[i], 0.0))
            lam = np.zeros(lv.size)
            lam[i] = w[t] / B[i, t]
            return certified_hull(lam, B, lv, w)
        lp = LinearProgram(c=-lv, A_ub=sp.csr_matrix(B[:, pos].T), b_ub=w[pos],
                           A_eq=sp.csr_matrix((0, lv.size)), b_eq=np.zeros(0),
                           lb=np.zeros(lv.size))
        out = solve_lp(lp, "simplex")
        if out is None:  # no multipliers: the bound 0 always holds (costs are non-negative)
            return 0.0
        return certified_hull(out[0], B, lv, w)
