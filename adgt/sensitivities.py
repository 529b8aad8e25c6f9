"""Sensitivity of the game value to the weights, the discount and red's ammo.

Gradient (envelope theorem; ``docs/theory.md``, "Sensitivity"). At an equilibrium pair
:math:`(x^*, y^*)` the value is the cost of the induced Markov chain,
:math:`V = e_{s_0}^\\top (I - \\gamma T)^{-1} c`, and the stage cost :math:`c(s) = \\sum_{p^+}
y^*(p^+|s)\\, C_k(p, p^+)` is linear in the weights: :math:`C_k(p, p^+) = \\sum_m
W^k_{p_m p^+_m}` along the cheapest robot assignment. Where the equilibrium is locally unique
(every stage game on the equilibrium path non-degenerate, no tied assignment), the strategies
do not move to first order and

.. math::

    \\frac{\\partial V(s_0)}{\\partial W^k_{uv}} = \\sum_s \\mu(s) \\sum_{p^+} y^*(p^+|s)\\,
    [k(s) = k]\\, n_{uv}(p, p^+), \\qquad (I - \\gamma T)^\\top \\mu = e_{s_0},

the equilibrium's discounted occupation measure :math:`\\mu` counting the robots that move
:math:`u \\to v` while graph k holds (one sparse LU factorisation). Likewise
:math:`\\partial V/\\partial\\gamma = \\mu^\\top T J`. Wait costs are the weights of the
self-loops, so :math:`\\sum W \\cdot \\partial V/\\partial W = V` (Euler: the value is
homogeneous of degree 1 in the weights).

Where the equilibrium is not locally unique the value need not be differentiable: the
result says so (``unique=False``) and carries, for each weight, the one-sided derivatives
:math:`D^\\pm = \\pm (V(W \\pm h e) - V(W)) / h`, obtained by re-solving the game.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from numpy.typing import NDArray

from .errors import AdgtError, ModelError, OptionError
from .evaluation import markov_chain
from .model import Model
from .policy import equilibrium_policies
from .state_space import JointStateGraph

__all__ = ["Sensitivity", "sensitivity", "stage_traversals", "with_weight"]

#: Strategy entries at or below this probability are outside the support.
SUPPORT_TOL = 1e-9


@dataclass(frozen=True, eq=False)
class Sensitivity:
    """Derivatives of the value at the start state (:func:`sensitivity`).

    Attributes
    ----------
    game : JointStateGraph
    value : float
        :math:`V(s_0)`, the solve's certified value.
    edges : ndarray, shape (E, 2)
        The model's edges (node indices), wait loops included, the goal's loop left out
        (its weight is fixed at 0).
    weights : ndarray, shape (E, K)
        :math:`W^k` on each edge.
    gradient : ndarray, shape (E, K)
        :math:`\\partial V / \\partial W^k_{uv}` at the solve's equilibrium.
    traversals : ndarray, shape (E,)
        Expected discounted number of robot moves along each edge, summed over the graphs
        (``gradient.sum(axis=1)``).
    d_discount : float
        :math:`\\partial V / \\partial \\gamma`.
    ammo_values : ndarray, shape (ammo + 1,)
        :math:`V` at the start positions and graph with 0, 1, ..., ammo units of ammo.
    unique : bool
        Whether ``gradient`` and ``d_discount`` are proved to be the derivatives: the
        equilibrium is locally unique, or every other equilibrium has the same first-order
        cost (the saddle-point test of ``docs/theory.md``).
    differentiable : ndarray of bool, shape (E, K)
        The same, weight by weight.
    degenerate_states : int
        States of the closure whose stage game may have other equilibria (ties, degenerate
        stage games).
    directional : ndarray, shape (E, K, 2) or None
        The one-sided derivatives :math:`(D^-, D^+)` per weight: by re-solving where
        ``differentiable`` is False (or everywhere with ``directional=True``), the gradient
        elsewhere.
    discount_directional : tuple of float or None
        Without uniqueness: :math:`(D^-, D^+)` for the discount (:math:`D^+` is None at
        :math:`\\gamma + h > 1`).
    step : float
        Relative step h of the one-sided derivatives.
    """

    game: JointStateGraph = field(repr=False)
    value: float
    edges: NDArray[np.int64] = field(repr=False)
    weights: NDArray[np.float64] = field(repr=False)
    gradient: NDArray[np.float64] = field(repr=False)
    traversals: NDArray[np.float64] = field(repr=False)
    d_discount: float
    ammo_values: NDArray[np.float64] = field(repr=False)
    unique: bool
    differentiable: NDArray[np.bool_] = field(repr=False)
    degenerate_states: int = 0
    directional: NDArray[np.float64] | None = field(default=None, repr=False)
    discount_directional: tuple[float, float | None] | None = None
    step: float = 0.0

    @property
    def ammo_increments(self) -> NDArray[np.float64]:
        """:math:`V_a - V_{a-1}` for a = 1..ammo: the marginal value of one more unit."""
        return np.diff(self.ammo_values)

    def order(self) -> NDArray[np.int64]:
        """Flat (edge, graph) indices by decreasing :math:`|\\partial V/\\partial W|`."""
        g = self._size().ravel()
        return np.lexsort((np.arange(g.size), -g)).astype(np.int64)

    def _size(self) -> NDArray[np.float64]:
        if self.directional is None:
            return np.abs(self.gradient)
        return np.maximum(np.abs(self.directional[..., 0]), np.abs(self.directional[..., 1]))

    def top(self, n: int | None = None) -> list[dict]:
        """The gradient entries by decreasing size (all with ``n=None``), as ``to_dict``."""
        model = self.game.model
        K = model.num_graphs
        out = []
        for i in self.order()[:n]:
            e, k = divmod(int(i), K)
            u, v = self.edges[e]
            d: dict[str, Any] = {"from": model.nodes[u], "to": model.nodes[v],
                                 "graph": model.graphs[k], "weight": float(self.weights[e, k]),
                                 "dvalue": float(self.gradient[e, k]),
                                 "differentiable": bool(self.differentiable[e, k])}
            if self.directional is not None:
                lo, hi = self.directional[e, k]
                d["dvalue_minus"], d["dvalue_plus"] = float(lo), float(hi)
                if not self.differentiable[e, k]:
                    d["dvalue"] = 0.5 * float(lo + hi) if _close(lo, hi) else None
            out.append(d)
        return out

    def to_dict(self, top: int | None = None) -> dict:
        """JSON-safe dict (the keys of ``adgt sensitivity --json``); ``top`` limits gradients."""
        model = self.game.model
        ammo = [{"ammo": a, "value": float(v),
                 "increment": None if a == 0 else float(v - self.ammo_values[a - 1])}
                for a, v in enumerate(self.ammo_values)]
        disc: dict[str, Any] = {"value": model.discount, "dvalue": float(self.d_discount)}
        if self.discount_directional is not None:
            lo, hi = self.discount_directional
            disc["dvalue_minus"] = float(lo)
            disc["dvalue_plus"] = None if hi is None else float(hi)
        trav = [{"from": model.nodes[u], "to": model.nodes[v], "expected": float(t)}
                for (u, v), t in zip(self.edges.tolist(), self.traversals, strict=True)
                if t > 0]
        return {"model": model.name, "value": self.value, "unique": self.unique,
                "degenerate_states": self.degenerate_states, "gradients": self.top(top),
                "discount": disc, "ammo": ammo, "traversals": trav}

    def table(self, top: int = 10) -> str:
        """A readable table of the ``top`` largest gradients, the discount and the ammo."""
        model = self.game.model
        rows = self.top(top)
        lines = [f"model:    {model.name}", f"value:    {self.value:.10g}",
                 "unique:   " + ("yes (the gradient is exact)" if self.unique else
                                 f"no ({int((~self.differentiable).sum())} weight(s) with a "
                                 "possible kink: " + (
                                     "one-sided derivatives D-/D+ by re-solving)"
                                     if self.directional is not None else
                                     "marked *; --directional re-solves them)")),
                 f"dV/dgamma: {self.d_discount:.6g} (gamma = {model.discount:.10g})"]
        width = max([len(_edge_label(r)) for r in rows] + [4])
        gw = max([len(str(r["graph"])) for r in rows] + [5])
        head = f"  {'edge':<{width}}  {'graph':<{gw}}  {'weight':>8}  {'dV/dW':>10}"
        if self.directional is not None:
            head += f"  {'D-':>10}  {'D+':>10}"
        lines += [f"largest gradients (top {len(rows)} of {self.gradient.size}):", head]
        for r in rows:
            d = "—" if r["dvalue"] is None else f"{r['dvalue']:.6g}"
            if self.directional is None and not r["differentiable"]:
                d += "*"
            line = (f"  {_edge_label(r):<{width}}  {str(r['graph']):<{gw}}  "
                    f"{r['weight']:>8.4g}  {d:>10}")
            if self.directional is not None:
                line += f"  {r['dvalue_minus']:>10.6g}  {r['dvalue_plus']:>10.6g}"
            lines.append(line)
        if self.directional is None and not all(r["differentiable"] for r in rows):
            lines.append("  * possible kink: the equilibrium's gradient, one of the one-sided "
                         "derivatives (--directional: both)")
        lines.append("value by ammo (increment = worth of one more unit):")
        for a, v in enumerate(self.ammo_values):
            inc = "" if a == 0 else f"  (+{v - self.ammo_values[a - 1]:.6g})"
            lines.append(f"  ammo {a}: {v:.10g}{inc}")
        return "\n".join(lines)

    def __repr__(self) -> str:
        return (f"Sensitivity(model={self.game.model.name!r}, value={self.value:.10g}, "
                f"unique={self.unique})")


def _close(a: float, b: float) -> bool:
    return abs(a - b) <= 1e-3 * max(1.0, abs(a), abs(b))


def _edge_label(r: dict) -> str:
    return f"{r['from']} -> {r['to']}" if r["from"] != r["to"] else f"{r['from']} (wait)"


# ---------------------------------------------------------------------- building blocks
def _edge_ids(model: Model) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """Dense edge lookup (n, n) -> index into ``model.edges`` (-1: none), and the kept edges."""
    n = model.num_nodes
    eid = np.full((n, n), -1, dtype=np.int64)
    eid[model.edges[:, 0], model.edges[:, 1]] = np.arange(len(model.edges))
    keep = ~((model.edges[:, 0] == model.goal) & (model.edges[:, 1] == model.goal))
    return eid, np.flatnonzero(keep)


class _Assignments:
    """Cheapest robot assignments, computed per joint position on first use."""

    def __init__(self, game: JointStateGraph) -> None:
        self.game = game
        M, K = game.model.robots, game.num_graphs
        self.targets = np.full((game.num_actions, K, M), -1, dtype=np.int64)
        self.tied = np.zeros((game.num_actions, K), dtype=bool)
        self.done = np.zeros(game.num_positions, dtype=bool)

    def need(self, positions: NDArray[np.int64]) -> None:
        g = self.game
        for p in np.unique(positions[~self.done[positions]]).tolist():
            lo, hi = g.act_ptr[p], g.act_ptr[p + 1]
            self.targets[lo:hi], self.tied[lo:hi] = g.assignments(p)
            self.done[p] = True


def _edge_counts(game: JointStateGraph, asg: _Assignments, s: NDArray[np.int64],
                 act: NDArray[np.int64], w: NDArray[np.float64]) -> NDArray[np.float64]:
    """``sum_i w_i n_{uv}(p_i, act_i)`` per (edge, graph of s_i), shape (len(model.edges), K)."""
    model = game.model
    K = game.num_graphs
    _, k, p = game.split_index(s)
    asg.need(p)
    eid, _ = _edge_ids(model)
    e = eid[game.positions[p], asg.targets[act, k]]  # (nnz, M)
    flat = (e * K + k[:, None]).ravel()
    return np.bincount(flat, weights=np.repeat(w, e.shape[1]),
                       minlength=len(model.edges) * K).reshape(-1, K)


def stage_traversals(sol: Any, state: Any = None) -> NDArray[np.float64]:
    """Stage-level sensitivity: :math:`\\partial V_{stage}(s) / \\partial W^k_{uv}` at a state.

    The derivative of the value of the stage game at ``state`` (labels, None = start) with
    respect to each weight, holding the continuation values fixed:
    :math:`\\sum_{p^+} y^*(p^+|s)\\, n_{uv}(p, p^+)` in the current graph's column (red's
    strategy does not enter: the stage cost does not depend on red's move). Shape
    ``(len(model.edges), K)``, rows as ``model.edges``.
    """
    game = sol.game
    a, k, p = game.state_index(state)
    blue, _ = equilibrium_policies(sol)
    acts, probs = blue.at(a, k, p)
    s = np.full(acts.size, game.flat_index(a, k, p), dtype=np.int64)
    return _edge_counts(game, _Assignments(game), s, acts, probs)


def _stage(game: JointStateGraph, V: NDArray[np.float64], s: int):
    """Stage game at flat state s: red's rows, the position's actions, payoffs (rows, cols)."""
    gamma = game.model.discount
    a, k, p = game.split_index(s)
    rows = game.red_rows(k, a)
    cols = np.arange(game.act_ptr[p], game.act_ptr[p + 1])
    nxt = np.array([game.flat_index(a - (r != k), r, game.act_next[cols]) for r in rows])
    A = game.act_cost[cols, k][None, :] + gamma * V.ravel()[nxt]
    return a, k, p, rows, cols, nxt, A


def _tight_closure(sol: Any, tie_tol: float):
    """States reachable from the start through best-response rows and columns.

    Every equilibrium of a stage game mixes only best responses to the solve's strategies
    (the *tight* rows and columns), so these are the states whose derivatives can enter the
    start state's. Returns the sorted states and, per state with more tight rows or columns
    than the support, ``(s, k, tight rows, tight cols, next states, x, y)``.
    """
    game = sol.game
    V = sol.v
    s0 = game.flat_index(*game.start_state)
    seen = {s0}
    queue = [s0]
    loose = []
    term = game.terminal
    while queue:
        s = queue.pop()
        a, k, p, rows, cols, nxt, A = _stage(game, V, s)
        x = sol.red_strategy(a, k, p)[list(rows)]
        acts, probs = sol.blue_strategy(a, k, p)
        y = np.zeros(cols.size)
        np.add.at(y, acts - game.act_ptr[p], probs)
        tol = tie_tol * max(1.0, abs(float(V[a, k, p])))
        v = float(x @ A @ y)
        tr = (A @ y >= v - tol) | (x > SUPPORT_TOL)
        tc = (x @ A <= v + tol) | (y > SUPPORT_TOL)
        if _loose(A, x, y, tr, tc):
            loose.append((s, k, np.flatnonzero(tr), cols[tc], nxt[np.ix_(tr, tc)], x[tr], y[tc]))
        for t in np.unique(nxt[np.ix_(tr, tc)]).tolist():
            if game.split_index(t)[2] != term and t not in seen:
                seen.add(t)
                queue.append(t)
    return np.array(sorted(seen), dtype=np.int64), loose


def _loose(A: NDArray[np.float64], x: NDArray[np.float64], y: NDArray[np.float64],
           tr: NDArray[np.bool_], tc: NDArray[np.bool_]) -> bool:
    """Whether the stage game may have other equilibria than (x, y).

    Not loose: the best responses are exactly the supports, these have the same size q and
    the bordered (q + 1) matrix of the supports is non-singular (Shapley and Snow: then the
    equilibrium is unique, and stays so under small perturbations).
    """
    sx, sy = x > SUPPORT_TOL, y > SUPPORT_TOL
    q = int(sy.sum())
    if np.any(tr != sx) or np.any(tc != sy) or int(sx.sum()) != q:
        return True
    if q == 1:
        return False
    B = np.ones((q + 1, q + 1))
    B[:q, :q] = A[np.ix_(sx, sy)]
    B[q, q] = 0.0
    return bool(np.linalg.matrix_rank(B, tol=1e-9 * max(1.0, np.abs(B).max())) <= q)


def _saddle(A: NDArray[np.float64], B: NDArray[np.float64], x: NDArray[np.float64],
            y: NDArray[np.float64], d: float, tie_tol: float, scale: float) -> bool:
    """Whether (x, y) is a saddle point of B and of -B over the optimal sets of the game A.

    A, B: the stage game and its derivative on the tight rows and columns. The optimal sets
    (widened by the tie tolerance) are X* = {x in simplex: x A >= v - tol} (red maximises)
    and Y* = {y in simplex: A y <= v + tol}. Four small LPs check that x B y is constant
    (= d) over X* x {y} and over {x} x Y*, so that both one-sided derivatives are d.
    """
    from scipy.optimize import linprog

    v = float(x @ A @ y)
    tol = tie_tol * max(1.0, abs(v))
    m, n = A.shape
    for sign in (1.0, -1.0):
        rx = linprog(-sign * (B @ y), A_ub=-A.T, b_ub=-(v - tol) * np.ones(n),
                     A_eq=np.ones((1, m)), b_eq=[1.0], bounds=(0, None), method="highs")
        ry = linprog(sign * (x @ B), A_ub=A, b_ub=(v + tol) * np.ones(m),
                     A_eq=np.ones((1, n)), b_eq=[1.0], bounds=(0, None), method="highs")
        if rx.status != 0 or ry.status != 0:
            return False
        if -rx.fun > sign * d + scale or ry.fun < sign * d - scale:
            return False
    return True


def _count_matrix(game: JointStateGraph, asg: _Assignments, s: NDArray[np.int64],
                  act: NDArray[np.int64], w: NDArray[np.float64], rows: NDArray[np.int64],
                  n_rows: int) -> sp.csr_matrix:
    """Sparse (n_rows, E K): row ``rows[i]`` gets ``w_i n_{uv}(p_i, act_i)`` in (edge, k_i)."""
    K = game.num_graphs
    _, k, p = game.split_index(s)
    asg.need(p)
    eid, _ = _edge_ids(game.model)
    e = eid[game.positions[p], asg.targets[act, k]]
    M = e.shape[1]
    return sp.csr_matrix((np.repeat(w, M), (np.repeat(rows, M), (e * K + k[:, None]).ravel())),
                         shape=(n_rows, len(game.model.edges) * K))


def _derivatives(sol: Any, tie_tol: float):
    """Occupation measure, gradients at every closure state and the differentiability check.

    Returns ``(grad (E, K), d_gamma, ok (E, K), ok_gamma, n_loose)``: ``ok`` marks the weights
    along which the solve's equilibrium gradient is the two-sided derivative (the saddle-point
    test of ``docs/theory.md`` passes at every loose state of the closure).
    """
    game = sol.game
    model = game.model
    K, S = game.num_graphs, game.num_states
    gamma = model.discount
    EK = len(model.edges) * K
    blue, red = equilibrium_policies(sol)
    T, c = markov_chain(game, blue, red)
    C, loose = _tight_closure(sol, tie_tol)
    pos = np.full(S, -1, dtype=np.int64)
    pos[C] = np.arange(C.size)
    s0 = game.flat_index(*game.start_state)
    A = (sp.identity(C.size, format="csc") - gamma * T[C][:, C]).tocsc()
    try:
        lu = spla.splu(A)
    except RuntimeError as exc:
        raise AdgtError("sensitivity: the equilibrium chain does not reach the goal surely "
                        "(singular occupation system); use a discount < 1") from exc
    s_of = np.repeat(np.arange(S), np.diff(blue.ptr))
    on = (pos[s_of] >= 0) & (blue.prob > 0)
    asg = _Assignments(game)
    N = _count_matrix(game, asg, s_of[on], blue.act[on], blue.prob[on], pos[s_of[on]], C.size)
    J = np.zeros(S)
    J[C] = lu.solve(c[C])
    rhs = np.zeros(C.size)
    rhs[pos[s0]] = 1.0
    mu = lu.solve(rhs, trans="T")
    # gradients at every closure state (columns: the E K weights, then the discount)
    G = np.zeros((S, EK + 1))
    G[C] = lu.solve(np.column_stack([N.toarray(), T[C] @ J]))
    if not (np.all(np.isfinite(G)) and np.all(np.isfinite(mu))):
        raise AdgtError("sensitivity: the occupation system is singular; use a discount < 1")
    grad = np.asarray(N.T @ mu).ravel()
    d_gamma = float(mu @ (T[C] @ J))
    ok = np.ones(EK + 1, dtype=bool)
    used = on & (blue.prob > SUPPORT_TOL)
    k_of = game.split_index(s_of)[1]
    for kk in np.unique(k_of[used][asg.tied[blue.act[used], k_of[used]]]).tolist():
        ok[kk:EK:K] = False  # a tied assignment on the path: its graph's weights have kinks
    for s, k, rows, tcols, nxt, x, y in loose:
        sp_ = np.full(tcols.size, s, dtype=np.int64)
        n_c = _count_matrix(game, asg, sp_, tcols, np.ones(tcols.size),
                            np.arange(tcols.size), tcols.size).toarray()
        if asg.tied[tcols, k].any():
            ok[k:EK:K] = False
        Jn = np.where(game.split_index(nxt)[2] == game.terminal, 0.0, J[nxt])
        Bw = n_c[None, :, :] + gamma * G[nxt][..., :EK]  # (rows, cols, EK)
        Bg = (Jn + gamma * G[nxt][..., EK])[..., None]
        B = np.concatenate([Bw, Bg], axis=2)
        d = np.einsum("r,rcd,c->d", x, B, y)
        row = np.einsum("rcd,c->rd", B, y)
        col = np.einsum("r,rcd->cd", x, B)
        scale = 1e-6 * np.maximum(1.0, np.abs(d))
        good = np.all(np.abs(row - d) <= scale, axis=0) & np.all(np.abs(col - d) <= scale,
                                                                  axis=0)
        p = game.split_index(s)[2]
        A = _stage(game, sol.v, s)[-1][np.ix_(rows, np.searchsorted(
            np.arange(game.act_ptr[p], game.act_ptr[p + 1]), tcols))]
        for i in np.flatnonzero(~good & ok).tolist():
            good[i] = _saddle(A, B[..., i], x, y, d[i], tie_tol, scale[i])
        ok &= good
    return (grad.reshape(-1, K), d_gamma, ok[:EK].reshape(-1, K), bool(ok[EK]), len(loose))


# ---------------------------------------------------------------------- re-solving
def with_weight(model: Model, edge: tuple[Any, Any], graph: Any, weight: float) -> Model:
    """A copy of ``model`` with :math:`W^k` on one edge set to ``weight``.

    ``edge`` is ``(from, to)`` as node labels; a wait loop (``(u, u)``) made by ``wait_cost``
    becomes an explicit edge, so only that loop in that graph changes.

    Raises
    ------
    ModelError
        If the edge or graph is unknown, or the weight is invalid (as for a model file).
    """
    u, v = (model.node_index(x) for x in edge)
    k = model.graph_index(graph)
    hit = np.flatnonzero((model.edges[:, 0] == u) & (model.edges[:, 1] == v))
    if hit.size == 0:
        raise ModelError(f"edge {model.nodes[u]!r} -> {model.nodes[v]!r}: not an edge of "
                         f"model '{model.name}'")
    spec = model.to_dict()
    edges = [dict(e, weights=list(e["weights"])) for e in spec["edges"]]
    for e in edges:
        if model.node_index(e["from"]) == u and model.node_index(e["to"]) == v:
            e["weights"][k] = weight
            break
    else:
        w = [float(x) for x in model.weights[hit[0]]]
        w[k] = weight
        edges.append({"from": model.nodes[u], "to": model.nodes[v], "weights": w})
    return model.with_(edges=edges)


def _resolve(sol: Any, model: Model, tol: float) -> float:
    from .shapley import solve  # local: shapley sits beside this module's users

    res = solve(model, method=sol.method, solver=sol.solver, tol=tol, max_iter=sol.max_iter,
                reduce=sol.game.reduced)
    return res.value()


# ---------------------------------------------------------------------- entry point
def sensitivity(sol: Any, *, directional: bool | None = None, step: float = 1e-5,
                tie_tol: float | None = None) -> Sensitivity:
    """Exact gradient of the value with respect to every weight, the discount and the ammo.

    Parameters
    ----------
    sol : SolveResult
        A converged solve.
    directional : bool, optional
        Compute the one-sided derivatives :math:`D^\\pm` by re-solving the game twice per
        weight (with ``tol = min(sol.tol, 1e-10)``). Default (None): only for the weights
        where the equilibrium gradient is not proved to be the derivative. False: never.
    step : float
        Relative step h of the one-sided derivatives: :math:`h = step \\cdot \\max(1, W)`.
    tie_tol : float, optional
        Relative tolerance below which two payoffs of a stage game count as tied; default
        ``10 * sol.tol``.

    Returns
    -------
    Sensitivity

    Examples
    --------
    >>> import adgt
    >>> sens = adgt.sensitivity(adgt.solve(adgt.load_model("models/two-branches.yaml")))
    >>> sens.unique, round(float(sens.traversals.sum()), 6)
    (True, 2.0)
    """
    if not sol.converged:
        raise AdgtError("sensitivity: the solve did not converge; raise max_iter or tol")
    if not (isinstance(step, float | int) and 0 < step < 1):
        raise OptionError(f"step: must be a number in (0, 1), got {step!r}")
    if tie_tol is None:
        tie_tol = 10.0 * sol.tol
    if not (isinstance(tie_tol, float | int) and 0 <= tie_tol < 1):
        raise OptionError(f"tie_tol: must be a number in [0, 1), got {tie_tol!r}")
    if sol.model.is_typed:
        raise OptionError("sensitivity: the model has red.types (blue does not know red's "
                          "ammo); the derivatives are those of a full-information game")
    game = sol.game
    model = game.model
    grad, d_gamma, ok, ok_gamma, n_loose = _derivatives(sol, float(tie_tol))
    _, keep = _edge_ids(model)
    grad, ok = grad[keep], ok[keep]
    _, k0, p0 = game.start_state
    unique = bool(ok.all() and ok_gamma)
    sens: dict[str, Any] = dict(
        game=game, value=sol.value(), edges=model.edges[keep], weights=model.weights[keep],
        gradient=grad, traversals=grad.sum(axis=1), d_discount=d_gamma,
        ammo_values=sol.v[:, k0, p0].copy(), unique=unique, differentiable=ok,
        degenerate_states=n_loose, step=float(step))
    todo = ~ok if directional is None else np.full(ok.shape, bool(directional))
    if todo.any() or (directional is None and not ok_gamma) or directional:
        sens.update(_directional(sol, model.edges[keep], model.weights[keep], grad, d_gamma,
                                 todo, directional is not False, step))
    return Sensitivity(**sens)


def _directional(sol: Any, edges: NDArray[np.int64], weights: NDArray[np.float64],
                 grad: NDArray[np.float64], d_gamma: float, todo: NDArray[np.bool_],
                 do_gamma: bool, step: float) -> dict:
    """One-sided difference quotients for the weights ``todo`` (the others: the gradient)."""
    model = sol.game.model
    tol = min(sol.tol, 1e-10)
    base = _resolve(sol, model, tol)
    out = np.repeat(grad[..., None], 2, axis=2)
    for e, k in zip(*np.nonzero(todo), strict=True):
        u, v = edges[e]
        w = float(weights[e, k])
        h = step * max(1.0, w)
        lab, g = (model.nodes[u], model.nodes[v]), model.graphs[k]
        out[e, k, 1] = (_resolve(sol, with_weight(model, lab, g, w + h), tol) - base) / h
        if w - h >= 0:
            out[e, k, 0] = (base - _resolve(sol, with_weight(model, lab, g, w - h), tol)) / h
        else:  # a weight cannot go below 0: only the right derivative exists
            out[e, k, 0] = out[e, k, 1]
    res: dict[str, Any] = {"directional": out}
    if do_gamma:
        gamma = model.discount
        h = step * gamma
        lo = (base - _resolve(sol, model.with_(discount=gamma - h), tol)) / h
        hi = None
        if gamma + h <= 1.0:
            hi = (_resolve(sol, model.with_(discount=gamma + h), tol) - base) / h
        res["discount_directional"] = (float(lo), hi)
    return res
