"""Shortest paths, security strategies and the value bounds of the paper.

Notation (paper, Sec. III): :math:`d_G(i, N)` is the weighted distance to the goal on graph G,
:math:`\\bar W = \\max_k W^k` the worst-case graph. For a joint position p of M robots on
graph k, distances add over robots: :math:`D_k(p) = \\sum_m d_{G^k}(p_m, N)`.

* Blue security bound (eq. (7)):
  :math:`\\bar J(p, k) = \\min_{p^+} C_k(p, p^+) + D_{\\bar G}(p^+)`.
* Red security bound (eq. (10)):
  :math:`\\underline J(p, k, \\alpha) = \\max_{k^+ \\in A_{red}} \\min_{p^+} C_k(p, p^+) +
  \\gamma^{N'-1} D_{k^+}(p^+)`, with N' the number of nodes of the graph it is computed on
  (the joint graph when M > 1).
* Ammo-0 values: with no ammo the graph never changes, so
  :math:`V(p, k, 0) = \\sum_m d^\\gamma_k(p_m)`, the robots' *discounted* shortest path costs,
  computed exactly by policy iteration (exact for every gamma, also when waiting forever beats
  reaching the goal).
"""

from __future__ import annotations

import warnings

import networkx as nx
import numpy as np
from numpy.typing import NDArray

from ._segments import segment_min
from .errors import ModelWarning
from .model import Model
from .state_space import JointStateGraph, count_joint_positions

__all__ = [
    "shortest_distances",
    "discounted_distances",
    "upper_bound",
    "lower_bound",
    "ammo_zero_values",
    "worst_case_distances",
    "check_discount",
    "discount_condition",
    "red_security_exponent",
    "red_security_scores",
]


def shortest_distances(model: Model, W: NDArray[np.float64]) -> NDArray[np.float64]:
    """Undiscounted distance :math:`d_G(i, N)` of every node to the goal (networkx Dijkstra).

    Parameters
    ----------
    model : Model
    W : ndarray, shape (N, N) or (E,)
        Weights of the graph (``inf`` where there is no edge), e.g. ``model.W[k]``, or one
        weight per edge of ``model.edges``, e.g. ``model.weights[:, k]`` (what this module
        passes: no dense matrix is built).
    """
    G = model.digraph(W).reverse(copy=False)
    dist = nx.single_source_dijkstra_path_length(G, model.goal, weight="weight")
    d = np.full(model.num_nodes, np.inf)
    nodes = np.fromiter(dist.keys(), dtype=np.int64, count=len(dist))
    d[nodes] = np.fromiter(dist.values(), dtype=np.float64, count=len(dist))
    return d


def discounted_distances(model: Model, k: int, gamma: float | None = None) -> NDArray[np.float64]:
    """Exact discounted shortest-path cost :math:`d^\\gamma_{G^k}(i)` for one robot on graph k.

    The fixed point of :math:`d_i = \\min_j W^k_{ij} + \\gamma d_j`, :math:`d_N = 0`, found by
    policy iteration started from the undiscounted shortest-path tree (finite, exact).

    Notes
    -----
    Everything runs over the edges (no (N, N) matrix): a policy is one edge per node, its
    values solve the system :math:`(I - \\gamma P) d = c` (:func:`_policy_values`: a
    substitution along the policy, or SuperLU), and the improvement step is a minimum per
    node over its out-edges (ties to the lowest next node, as a row-wise ``argmin`` over a
    dense matrix would).
    """
    gamma = model.discount if gamma is None else gamma
    n, goal = model.num_nodes, model.goal
    w = model.weights[:, k]
    d0 = shortest_distances(model, w)
    if gamma >= 1.0:
        return d0
    edges = model.edges
    # initial policy: the first edge (in edge order) on a shortest path, other than waiting
    # where the node can move
    ptr, by_tail = model.out_edges
    t0, h0 = edges[by_tail, 0], edges[by_tail, 1]
    q0 = w[by_tail] + d0[h0]
    moving = np.where(h0 != t0, q0, np.inf)
    can_move = np.isfinite(segment_min(moving, ptr))
    init = by_tail[_first_min(np.where(can_move[t0], moving, q0), t0, n)[1]]
    order = np.lexsort((edges[:, 1], edges[:, 0]))
    where = np.empty_like(order)
    where[order] = np.arange(order.size)
    tail, head, w = edges[order, 0], edges[order, 1], w[order]  # ties to the lowest head
    off_goal = tail != goal
    loop = ~off_goal & (head == goal)
    policy = where[init]  # an edge (in the sorted order) per node
    policy[goal] = np.flatnonzero(loop)[0]
    for _ in range(10 * n + 10):
        c = w[policy].copy()
        c[goal] = 0.0
        d = _policy_values(head[policy], c, gamma, goal)
        q = np.where(off_goal, w + gamma * d[head], np.where(loop, 0.0, np.inf))
        best, arg = _first_min(q, tail, n)
        current = q[policy]
        # switch on any improvement beyond a few units of round-off: the values are only
        # candidates (adgt.certify proves or rejects them), but a coarse tolerance would leave
        # a strictly better path unused (e.g. 11.0000000000055 against 2 + 10 * 0.9)
        improve = best < current - 1e-15 * np.abs(current)
        if not improve.any():
            return d
        policy = np.where(improve, arg, policy)
    return d  # round-off cycling between near-equal policies: d is still a fine candidate


def _policy_values(nxt: NDArray[np.int64], c: NDArray[np.float64], gamma: float,
                   goal: int) -> NDArray[np.float64]:
    """Solve :math:`d_i = c_i + \\gamma d_{nxt(i)}`, :math:`d_{goal} = 0`: the values of a
    policy that moves node i to ``nxt[i]`` (``gamma < 1``).

    The system :math:`(I - \\gamma P) d = c` of a functional graph. Where its nodes lead to
    the goal or to a node that waits and that no other node enters (the usual case), it is
    triangular with a unit diagonal up to the waiting rows (diagonal :math:`1 - \\gamma`),
    and partial pivoting keeps every diagonal pivot: the substitution along the policy,
    :math:`d = c / (1 - \\gamma)` at a waiting node, then :math:`c_i + \\gamma d_{nxt(i)}`
    back from the ends, gives SuperLU's bits (tests/test_bounds.py compares them on chains,
    trees and stars of up to 200 nodes, relabelled at random, and on the models), without
    importing scipy (about 0.25 s). Otherwise (a cycle of two or more nodes, or a node
    entering a waiting one, where the pivots may change) the system goes to SuperLU
    (``scipy.sparse.linalg.spsolve``).
    """
    n = nxt.size
    node = np.arange(n)
    waits = nxt == node
    waits[goal] = False
    moves = ~waits & (node != goal)
    entered = np.zeros(n, dtype=bool)
    entered[nxt[moves]] = True
    if not (entered & waits).any():
        d = np.empty(n)
        d[goal] = c[goal]
        d[waits] = c[waits] / (1.0 - gamma)
        # each moving node once, after its successor: a breadth-first pass back from the ends
        order = np.flatnonzero(moves)
        order = order[np.argsort(nxt[order], kind="stable")]
        first = np.searchsorted(nxt[order], node, side="left")
        last = np.searchsorted(nxt[order], node, side="right")
        frontier = np.flatnonzero(~moves)
        count = frontier.size
        while frontier.size:
            lo, hi = first[frontier], last[frontier]
            sizes = hi - lo
            if not sizes.any():
                break
            frontier = order[np.repeat(lo - np.cumsum(sizes) + sizes, sizes)
                             + np.arange(sizes.sum())]
            d[frontier] = c[frontier] + gamma * d[nxt[frontier]]
            count += frontier.size
        if count == n:
            return d
    import scipy.sparse as sp  # here: scipy takes about 0.25 s to import
    import scipy.sparse.linalg as spla

    rows = node
    keep = node != goal  # the goal's row of the system is d_N = 0
    # I - gamma P: duplicates add up, so a waiting node's diagonal is 1 - gamma
    A = sp.csc_matrix((np.r_[np.ones(n), np.full(n - 1, -gamma)],
                       (np.r_[rows, rows[keep]], np.r_[rows, nxt[keep]])), shape=(n, n))
    return spla.spsolve(A, c)


def _first_min(q: NDArray[np.float64], tail: NDArray[np.int64], n: int
               ) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """Per node (edges grouped by ``tail``, every node with an edge): the minimum of ``q``
    over its edges and the first edge reaching it."""
    best = np.full(n, np.inf)
    np.minimum.at(best, tail, q)
    at = np.flatnonzero(q == best[tail])
    return best, at[np.r_[True, tail[at[1:]] != tail[at[:-1]]]]


def worst_case_distances(model: Model) -> NDArray[np.float64]:
    """:math:`d_{\\bar G}(i, N)`: distances on the worst-case graph :math:`\\bar W`."""
    return shortest_distances(model, model.weights.max(axis=1))


def upper_bound(game: JointStateGraph) -> NDArray[np.float64]:
    """Blue security bound :math:`\\bar J(p, k)` for every graph k and joint position p.

    Returns an array of shape (K, P); it does not depend on ammo. It is a super-solution of
    the Shapley operator (``T(J_upper) <= J_upper``), so value iteration may start from it.
    """
    model = game.model
    Dbar = worst_case_distances(model)[game.positions].sum(axis=1)  # (P,)
    out = np.empty((model.num_graphs, game.num_positions))
    for p0, p1, a0, a1, seg in _action_chunks(game):
        cont = Dbar[game.act_next[a0:a1]]
        for k in range(model.num_graphs):
            out[k, p0:p1] = segment_min(game.act_cost[a0:a1, k] + cont, seg)
    out[:, game.terminal] = 0.0
    return out


#: Joint actions per chunk of the bounds' minima over actions (temporaries of 8 bytes each).
_CHUNK = 1 << 20


def _action_chunks(game: JointStateGraph):
    """Consecutive position ranges ``(p0, p1)`` of about :data:`_CHUNK` joint actions, with
    their actions ``a0:a1`` and the segment pointer ``seg`` of the positions' actions there."""
    ptr, P = game.act_ptr, game.num_positions
    p0 = 0
    while p0 < P:
        p1 = min(max(int(np.searchsorted(ptr, ptr[p0] + _CHUNK, side="right")) - 1, p0 + 1), P)
        a0, a1 = int(ptr[p0]), int(ptr[p1])
        yield p0, p1, a0, a1, ptr[p0:p1 + 1] - a0
        p0 = p1


def red_security_exponent(game: JointStateGraph) -> int:
    """The exponent :math:`N' - 1` of the red security bound's discount :math:`\\gamma^{N'-1}`.

    The paper (eq. (10)) takes N, the number of nodes of the graph the game
    is played on: for M robots the joint graph, whose nodes are all C(N+M-1, M) multisets of
    N nodes for indistinguishable robots and all N**M tuples otherwise. Positions that cannot
    be reached from the start are nodes of that graph too, so they count (a path from the
    start never visits them, which only makes the bound more conservative).

    Examples
    --------
    >>> from adgt import JointStateGraph, load_model
    >>> red_security_exponent(JointStateGraph.from_model(load_model("models/two-branches.yaml")))
    3
    """
    model = game.model
    return count_joint_positions(model.num_nodes, model.robots, game.reduced) - 1


def red_security_scores(game: JointStateGraph) -> NDArray[np.float64]:
    """Red's security scores :math:`\\min_{p^+} C_k(p, p^+) + \\gamma^{N'-1} D_{k^+}(p^+)`.

    The inner minimum of the paper's eq. (10), for every current graph k,
    next graph :math:`k^+` and joint position p: ``scores[k, k_next, p]``, shape (K, K, P).
    Red's security strategy picks a maximiser over its moves
    (:func:`adgt.policy.red_security_policy`) and the maximum is the bound
    :math:`\\underline J` (:func:`lower_bound`); N' - 1 is :func:`red_security_exponent`.
    """
    model = game.model
    K, P = model.num_graphs, game.num_positions
    factor = model.discount ** red_security_exponent(game)
    D = np.stack([shortest_distances(model, model.weights[:, k])[game.positions].sum(axis=1)
                  for k in range(K)])  # (K, P)
    scores = np.empty((K, K, P))
    for p0, p1, a0, a1, seg in _action_chunks(game):
        nxt = game.act_next[a0:a1]
        for kp in range(K):
            cont = factor * D[kp][nxt]
            for k in range(K):
                scores[k, kp, p0:p1] = segment_min(game.act_cost[a0:a1, k] + cont, seg)
    return scores


def lower_bound(game: JointStateGraph) -> NDArray[np.float64]:
    """Red security bound :math:`\\underline J(p, k, \\alpha)`, shape (ammo + 1, K, P).

    The maximum of :func:`red_security_scores` over red's moves :math:`k^+` with ammo
    :math:`\\alpha` (only k itself without ammo), with :math:`\\gamma^{N'-1}` and N' the number
    of nodes of the joint graph that is solved (:func:`red_security_exponent`).
    Valid (:math:`\\underline J \\le V`) under the paper's discount condition.
    """
    inner = red_security_scores(game)
    K, P = game.model.num_graphs, game.num_positions
    out = np.empty((game.num_ammo, K, P))
    for a in range(game.num_ammo):
        for k in range(K):
            rows = list(game.red_rows(k, a))
            out[a, k] = inner[k, rows, :].max(axis=0)
    out[:, :, game.terminal] = 0.0
    return out


def discount_condition(model: Model) -> tuple[bool, float]:
    """Check the paper's condition :math:`\\gamma \\ge 1 - C_{min}/d_{max}` on the joint graph.

    :math:`d_{max}` is the largest distance to the goal on the worst-case graph
    :math:`\\bar W`. For M robots the joint graph has :math:`C'_{min} = C_{min}` and
    :math:`d'_{max} = M\\,d_{max}`.

    Returns
    -------
    holds : bool
        Whether the model's discount meets the condition.
    threshold : float
        :math:`1 - C_{min}/d'_{max}` (0 when every distance is 0).
    """
    d = worst_case_distances(model)
    d_max = float(np.max(d)) * model.robots
    if d_max <= 0:
        return True, 0.0
    threshold = 1.0 - model.C_min / d_max
    return bool(model.discount >= threshold), threshold


def check_discount(model: Model) -> None:
    """Warn (:class:`~adgt.errors.ModelWarning`) when the discount condition of the paper
    fails (:func:`discount_condition`; never for :math:`\\gamma = 1`)."""
    if model.discount >= 1.0:
        return
    holds, threshold = discount_condition(model)
    if not holds:
        warnings.warn(
            f"discount: gamma = {model.discount!r} < 1 - C_min/d_max = {threshold:.12g}; "
            "the lower bound J_lower and the guarantee that blue reaches the goal "
            "(Theorems 2 and 3) may not hold",
            ModelWarning,
            stacklevel=2,
        )


def ammo_zero_values(game: JointStateGraph) -> NDArray[np.float64]:
    """Exact values with no ammo: :math:`V(p, k, 0) = \\sum_m d^\\gamma_k(p_m)`, shape (K, P)."""
    model = game.model
    return np.stack([discounted_distances(model, k)[game.positions].sum(axis=1)
                     for k in range(model.num_graphs)])
