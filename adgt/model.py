"""The validated scenario model of the adversarial graph-traversal game.

A :class:`Model` is the paper's tuple: a node set :math:`\\mathcal V` with goal :math:`N`, an
edge set :math:`\\mathcal E`, K weight matrices :math:`W^1..W^K` (one per graph), red's action
graph :math:`\\mathcal G^{red}`, red's ammo :math:`\\bar\\alpha`, M robots with their start
positions, the start graph and the discount :math:`\\gamma`.

Models are immutable and always valid: every constructor goes through :func:`Model.from_dict`,
which collects *every* problem of a specification and raises one :class:`~adgt.errors.ModelError`
whose lines each name the field (``edges[2].weights: ...``). Use :meth:`Model.with_` to derive
variants for sensitivity studies.
"""

from __future__ import annotations

import difflib
import warnings
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import networkx as nx
import numpy as np
from numpy.typing import NDArray

from ._values import finite, fmt, is_int, is_label, key_name, num_hint, unknown_keys
from .errors import ModelError, ModelWarning

__all__ = ["Model", "Node", "RedType", "AUTO_DISCOUNT", "PRIOR_SUM_TOL"]

Node = int | str
#: The paper's choice for ``discount: auto``: gamma = 1 - 1e-9.
AUTO_DISCOUNT = 1.0 - 1e-9

_TOP_KEYS = ("name", "description", "goal", "graphs", "edges", "wait_cost", "red", "robots",
             "start", "discount", "prune_unreachable", "nodes")
_REQUIRED = ("name", "goal", "graphs", "edges", "red")
_EDGE_KEYS = ("from", "to", "weights")
_RED_KEYS = ("ammo", "moves", "types")
_TYPE_KEYS = ("name", "probability", "ammo", "moves")
#: How far the probabilities of ``red.types`` may sum away from 1.
PRIOR_SUM_TOL = 1e-9
_START_KEYS = ("positions", "graph")


#: Largest number of robots a model may declare (the joint state space explodes long before).
MAX_ROBOTS = 10_000
#: Largest value a game may reach (sums of weights over robots and steps stay below it).
MAX_VALUE = 1e306
#: Smallest positive weight: below it products underflow to subnormal numbers.
MIN_WEIGHT = 1e-300


@dataclass(frozen=True)
class RedType:
    """One of red's private types: its prior probability, initial ammo and action graph.

    Attributes
    ----------
    name : str
        The type's name (``red.types[i].name``).
    probability : float
        Its prior probability :math:`b_0(\\theta) > 0`.
    ammo : int
        Its initial ammo :math:`\\bar\\alpha_\\theta`.
    moves : tuple of tuple of int
        Its action graph, as :attr:`Model.red_moves`.
    """

    name: str
    probability: float
    ammo: int
    moves: tuple[tuple[int, ...], ...]


@dataclass(frozen=True, eq=False)
class Model:
    """A validated adversarial graph-traversal game.

    Build one with :meth:`from_dict` (the YAML schema, see ``docs/models.md``) or
    :func:`adgt.load_model`; do not call the constructor directly.

    Attributes
    ----------
    name, description : str
        Identification.
    nodes : tuple of Node
        Node labels; index ``i`` in every array refers to ``nodes[i]``.
    goal : int
        Index of the goal node :math:`N`.
    graphs : tuple of str
        Names of the K weight sets :math:`G^1..G^K`.
    edges : ndarray, shape (E, 2)
        Directed edges as node indices, self-loops (waiting, the goal's zero loop) included.
    weights : ndarray, shape (E, K)
        ``weights[e, k]`` is :math:`W^k` on edge ``e``.
    red_moves : tuple of tuple of int
        ``red_moves[k]``: graphs red may pick next when the current graph is ``k`` (with ammo);
        always contains ``k`` itself. With ``red.types``, the union of the types' moves.
    ammo : int
        Red's initial ammo :math:`\\bar\\alpha`. With ``red.types``, the largest type's.
    red_types : tuple of RedType
        Red's private types (``red.types``), empty for the full-information game: blue knows
        only their prior (:mod:`adgt.bayes`).
    robots : int
        Number of blue robots M.
    start_positions : tuple of int
        Start node index of each robot.
    start_graph : int
        Index of the start graph.
    discount : float
        The discount factor :math:`\\gamma \\in (0, 1]`.
    dropped_goal_edges : tuple of int
        Indices into the specification's ``edges`` of the edges leaving the goal: accepted and
        dropped, since moving off the goal is a dominated action (``docs/theory.md``).
    pruned_nodes : tuple of Node
        Labels of the nodes that could not reach the goal, removed with their edges because the
        specification set ``prune_unreachable: true`` (empty otherwise).
    """

    name: str
    nodes: tuple[Node, ...]
    goal: int
    graphs: tuple[str, ...]
    edges: NDArray[np.int64] = field(repr=False)
    weights: NDArray[np.float64] = field(repr=False)
    red_moves: tuple[tuple[int, ...], ...]
    ammo: int
    robots: int
    start_positions: tuple[int, ...]
    start_graph: int
    discount: float
    description: str = ""
    spec: dict = field(default_factory=dict, repr=False)
    dropped_goal_edges: tuple[int, ...] = ()
    pruned_nodes: tuple[Node, ...] = ()
    red_types: tuple[RedType, ...] = ()

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_dict(cls, spec: Mapping[str, Any], *, source: str | None = None) -> Model:
        """Validate a model specification (the parsed YAML document) and build the model.

        Raises
        ------
        ModelError
            Listing every problem found, one line each, each naming its field.
        """
        problems: list[str] = []
        model = _build(spec, problems)
        if problems or model is None:
            raise ModelError(problems or ["model: invalid"], source=source)
        return model

    def with_(self, **overrides: Any) -> Model:
        """Return a copy with some YAML keys overridden, validated like a new model.

        Keys are those of the YAML schema plus shortcuts: ``ammo`` (= ``red.ammo``),
        ``moves`` (= ``red.moves``), ``start_graph`` (= ``start.graph``), ``positions``
        (= ``start.positions``) and ``weight_scale`` (multiplies every weight and the wait cost).
        When ``robots`` changes and every robot started on one node, they all start there.

        Examples
        --------
        >>> m = Model.from_dict({"name": "e", "goal": 2, "graphs": ["a"],
        ...     "edges": [{"from": 1, "to": 2, "weights": [3]}], "red": {"ammo": 0},
        ...     "start": {"positions": [1]}})
        >>> m.with_(robots=2).start_positions
        (0, 0)
        >>> float(m.with_(ammo=1, weight_scale=2).W[0, 0, 1])
        6.0
        """
        spec = _deepcopy(self.spec)
        red = dict(spec.get("red") or {})
        start = dict(spec.get("start") or {})
        for key, value in overrides.items():
            if key == "ammo":
                red["ammo"] = value
            elif key == "moves":
                red["moves"] = value
            elif key == "start_graph":
                start["graph"] = value
            elif key == "positions":
                start["positions"] = value
            elif key == "weight_scale":
                if not finite(value) or not value > 0:
                    raise ModelError(
                        f"weight_scale: must be a finite number > 0, got {fmt(value)}")
                spec["edges"] = [
                    {**e, "weights": [w * value for w in e["weights"]]} for e in spec["edges"]
                ]
                if spec.get("wait_cost") is not None:
                    spec["wait_cost"] = spec["wait_cost"] * value
            elif key == "robots":
                spec["robots"] = value
                pos = start.get("positions", [])
                if isinstance(pos, list) and len(pos) > 1 and len(set(map(repr, pos))) == 1:
                    start["positions"] = [pos[0]]
            elif key in _TOP_KEYS:
                spec[key] = value
            else:
                close = difflib.get_close_matches(key, [*_TOP_KEYS, "ammo", "moves",
                                                        "start_graph", "positions",
                                                        "weight_scale"], n=1)
                hint = f" (did you mean '{close[0]}'?)" if close else ""
                raise ModelError(f"{key}: unknown override{hint}")
        spec["red"] = red
        if start:
            spec["start"] = start
        return Model.from_dict(spec)

    # ------------------------------------------------------------------ red's types
    @property
    def is_typed(self) -> bool:
        """Whether red's ammo is private (``red.types``): the incomplete-information game."""
        return bool(self.red_types)

    def type_model(self, i: int) -> Model:
        """The full-information model of red's type ``i``: its ammo and moves, no types."""
        t = self.red_types[i]
        return self._with_red(t.ammo, t.moves)

    def capable_model(self) -> Model:
        """The full-information model of the most capable red: the largest ammo of the types
        and the union of their moves (the model itself when it has no types)."""
        if not self.red_types:
            return self
        return self._with_red(self.ammo, self.red_moves)

    def _with_red(self, ammo: int, moves: tuple[tuple[int, ...], ...]) -> Model:
        spec = _deepcopy(self.spec)
        spec["red"] = {"ammo": ammo, "moves": {g: [self.graphs[j] for j in moves[k]]
                                               for k, g in enumerate(self.graphs)}}
        return Model.from_dict(spec)

    # ------------------------------------------------------------------ derived data
    @property
    def num_nodes(self) -> int:
        """Number of nodes N."""
        return len(self.nodes)

    @property
    def num_graphs(self) -> int:
        """Number of graphs K."""
        return len(self.graphs)

    @property
    def W(self) -> NDArray[np.float64]:
        """Weight matrices, shape (K, N, N); ``inf`` where there is no edge."""
        W = np.full((self.num_graphs, self.num_nodes, self.num_nodes), np.inf)
        W[:, self.edges[:, 0], self.edges[:, 1]] = self.weights.T
        return W

    @property
    def W_max(self) -> NDArray[np.float64]:
        """The worst-case weights :math:`\\bar W_{ij} = \\max_k W^k_{ij}`, shape (N, N)."""
        return self.W.max(axis=0)

    @property
    def C_min(self) -> float:
        """:math:`C_{min}`: the smallest weight of an edge other than the goal's self-loop."""
        off = ~((self.edges[:, 0] == self.goal) & (self.edges[:, 1] == self.goal))
        return float(self.weights[off].min()) if off.any() else 0.0

    def digraph(self, W: NDArray[np.float64] | None = None) -> nx.DiGraph:
        """The moves as a networkx ``DiGraph`` on node indices, self-loops left out.

        Parameters
        ----------
        W : ndarray, shape (N, N) or (E,), optional
            Weights, e.g. ``model.W[k]`` or ``model.W_max``: each edge ``(i, j)`` gets the
            attribute ``weight = W[i, j]``; or one weight per edge of :attr:`edges`, e.g.
            ``model.weights[:, k]`` (no dense matrix built). Without it the edges carry no
            attributes.
        """
        return _digraph(self.num_nodes, self.edges.tolist(), W)

    def out_neighbors(self, node: int) -> NDArray[np.int64]:
        """Indices of the out-neighbours of node index ``node`` (self-loop included), in the
        order of ``edges``; a read-only view of :attr:`out_edges`."""
        ptr = self.out_edges[0]
        return self._out_targets[ptr[node]:ptr[node + 1]]

    @cached_property
    def out_edges(self) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
        """The edges grouped by their tail, CSR over nodes: ``(ptr, order)``.

        The out-edges of node ``i`` are the edge indices ``order[ptr[i]:ptr[i + 1]]``, in the
        order of ``edges`` (a stable sort by tail), so that looking up one node's successors
        costs its out-degree, not the number of edges. Both arrays are read-only.
        """
        order = np.argsort(self.edges[:, 0], kind="stable")
        ptr = np.zeros(self.num_nodes + 1, dtype=np.int64)
        np.cumsum(np.bincount(self.edges[:, 0], minlength=self.num_nodes), out=ptr[1:])
        for a in (order, ptr):
            a.setflags(write=False)
        return ptr, order

    @cached_property
    def _out_targets(self) -> NDArray[np.int64]:
        targets = self.edges[self.out_edges[1], 1]
        targets.setflags(write=False)
        return targets

    @cached_property
    def _node_lookup(self) -> tuple[dict, dict]:
        exact, by_text = {}, {}
        for i, n in enumerate(self.nodes):
            exact.setdefault((type(n), n), i)
            by_text.setdefault(str(n), i)
        return exact, by_text

    def node_index(self, label: Node) -> int:
        """Index of a node label; raises ModelError naming the label if unknown."""
        exact, by_text = self._node_lookup
        try:
            i = exact.get((type(label), label))
        except TypeError:  # an unhashable label is no node
            i = None
        if i is None:
            i = by_text.get(str(label))  # allow "3" for 3 on the command line
        if i is None:
            raise ModelError(f"node {fmt(label)}: not a node of model '{self.name}'")
        return i

    def graph_index(self, name: str | int) -> int:
        """Index of a graph name; raises ModelError if unknown."""
        for i, g in enumerate(self.graphs):
            if g == name or str(g) == str(name):
                return i
        raise ModelError(f"graph {fmt(name)}: not a graph of model '{self.name}' "
                         f"(graphs: {', '.join(map(str, self.graphs))})")

    def load_notes(self) -> list[str]:
        """What validation removed from the specification, one sentence each (may be empty).

        Edges leaving the goal (dominated, see ``docs/theory.md``) and nodes pruned by
        ``prune_unreachable``.
        """
        notes = []
        if self.dropped_goal_edges:
            shown = ", ".join(f"edges[{i}]" for i in self.dropped_goal_edges[:5])
            more = ", ..." if len(self.dropped_goal_edges) > 5 else ""
            notes.append(f"dropped {len(self.dropped_goal_edges)} edge(s) leaving the goal "
                         f"{fmt(self.nodes[self.goal])} ({shown}{more}): moving off the goal "
                         "is dominated by staying")
        if self.pruned_nodes:
            shown = ", ".join(fmt(x) for x in self.pruned_nodes[:8])
            more = ", ..." if len(self.pruned_nodes) > 8 else ""
            notes.append(f"pruned {len(self.pruned_nodes)} node(s) that cannot reach the goal: "
                         f"{shown}{more}")
        return notes

    def to_dict(self) -> dict:
        """The model as a YAML-ready specification (round-trips through :meth:`from_dict`)."""
        return _deepcopy(self.spec)

    def _repr_html_(self) -> str:
        from .display import model_html  # lazy: display draws with plots

        return model_html(self)


def _digraph(num_nodes: int, edges: Any, W: NDArray[np.float64] | None = None) -> nx.DiGraph:
    """The one builder of the model's networkx graph: nodes ``0..num_nodes-1``, the given
    ``(i, j)`` edges except self-loops (waiting changes no distance or reachability), weighted
    by a dense ``W`` (N, N) or one weight per edge (E,)."""
    G = nx.DiGraph()
    G.add_nodes_from(range(num_nodes))
    if W is None:
        G.add_edges_from((int(a), int(b)) for a, b in edges if a != b)
    elif np.ndim(W) == 1:
        G.add_edges_from((int(a), int(b), {"weight": float(w)})
                         for (a, b), w in zip(edges, np.asarray(W).tolist(), strict=True)
                         if a != b)
    else:
        G.add_edges_from((int(a), int(b), {"weight": float(W[a, b])}) for a, b in edges
                         if a != b)
    return G


def _deepcopy(x: Any) -> Any:
    if isinstance(x, dict):
        return {k: _deepcopy(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_deepcopy(v) for v in x]
    return x


# ---------------------------------------------------------------------- validation
# Calliope's order: the parse functions read one part of the specification each (its schema:
# types, keys, labels) into a _Draft; the check functions then test what needs the whole model
# (the goal's edges, reachability, zero and extreme weights). Every function appends to
# ``problems`` and the order of the calls is the order of the messages.


class _Nodes:
    """Node labels in order of first appearance; ``3`` and ``"3"`` are different nodes."""

    def __init__(self) -> None:
        self.labels: list = []
        self._index: dict = {}

    def add(self, label: Any) -> int:
        key = (type(label).__name__ == "str", label)
        if key not in self._index:
            self._index[key] = len(self.labels)
            self.labels.append(label)
        return self._index[key]

    def lookup(self, label: Any) -> int | None:
        return self._index.get((type(label).__name__ == "str", label))


@dataclass
class _Draft:
    """What the parse functions read so far (node indices, not labels)."""

    name: Any = None
    description: Any = ""
    gnames: list = field(default_factory=list)
    K: int | None = None
    raw_discount: Any = "auto"
    discount: float = AUTO_DISCOUNT
    nodes: _Nodes = field(default_factory=_Nodes)
    goal: Any = None
    gi: int | None = None
    listed: list | None = None
    edge_rows: list[tuple[int, int]] = field(default_factory=list)
    weight_rows: list[list[float]] = field(default_factory=list)
    seen: dict[tuple[int, int], int] = field(default_factory=dict)
    wait_cost: Any = None
    ammo: Any = 0
    moves_spec: Any = "complete"
    red_moves: list[tuple[int, ...]] = field(default_factory=list)
    types_spec: list | None = None
    red_types: list[RedType] = field(default_factory=list)
    robots: Any = 1
    start_positions: list[int] = field(default_factory=list)
    start_graph: int = 0
    prune: bool = False
    dropped: list[int] = field(default_factory=list)
    pruned: list = field(default_factory=list)
    explicit: set[tuple[int, int]] = field(default_factory=set)


def _build(spec: Any, problems: list[str]) -> Model | None:
    """Parse, then check, a specification; None when ``problems`` is not empty."""
    if not isinstance(spec, Mapping):
        problems.append(f"model: expected a mapping of keys (name, goal, graphs, ...), "
                        f"got {type(spec).__name__}")
        return None
    d = _Draft()
    for parse in (_parse_keys, _parse_name, _parse_graphs, _parse_discount, _parse_goal,
                  _parse_nodes, _parse_edges, _resolve_goal, _parse_wait_cost, _parse_red,
                  _parse_red_moves, _parse_robots, _parse_start):
        parse(spec, d, problems)
    if problems or d.gi is None or d.K is None:
        return None
    _check_goal_edges(d, problems)
    _check_reachable(spec, d, problems)
    if problems:
        return None
    _add_loops(d)
    E = np.array(d.edge_rows, dtype=np.int64).reshape(-1, 2)
    Wt = np.array(d.weight_rows, dtype=np.float64).reshape(-1, d.K)
    _check_zero_weights(d, E, Wt, problems)
    _check_magnitudes(spec, d, Wt, problems)
    if problems:
        return None
    return Model(
        name=d.name, nodes=tuple(d.nodes.labels), goal=d.gi, graphs=tuple(d.gnames), edges=E,
        weights=Wt, red_moves=tuple(d.red_moves), ammo=int(d.ammo), robots=int(d.robots),
        red_types=tuple(d.red_types),
        start_positions=tuple(d.start_positions), start_graph=d.start_graph,
        discount=d.discount, description=d.description, spec=_clean_spec(spec, d),
        dropped_goal_edges=tuple(d.dropped), pruned_nodes=tuple(d.pruned),
    )


# ---------------------------------------------------------------------- parse
def _parse_keys(spec: Mapping, d: _Draft, problems: list[str]) -> None:
    unknown_keys("", spec, _TOP_KEYS, problems)
    for key in _REQUIRED:
        if key not in spec:
            problems.append(f"{key}: required key is missing")


def _parse_name(spec: Mapping, d: _Draft, problems: list[str]) -> None:
    d.name = spec.get("name")
    if "name" in spec and (not isinstance(d.name, str) or not d.name.strip()):
        problems.append(f"name: must be a non-empty string, got {fmt(d.name)}")
    d.description = spec.get("description", "")
    if d.description is None:
        d.description = ""
    if not isinstance(d.description, str):
        problems.append(f"description: must be a string, got {fmt(d.description)}")


def _parse_graphs(spec: Mapping, d: _Draft, problems: list[str]) -> None:
    graphs = spec.get("graphs")
    if "graphs" in spec:
        if not isinstance(graphs, list) or not graphs:
            problems.append(f"graphs: must be a non-empty list of graph names, got {fmt(graphs)}")
        else:
            for i, g in enumerate(graphs):
                if not is_label(g):
                    problems.append(f"graphs[{i}]: graph names are strings or integers, "
                                    f"got {fmt(g)}")
                elif g in d.gnames:
                    problems.append(f"graphs[{i}]: duplicate graph name {fmt(g)}")
                else:
                    d.gnames.append(g)
    d.K = len(graphs) if isinstance(graphs, list) and graphs else None


def _parse_discount(spec: Mapping, d: _Draft, problems: list[str]) -> None:
    raw = d.raw_discount = spec.get("discount", "auto")
    if raw == "auto" or raw is None:
        d.discount = AUTO_DISCOUNT
    elif not finite(raw) or not 0 < raw <= 1:
        problems.append(f"discount: must be 'auto' or a number in (0, 1], got {fmt(raw)}"
                        f"{num_hint(raw)}")
    else:
        d.discount = float(raw)


def _parse_goal(spec: Mapping, d: _Draft, problems: list[str]) -> None:
    d.goal = spec.get("goal")
    if "goal" in spec and not is_label(d.goal):
        problems.append(f"goal: node labels are integers or strings, got {fmt(d.goal)}")
        d.goal = None


def _parse_nodes(spec: Mapping, d: _Draft, problems: list[str]) -> None:
    listed = spec.get("nodes")
    if listed is None:
        return
    if not isinstance(listed, list) or not listed:
        problems.append(f"nodes: must be a non-empty list of node labels, got {fmt(listed)}")
        return
    d.listed = listed
    for j, lab in enumerate(listed):
        if not is_label(lab):
            problems.append(f"nodes[{j}]: node labels are integers or strings, got {fmt(lab)}")
        elif d.nodes.lookup(lab) is not None:
            problems.append(f"nodes[{j}]: duplicate node {fmt(lab)}")
        else:
            d.nodes.add(lab)


def _parse_edges(spec: Mapping, d: _Draft, problems: list[str]) -> None:
    if "edges" not in spec:
        return
    edges = spec.get("edges")
    if not isinstance(edges, list) or not edges:
        problems.append("edges: must be a non-empty list of {from, to, weights} mappings")
        edges = []
    for i, e in enumerate(edges):
        where = f"edges[{i}]"
        if not _parse_edge(where, e, d, problems):
            continue
        a, b = d.nodes.add(e["from"]), d.nodes.add(e["to"])
        if (a, b) in d.seen:
            problems.append(f"{where}: duplicate edge {fmt(e['from'])} -> {fmt(e['to'])} "
                            f"(first given as edges[{d.seen[(a, b)]}])")
            continue
        d.seen[(a, b)] = i
        d.edge_rows.append((a, b))
        d.weight_rows.append([float(x) for x in e["weights"]])


def _parse_edge(where: str, e: Any, d: _Draft, problems: list[str]) -> bool:
    """Whether edge ``e`` is well formed (its labels and weights), appending what is not."""
    if not isinstance(e, Mapping):
        problems.append(f"{where}: expected a mapping {{from, to, weights}}, got {fmt(e)}")
        return False
    unknown_keys(where, e, _EDGE_KEYS, problems)
    missing = [key for key in _EDGE_KEYS if key not in e]
    for key in missing:
        problems.append(f"{where}.{key}: required key is missing")
    if missing:
        return False
    ok = True
    for key in ("from", "to"):
        if not is_label(e[key]):
            problems.append(f"{where}.{key}: node labels are integers or strings, "
                            f"got {fmt(e[key])}")
            ok = False
    ok = _parse_weights(where, e["weights"], d.K, problems) and ok
    if d.listed is not None:
        for key in ("from", "to"):
            if is_label(e[key]) and d.nodes.lookup(e[key]) is None:
                problems.append(f"{where}.{key}: unknown node {fmt(e[key])} (not listed "
                                "in nodes)")
                ok = False
    return ok


def _parse_weights(where: str, w: Any, K: int | None, problems: list[str]) -> bool:
    if not isinstance(w, list):
        problems.append(f"{where}.weights: must be a list with one weight per graph, "
                        f"got {fmt(w)}")
        return False
    if K is not None and len(w) != K:
        problems.append(f"{where}.weights: expected {K} weights (one per graph), got {len(w)}")
        return False
    ok = True
    for j, x in enumerate(w):
        if not finite(x):
            problems.append(f"{where}.weights[{j}]: must be a finite number, "
                            f"got {fmt(x)}{num_hint(x)}")
            ok = False
        elif x < 0:
            problems.append(f"{where}.weights[{j}]: negative weight {x} "
                            "(edge costs must be >= 0)")
            ok = False
    return ok


def _resolve_goal(spec: Mapping, d: _Draft, problems: list[str]) -> None:
    if d.goal is None or "goal" not in spec:
        return
    d.gi = d.nodes.lookup(d.goal)
    if d.gi is None and d.edge_rows:
        problems.append(f"goal: {fmt(d.goal)} is not a node of any edge")
    elif d.gi is None and not d.edge_rows:
        d.gi = d.nodes.add(d.goal)


def _parse_wait_cost(spec: Mapping, d: _Draft, problems: list[str]) -> None:
    d.wait_cost = spec.get("wait_cost")
    if d.wait_cost is not None and (not finite(d.wait_cost) or d.wait_cost < 0):
        problems.append(f"wait_cost: must be a finite number >= 0, got {fmt(d.wait_cost)}"
                        f"{num_hint(d.wait_cost)}")
        d.wait_cost = None


def _parse_red(spec: Mapping, d: _Draft, problems: list[str]) -> None:
    if "red" not in spec:
        return
    red = spec.get("red")
    if not isinstance(red, Mapping):
        problems.append(f"red: expected a mapping {{ammo, moves}}, got {fmt(red)}")
        red = {}
    unknown_keys("red", red, _RED_KEYS, problems)
    if "types" in red:
        if "ammo" in red:
            problems.append("red.ammo: give either red.ammo or red.types, not both")
        d.types_spec = _parse_types(red["types"], problems)
        d.ammo = max((t["ammo"] for t in d.types_spec), default=0)
    elif "ammo" not in red:
        problems.append("red.ammo: required key is missing")
    else:
        d.ammo = red["ammo"]
        if not is_int(d.ammo) or d.ammo < 0:
            problems.append(f"red.ammo: must be an integer >= 0, got {fmt(d.ammo)}")
            d.ammo = 0
    d.moves_spec = red.get("moves", "complete")
    if d.moves_spec is None:
        d.moves_spec = "complete"


def _parse_types(types: Any, problems: list[str]) -> list[dict]:
    """``red.types``: a non-empty list of {name, probability, ammo, moves?}; the valid ones."""
    if not isinstance(types, list) or not types:
        problems.append(f"red.types: expected a non-empty list of {{name, probability, ammo, "
                        f"moves?}}, got {fmt(types)}")
        return []
    out, names, total, ok = [], set(), 0.0, True
    for i, t in enumerate(types):
        where = f"red.types[{i}]"
        if not isinstance(t, Mapping):
            problems.append(f"{where}: expected a mapping {{name, probability, ammo, moves?}}, "
                            f"got {fmt(t)}")
            ok = False
            continue
        unknown_keys(where, t, _TYPE_KEYS, problems)
        missing = [k for k in ("name", "probability", "ammo") if k not in t]
        for k in missing:
            problems.append(f"{where}.{k}: required key is missing")
        name, p, a = t.get("name"), t.get("probability"), t.get("ammo")
        if "name" in t and (not is_label(name) or str(name) in names):
            problems.append(f"{where}.name: must be a unique name, got {fmt(name)}")
        if "probability" in t and (not finite(p) or isinstance(p, bool) or not p > 0):
            problems.append(f"{where}.probability: must be a number > 0, got {fmt(p)}")
            p = None
        if "ammo" in t and (not is_int(a) or a < 0):
            problems.append(f"{where}.ammo: must be an integer >= 0, got {fmt(a)}")
            a = None
        if missing or p is None or a is None:
            ok = False
            continue
        names.add(str(name))
        total += float(p)
        out.append({"name": str(name), "probability": float(p), "ammo": int(a),
                    "moves": t.get("moves")})
    if ok and abs(total - 1.0) > PRIOR_SUM_TOL:
        problems.append(f"red.types: the probabilities must sum to 1 (within "
                        f"{PRIOR_SUM_TOL:g}), got {total!r}")
    return out


def _parse_red_moves(spec: Mapping, d: _Draft, problems: list[str]) -> None:
    K = d.K
    if K is None or len(d.gnames) != K:
        return
    d.red_moves = _moves_table(d.moves_spec, "red.moves", d, problems)
    if d.types_spec is None or len(d.red_moves) != K:
        return
    for i, t in enumerate(d.types_spec):
        moves = d.red_moves if t["moves"] is None else \
            _moves_table(t["moves"], f"red.types[{i}].moves", d, problems)
        if len(moves) == K:
            d.red_types.append(RedType(t["name"], t["probability"], t["ammo"], tuple(moves)))
    if d.red_types:  # the most capable red: every type's moves
        d.red_moves = [tuple(sorted(set().union(*(t.moves[k] for t in d.red_types))))
                       for k in range(K)]


def _moves_table(moves: Any, where: str, d: _Draft, problems: list[str]
                 ) -> list[tuple[int, ...]]:
    """A moves specification ('complete' or graph -> [graphs]) as one tuple of next graphs per
    graph (each with itself); [] with the problems appended when it is invalid."""
    K, gnames = d.K, d.gnames
    gidx = {g: i for i, g in enumerate(gnames)}
    known = f"(graphs: {', '.join(map(str, gnames))})"
    if moves is None or moves == "complete":
        return [tuple(range(K)) for _ in range(K)]
    if not isinstance(moves, Mapping):
        problems.append(f"{where}: must be 'complete' or a mapping graph -> [graphs], "
                        f"got {fmt(moves)}")
        return []
    targets: list[set[int]] = [{k} for k in range(K)]
    for src, dsts in moves.items():
        if src not in gidx:
            problems.append(f"{where}.{key_name(src)}: unknown graph {fmt(src)} {known}")
            continue
        if not isinstance(dsts, list):
            problems.append(f"{where}.{key_name(src)}: must be a list of graph names, "
                            f"got {fmt(dsts)}")
            continue
        for j, g in enumerate(dsts):
            if not is_label(g) or g not in gidx:
                problems.append(f"{where}.{key_name(src)}[{j}]: unknown graph {fmt(g)} "
                                f"{known}")
            else:
                targets[gidx[src]].add(gidx[g])
    return [tuple(sorted(t)) for t in targets]


def _parse_robots(spec: Mapping, d: _Draft, problems: list[str]) -> None:
    d.robots = spec.get("robots", 1)
    if not is_int(d.robots) or d.robots < 1:
        problems.append(f"robots: must be an integer >= 1, got {fmt(d.robots)}")
        d.robots = 1
    elif d.robots > MAX_ROBOTS:
        problems.append(f"robots: at most {MAX_ROBOTS} robots are supported, got {d.robots}")
        d.robots = 1


def _parse_start(spec: Mapping, d: _Draft, problems: list[str]) -> None:
    start = spec.get("start")
    if start is None:
        problems.append("start: required key is missing (start: {positions: [node], graph: name})")
        start = {}
    elif not isinstance(start, Mapping):
        problems.append(f"start: expected a mapping {{positions, graph}}, got {fmt(start)}")
        start = {}
    else:
        unknown_keys("start", start, _START_KEYS, problems)
        if "positions" not in start:
            problems.append("start.positions: required key is missing")
    if start.get("positions") is not None:
        _parse_positions(start["positions"], d, problems)
    if "graph" in start:
        g = start["graph"]
        if g not in d.gnames:
            problems.append(f"start.graph: unknown graph {fmt(g)} "
                            f"(graphs: {', '.join(map(str, d.gnames))})")
        else:
            d.start_graph = d.gnames.index(g)


def _parse_positions(pos: Any, d: _Draft, problems: list[str]) -> None:
    if is_label(pos):
        pos = [pos]
    if not isinstance(pos, list) or not pos:
        problems.append(f"start.positions: must be a node or a list of nodes, got {fmt(pos)}")
    elif len(pos) not in (1, d.robots):
        problems.append(f"start.positions: {len(pos)} nodes given for {d.robots} robots "
                        "(give one node per robot, or a single node for all)")
    else:
        for j, lab in enumerate(pos):
            idx = d.nodes.lookup(lab) if is_label(lab) else None
            if idx is None:
                problems.append(f"start.positions[{j}]: unknown node {fmt(lab)}")
            else:
                d.start_positions.append(idx)
        if len(d.start_positions) == 1:
            d.start_positions = d.start_positions * d.robots


# ---------------------------------------------------------------------- check
def _check_goal_edges(d: _Draft, problems: list[str]) -> None:
    """Drop the edges leaving the goal (dominated, docs/theory.md); its loop must weigh 0."""
    gi = d.gi
    d.dropped = [d.seen[e] for e in d.edge_rows if e[0] == gi and e[1] != gi]
    kept = [j for j, e in enumerate(d.edge_rows) if not (e[0] == gi and e[1] != gi)]
    d.edge_rows = [d.edge_rows[j] for j in kept]
    d.weight_rows = [d.weight_rows[j] for j in kept]
    if (gi, gi) in d.seen and any(w != 0 for w in d.weight_rows[d.edge_rows.index((gi, gi))]):
        problems.append(f"edges[{d.seen[(gi, gi)]}].weights: the goal's self-loop must weigh 0 "
                        "in every graph")


def _check_reachable(spec: Mapping, d: _Draft, problems: list[str]) -> None:
    """Every node must reach the goal, or be pruned when the model asks for it."""
    prune = spec.get("prune_unreachable", False)
    if not isinstance(prune, bool):
        problems.append(f"prune_unreachable: must be true or false, got {fmt(prune)}")
        prune = False
    d.prune = prune
    nodes, gi, n = d.nodes.labels, d.gi, len(d.nodes.labels)
    can_reach = nx.ancestors(_digraph(n, d.edge_rows), gi) | {gi}
    stuck = [i for i in range(n) if i not in can_reach]
    if stuck and not prune:
        shown = ", ".join(fmt(nodes[s]) for s in stuck[:8]) + (", ..." if len(stuck) > 8 else "")
        problems.append(f"edges: node(s) {shown} cannot reach the goal {fmt(nodes[gi])} "
                        "(set prune_unreachable: true to drop them)")
    elif stuck:
        starts = d.start_positions
        for j, i in enumerate(starts if len(set(starts)) > 1 else starts[:1]):
            if i not in can_reach:
                problems.append(f"start.positions[{j}]: node {fmt(nodes[i])} cannot reach the "
                                f"goal {fmt(nodes[gi])} (pruned by prune_unreachable)")
        _prune(d, can_reach, stuck)


def _prune(d: _Draft, can_reach: set[int], stuck: list[int]) -> None:
    """Remove the nodes that cannot reach the goal, renumbering the others."""
    n, nodes = len(d.nodes.labels), d.nodes.labels
    new_index = {old: new for new, old in enumerate(i for i in range(n) if i in can_reach)}
    d.pruned = [nodes[i] for i in stuck]
    kept_nodes = _Nodes()
    for i in range(n):
        if i in can_reach:
            kept_nodes.add(nodes[i])
    d.nodes = kept_nodes
    kept = [j for j, (a, b) in enumerate(d.edge_rows) if a in can_reach and b in can_reach]
    d.edge_rows = [(new_index[d.edge_rows[j][0]], new_index[d.edge_rows[j][1]]) for j in kept]
    d.weight_rows = [d.weight_rows[j] for j in kept]
    d.gi = new_index[d.gi]
    d.start_positions = [new_index.get(i, 0) for i in d.start_positions]


def _add_loops(d: _Draft) -> None:
    """The goal's zero loop and, with ``wait_cost``, a wait loop on every other node."""
    d.explicit = set(d.edge_rows)
    gi, K = d.gi, d.K
    if (gi, gi) not in d.explicit:
        d.edge_rows.append((gi, gi))
        d.weight_rows.append([0.0] * K)
    if d.wait_cost is not None:
        for a in range(len(d.nodes.labels)):
            if a != gi and (a, a) not in d.explicit:
                d.edge_rows.append((a, a))
                d.weight_rows.append([float(d.wait_cost)] * K)


def _check_zero_weights(d: _Draft, E: NDArray[np.int64], Wt: NDArray[np.float64],
                        problems: list[str]) -> None:
    """Zero weights off the goal: an error when discount = 1, else a warning (C_min = 0)."""
    nodes = d.nodes.labels
    off = ~((E[:, 0] == d.gi) & (E[:, 1] == d.gi))
    zero = np.flatnonzero(off & (Wt.min(axis=1) == 0))
    if not zero.size:
        return
    labels = [f"{fmt(nodes[E[e, 0]])} -> {fmt(nodes[E[e, 1]])}" for e in zero]
    where = "wait_cost" if all(E[e, 0] == E[e, 1] and (E[e, 0], E[e, 1]) not in d.explicit
                               for e in zero) else "edges"
    msg = (f"{where}: zero weight on edge(s) off the goal ({', '.join(labels[:5])}"
           f"{', ...' if len(labels) > 5 else ''}); the theory needs C_min > 0")
    if d.discount >= 1.0:
        problems.append(msg + " when discount = 1")
    else:
        # stacklevel 4: the caller of Model.from_dict (here, _build, from_dict, the caller)
        warnings.warn(msg + "; the discount condition cannot hold", ModelWarning, stacklevel=4)


def _check_magnitudes(spec: Mapping, d: _Draft, Wt: NDArray[np.float64],
                      problems: list[str]) -> None:
    """Weights far from overflow and underflow.

    The value and every stage payoff are sums of at most robots * nodes weights (a path per
    robot), and the certificates need them far from overflow and underflow.
    """
    n, robots = len(d.nodes.labels), d.robots
    n_edges = len(spec["edges"])
    if isinstance(robots, int) and robots >= 1:
        limit = MAX_VALUE / (robots * max(n, 2))
        for e, kk in zip(*np.nonzero(Wt > limit), strict=True):
            where = f"edges[{e}].weights[{kk}]" if e < n_edges else "wait_cost"
            problems.append(f"{where}: weight {Wt[e, kk]:g} is too large: sums over {robots} "
                            f"robot(s) and {n} steps would overflow double precision (at most "
                            f"{limit:.3g} for this model)")
            break
    for e, kk in zip(*np.nonzero((Wt > 0) & (Wt < MIN_WEIGHT)), strict=True):
        where = f"edges[{e}].weights[{kk}]" if e < n_edges else "wait_cost"
        problems.append(f"{where}: weight {Wt[e, kk]:g} is below {MIN_WEIGHT:g} (the "
                        "subnormal range of double precision); scale every weight up")
        break


def _clean_spec(spec: Mapping, d: _Draft) -> dict:
    """The specification as it round-trips: defaults written out, keys in schema order."""
    nodes, starts = d.nodes.labels, d.start_positions
    clean = {
        "name": d.name,
        "description": d.description,
        "goal": d.goal,
        "graphs": list(d.gnames),
        "edges": [{"from": e["from"], "to": e["to"], "weights": list(e["weights"])}
                  for e in spec["edges"]],
        "red": {"ammo": d.ammo, "moves": _deepcopy(d.moves_spec)} if d.types_spec is None
        else {"types": [{k: v for k, v in t.items() if k != "moves" or v is not None}
                        for t in _deepcopy(d.types_spec)],
              "moves": _deepcopy(d.moves_spec)},
        "robots": d.robots,
        "start": {"positions": [nodes[i] for i in starts]
                  if len(set(starts)) > 1 else [nodes[starts[0]]],
                  "graph": d.gnames[d.start_graph]},
        "discount": d.raw_discount if d.raw_discount is not None else "auto",
    }
    if d.wait_cost is not None:
        clean["wait_cost"] = d.wait_cost
    if d.prune:
        clean["prune_unreachable"] = True
    if d.listed is not None:
        clean["nodes"] = list(d.listed)
    order = ("name", "description", "goal", "graphs", "nodes", "edges", "wait_cost", "red",
             "robots", "start", "discount", "prune_unreachable")
    return {k: clean[k] for k in order if k in clean}
