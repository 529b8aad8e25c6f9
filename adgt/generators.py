"""Random game instances: the paper's modified Erdős–Rényi generator (Sec. V-B).

The construction, step by step (``random_model(num_nodes)`` with the defaults is exactly the
paper's):

1. Start from :math:`N_{max}` = ``num_nodes`` nodes; each ordered pair :math:`(i, j)`,
   :math:`i \\ne j`, is a directed edge with probability ``edge_probability`` (0.5).
2. The start node and the goal are the ordered pair ``(s, g)`` with the longest *unweighted*
   (hop) distance from ``s`` to ``g`` among the pairs where ``g`` is reachable from ``s``.
   **Tie rule**: among equally long pairs the first in row-major order wins, i.e. the smallest
   ``s`` (in the drawing order), then the smallest ``g``. A draw without any edge has no such
   pair and is redrawn from the same generator (with ``edge_probability = 0.5`` this happens
   with probability :math:`2^{-N_{max}(N_{max}-1)}`).
3. Nodes from which the goal cannot be reached are pruned, so :math:`N \\le N_{max}`.
   The surviving nodes are relabelled ``1..N`` keeping their drawing order, except that the
   start becomes node ``1`` and the goal node ``N`` (the paper's convention).
4. K = ``num_graphs`` graphs: on each non-loop edge, :math:`(W^1_{ij}, \\dots, W^K_{ij})` is a
   uniformly random permutation of ``weights`` ({2, 4, 8}); with fewer graphs than weights it is
   the first K entries of such a permutation. Edges leaving the goal are left out (moving off
   the goal is dominated, so they never matter; ``verbatim=True`` writes them). Every
   non-goal node has a self-loop of weight 1 (waiting) and the goal a self-loop of weight 0.
5. Red's action graph is complete, red has ``ammo`` (6) ammo, the ``robots`` (1) blue robots all
   start at node 1 on graph ``g1``; ``discount`` is ``"auto"`` (:math:`1 - 10^{-9}`).

Reproducibility. ``seed`` is an ``int``, a :class:`numpy.random.Generator` or ``None``
(normalised by :func:`numpy.random.default_rng`). Every random number is drawn with
:meth:`numpy.random.Generator.random` (53-bit doubles from PCG64, whose stream is fixed by
NumPy's bit-generator policy and identical on every platform); permutations are the stable
argsort of such doubles rather than :meth:`~numpy.random.Generator.permutation`, whose
algorithm NumPy does not promise to keep. The draws are, in order: the
:math:`N_{max} \\times N_{max}` edge matrix (row-major; redrawn while empty), then one row of
``len(weights)`` doubles per surviving non-loop edge, edges in row-major order of their
final labels.

``verbatim=True`` writes the drawn graph as it is: the edges leaving the goal and the nodes
that cannot reach it (labels ``N+1..N_max`` in drawing order, with their edges) are written
too, with ``prune_unreachable: true``. Their weights are drawn *after* those of the other
edges, so loading the verbatim specification (which drops the goal's out-edges and prunes the
nodes, see ``docs/models.md``) gives exactly the model of ``verbatim=False``.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from .errors import OptionError
from .model import Model

__all__ = ["random_model", "random_spec", "grid_spec", "grid_model", "PAPER_WEIGHTS",
           "MAX_REDRAWS"]

#: The paper's edge weights: each non-loop edge gets a random permutation of these.
PAPER_WEIGHTS: tuple[float, ...] = (2, 4, 8)
#: Draws of the edge matrix tried before giving up on a graph without any edge.
MAX_REDRAWS = 1000


def _hop_distances(adj: NDArray[np.bool_]) -> NDArray[np.int64]:
    """All-pairs unweighted distances (a breadth-first search per source, ``scipy``); -1
    where unreachable."""
    import scipy.sparse as sp  # here: scipy takes about 0.25 s to import
    from scipy.sparse.csgraph import shortest_path

    d = shortest_path(sp.csr_matrix(adj), method="D", directed=True, unweighted=True)
    return np.where(np.isinf(d), -1, d).astype(np.int64)


def _check(num_nodes, edge_probability, weights, num_graphs) -> tuple[float, ...]:
    if not isinstance(num_nodes, numbers.Integral) or isinstance(num_nodes, bool) \
            or num_nodes < 2:
        raise OptionError(f"num_nodes: must be an integer >= 2, got {num_nodes!r}")
    if isinstance(edge_probability, bool) or not isinstance(edge_probability, numbers.Real) \
            or not 0 < edge_probability <= 1:
        raise OptionError(f"edge_probability: must be a number in (0, 1], "
                          f"got {edge_probability!r}")
    if isinstance(weights, str | bytes) or not isinstance(weights, Sequence) or not weights:
        raise OptionError(f"weights: must be a non-empty sequence of numbers, got {weights!r}")
    ws = []
    for w in weights:
        if isinstance(w, bool) or not isinstance(w, numbers.Real) or not math.isfinite(w) \
                or w <= 0:
            raise OptionError(f"weights: every weight must be a finite number > 0, got {w!r}")
        ws.append(int(w) if float(w).is_integer() else float(w))
    if not isinstance(num_graphs, numbers.Integral) or isinstance(num_graphs, bool) \
            or not 1 <= num_graphs <= len(ws):
        raise OptionError(f"num_graphs: must be an integer in [1, {len(ws)}] (at most one graph "
                          f"per weight in weights), got {num_graphs!r}")
    return tuple(ws)


def random_spec(num_nodes: int, *, seed: int | np.random.Generator | None = None,
                edge_probability: float = 0.5,
                weights: Sequence[float] = PAPER_WEIGHTS, num_graphs: int = 3,
                ammo: int = 6, robots: int = 1, discount: float | str = "auto",
                name: str | None = None, verbatim: bool = False) -> dict:
    """The YAML specification of a random instance.

    Takes the parameters of :func:`random_model` (which validates the result into a
    :class:`~adgt.model.Model`), and ``verbatim``: also write the edges leaving the goal and
    the nodes that cannot reach it (see the module notes); the loaded model is the same.

    Returns
    -------
    dict
        A specification ready for :meth:`Model.from_dict <adgt.model.Model.from_dict>` or
        ``yaml.safe_dump``.

    Raises
    ------
    OptionError
        For a generator parameter out of range (the message names it).
    """
    ws = _check(num_nodes, edge_probability, weights, num_graphs)
    rng = np.random.default_rng(seed)
    n0 = int(num_nodes)
    for _ in range(MAX_REDRAWS):
        adj = rng.random((n0, n0)) < edge_probability
        np.fill_diagonal(adj, False)
        if adj.any():
            break
    else:  # pragma: no cover - needs edge_probability ~ 0
        raise OptionError(f"edge_probability: {edge_probability!r} gave no edge in "
                          f"{MAX_REDRAWS} draws of {n0} nodes")
    dist = _hop_distances(adj)
    flat = int(np.argmax(dist))  # first maximum in row-major order: the tie rule
    start, goal = divmod(flat, n0)
    keep = np.flatnonzero(dist[:, goal] >= 0)  # nodes that can reach the goal
    middle = [int(i) for i in keep if i not in (start, goal)]
    order = [start, *middle, goal]  # old index of new label 1..N
    label = {old: new + 1 for new, old in enumerate(order)}
    # moving off the goal is dominated (the model drops such edges): not written by default;
    # node order[t] has label t + 1, so the edges come out sorted by (from, to) labels
    kept = adj[np.ix_(order, order)]
    kept[-1] = False  # the goal's row
    edge_list = [(i + 1, j + 1) for i, j in zip(*(a.tolist() for a in np.nonzero(kept)),
                                                strict=True)]
    extra: list[tuple[int, int]] = []
    if verbatim:
        for i in range(n0):
            if i not in label:
                label[i] = len(label) + 1
        new_label = np.array([label[i] for i in range(n0)], dtype=np.int64)
        outside = np.ones(n0, dtype=bool)
        outside[order] = False
        more = adj & (outside[:, None] | outside[None, :])
        more[goal] = adj[goal]
        a, b = (new_label[x] for x in np.nonzero(more))
        pick = np.lexsort((b, a))
        extra = list(zip(a[pick].tolist(), b[pick].tolist(), strict=True))
    keys = rng.random((len(edge_list), len(ws)))
    perm = np.argsort(keys, axis=1, kind="stable")[:, :num_graphs]
    if extra:  # drawn after the others: the loaded model is that of verbatim=False
        keys = rng.random((len(extra), len(ws)))
        perm = np.concatenate([perm, np.argsort(keys, axis=1, kind="stable")[:, :num_graphs]])
    warr = np.asarray(ws, dtype=object)
    edges = sorted(({"from": u, "to": v, "weights": [warr[c] for c in row]}
                    for (u, v), row in zip(edge_list + extra, perm.tolist(), strict=True)),
                   key=lambda e: (e["from"], e["to"]))
    if name is None:
        name = f"random-n{n0}" + (f"-seed{seed}" if isinstance(seed, numbers.Integral) else "")
    spec = {
        "name": name,
        "description": (f"Modified Erdos-Renyi instance (N_max = {n0}, p = {edge_probability}, "
                        f"weights {list(ws)}): {len(order)} nodes, {len(edge_list)} edges"
                        + (f" ({len(extra)} more written verbatim)" if verbatim else "")),
        "goal": len(order),
        "graphs": [f"g{k + 1}" for k in range(num_graphs)],
        "edges": edges,
        "wait_cost": 1,
        "red": {"ammo": ammo, "moves": "complete"},
        "robots": robots,
        "start": {"positions": [1], "graph": "g1"},
        "discount": discount,
    }
    if verbatim:
        spec["prune_unreachable"] = True
    return spec


def random_model(num_nodes: int, *, seed: int | np.random.Generator | None = None,
                 edge_probability: float = 0.5,
                 weights: Sequence[float] = PAPER_WEIGHTS, num_graphs: int = 3,
                 ammo: int = 6, robots: int = 1, discount: float | str = "auto",
                 name: str | None = None, verbatim: bool = False) -> Model:
    """A random game instance from the paper's modified Erdős–Rényi model.

    Parameters
    ----------
    num_nodes : int
        :math:`N_{max} \\ge 2`, the number of nodes before pruning.
    seed : int, numpy.random.Generator or None
        Source of randomness (see the module notes on reproducibility).
    edge_probability : float
        Probability in (0, 1] that an ordered pair of distinct nodes is an edge.
    weights : sequence of float
        Weights permuted over the graphs on each non-loop edge.
    num_graphs : int
        K, at most ``len(weights)``.
    ammo, robots : int
        Red's ammo and the number of blue robots.
    discount : float or "auto"
        The discount factor.
    name : str, optional
        Model name; default ``random-n<num_nodes>-seed<seed>``.
    verbatim : bool
        Write the draw as it is (goal out-edges, unreachable nodes); the model is the same.

    Returns
    -------
    Model
        Nodes ``1..N`` with start 1 and goal N (N <= num_nodes).

    Raises
    ------
    OptionError
        For a parameter out of range (the message names it).
    ModelError
        If ``ammo``, ``robots`` or ``discount`` are invalid for a model.

    Notes
    -----
    The start/goal tie rule and the order of the random draws are described in the module
    docstring; together they make an instance a function of ``(num_nodes, seed, parameters)``.

    Examples
    --------
    >>> m = random_model(6, seed=1)
    >>> m.nodes[0], m.nodes[m.goal] == m.num_nodes, m.graphs
    (1, True, ('g1', 'g2', 'g3'))
    """
    spec = random_spec(num_nodes, seed=seed, edge_probability=edge_probability,
                       weights=weights, num_graphs=num_graphs, ammo=ammo, robots=robots,
                       discount=discount, name=name, verbatim=verbatim)
    return Model.from_dict(spec)


def _check_int(name: str, value, lo: int) -> int:
    if not isinstance(value, numbers.Integral) or isinstance(value, bool) or value < lo:
        raise OptionError(f"{name}: must be an integer >= {lo}, got {value!r}")
    return int(value)


def grid_spec(rows: int, cols: int, *, seed: int | np.random.Generator | None = None,
              weights: Sequence[float] = PAPER_WEIGHTS, num_graphs: int = 3, ammo: int = 2,
              robots: int = 1, wait_cost: float = 1, discount: float | str = "auto",
              name: str | None = None) -> dict:
    """The YAML specification of a road network: a ``rows`` x ``cols`` grid of two-way roads.

    Nodes are ``1..rows*cols`` in row-major order; the start is node 1 (a corner) and the goal
    node ``rows*cols`` (the opposite corner; roads out of it are not written, moving off the
    goal being dominated). Every road (both directions alike) belongs to one
    of K weight classes, drawn uniformly and independently with one
    :meth:`numpy.random.Generator.random` double per road (roads in row-major order of their
    lower end, the road to the right before the road down). A road of class c weighs
    ``weights[(c + k) % K]`` in graph k (the first K weights, cyclically shifted): each
    graph makes a different class of roads cheap, and red's graph switches (the complete
    action graph) re-route blue. Every node but the goal can wait at ``wait_cost``.

    Parameters
    ----------
    rows, cols : int
        Grid size, ``rows * cols >= 2``.
    seed : int, numpy.random.Generator or None
        Source of randomness.
    weights : sequence of float
        At least ``num_graphs`` weights > 0; the first K are used.
    num_graphs : int
        K, the number of weight classes and graphs.
    ammo, robots, wait_cost, discount, name
        As in the YAML schema (default name ``grid-<rows>x<cols>-seed<seed>``).

    Returns
    -------
    dict
        A specification for :meth:`Model.from_dict <adgt.model.Model.from_dict>`.

    Examples
    --------
    >>> spec = grid_spec(2, 3, seed=0, num_graphs=2)
    >>> len(spec["edges"]), spec["goal"]
    (12, 6)
    """
    rows, cols = _check_int("rows", rows, 1), _check_int("cols", cols, 1)
    if rows * cols < 2:
        raise OptionError(f"rows, cols: the grid needs at least 2 nodes, got {rows}x{cols}")
    ws = _check(2, 0.5, weights, num_graphs)[:num_graphs]
    rng = np.random.default_rng(seed)
    roads = []
    for r in range(rows):
        for c in range(cols):
            u = r * cols + c + 1
            if c + 1 < cols:
                roads.append((u, u + 1))
            if r + 1 < rows:
                roads.append((u, u + cols))
    classes = np.minimum((rng.random(len(roads)) * num_graphs).astype(np.int64), num_graphs - 1)
    edges = []
    for (u, v), cls in zip(roads, classes.tolist(), strict=True):
        w = [ws[(cls + k) % num_graphs] for k in range(num_graphs)]
        edges.append({"from": u, "to": v, "weights": w})
        if v != rows * cols:  # moving off the goal is dominated: not written
            edges.append({"from": v, "to": u, "weights": list(w)})
    if name is None:
        name = f"grid-{rows}x{cols}" + (f"-seed{seed}" if isinstance(seed, numbers.Integral)
                                        else "")
    return {
        "name": name,
        "description": (f"Road grid {rows}x{cols}: {len(roads)} two-way roads in "
                        f"{num_graphs} weight classes {list(ws)}"),
        "goal": rows * cols,
        "graphs": [f"g{k + 1}" for k in range(num_graphs)],
        "edges": edges,
        "wait_cost": wait_cost,
        "red": {"ammo": ammo, "moves": "complete"},
        "robots": robots,
        "start": {"positions": [1], "graph": "g1"},
        "discount": discount,
    }


def grid_model(rows: int, cols: int, **options) -> Model:
    """The road-network model of :func:`grid_spec` (same parameters), validated."""
    return Model.from_dict(grid_spec(rows, cols, **options))
