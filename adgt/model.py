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
import math
import numbers
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import networkx as nx
import numpy as np
from numpy.typing import NDArray

from .errors import ModelError, ModelWarning

__all__ = ["Model", "Node", "AUTO_DISCOUNT"]

Node = int | str
#: The paper's choice for ``discount: auto``: gamma = 1 - 1e-9.
AUTO_DISCOUNT = 1.0 - 1e-9

_TOP_KEYS = ("name", "description", "goal", "graphs", "edges", "wait_cost", "red", "robots",
             "start", "discount", "prune_unreachable", "nodes")
_REQUIRED = ("name", "goal", "graphs", "edges", "red")
_EDGE_KEYS = ("from", "to", "weights")
_RED_KEYS = ("ammo", "moves")
_START_KEYS = ("positions", "graph")


def _is_int(x: Any) -> bool:
    return isinstance(x, numbers.Integral) and not isinstance(x, bool)


def _is_real(x: Any) -> bool:
    return isinstance(x, numbers.Real) and not isinstance(x, bool)


def _is_label(x: Any) -> bool:
    return isinstance(x, str) or _is_int(x)


def _finite(x: Any) -> bool:
    """A real number that is finite as a float (huge YAML integers overflow: not finite)."""
    try:
        return _is_real(x) and math.isfinite(x)
    except OverflowError:
        return False


def _num_hint(x: Any) -> str:
    """Explain a number that YAML read as text (YAML 1.1 needs a dot in ``1.0e6``)."""
    if isinstance(x, str):
        try:
            float(x)
        except ValueError:
            return ""
        return " (YAML read this as text: write numbers with a dot and a signed exponent, " \
               "e.g. 1.0e+6)"
    return ""


#: Largest number of robots a model may declare (the joint state space explodes long before).
MAX_ROBOTS = 10_000
#: Largest value a game may reach (sums of weights over robots and steps stay below it).
MAX_VALUE = 1e306
#: Smallest positive weight: below it products underflow to subnormal numbers.
MIN_WEIGHT = 1e-300


def _fmt(x: Any) -> str:
    try:
        s = repr(x)
    except RecursionError:  # a hostile, deeply nested Python value (YAML caps the depth)
        return f"a deeply nested {type(x).__name__}"
    return s if len(s) <= 40 else s[:37] + "..."


def _key(key: Any) -> str:
    """A mapping key as part of a field name: plain when it is a simple name, else quoted."""
    if isinstance(key, str) and key.isidentifier() or _is_int(key):
        return str(key)
    return _fmt(key)


def _unknown_keys(where: str, got: Mapping, allowed: Sequence[str], problems: list[str]) -> None:
    for key in got:
        if key not in allowed:
            close = difflib.get_close_matches(str(key), allowed, n=1)
            hint = f" (did you mean '{close[0]}'?)" if close else ""
            place = f"{where}.{_key(key)}" if where else _key(key)
            problems.append(f"{place}: unknown key{hint}; allowed keys: {', '.join(allowed)}")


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
        always contains ``k`` itself.
    ammo : int
        Red's initial ammo :math:`\\bar\\alpha`.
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

    @classmethod
    def from_networkx(cls, G: Any, *, weights: str | Sequence[str], goal: Node, start: Any,
                      **options: Any) -> Model:
        """A model from a networkx ``DiGraph`` (or ``Graph``: both directions).

        ``weights`` names one edge attribute per graph; the other options are those of
        :func:`adgt.convert.from_networkx`. Validated like a YAML model (same messages).
        """
        from .convert import from_networkx  # lazy: convert imports model

        return from_networkx(G, weights=weights, goal=goal, start=start, **options)

    @classmethod
    def from_arrays(cls, W: Any, *, goal: Node | None = None, start: Any = None,
                    **options: Any) -> Model:
        """A model from the weight matrices :math:`W^1..W^K`, shape (K, N, N).

        ``inf`` or ``nan`` is no edge; ``labels`` (default ``1..N``), ``graphs`` and the other
        options are those of :func:`adgt.convert.from_arrays`. Validated like a YAML model.
        """
        from .convert import from_arrays

        return from_arrays(W, goal=goal, start=start, **options)

    def with_(self, **overrides: Any) -> Model:
        """Return a copy with some YAML keys overridden, validated like a new model.

        Keys are those of the YAML schema plus shortcuts: ``ammo`` (= ``red.ammo``),
        ``moves`` (= ``red.moves``), ``start_graph`` (= ``start.graph``), ``positions``
        (= ``start.positions``) and ``weight_scale`` (multiplies every weight and the wait cost).
        When ``robots`` changes and every robot started on one node, they all start there.

        Examples
        --------
        >>> m = Model.from_dict({"name": "e", "goal": 2, "graphs": ["a"],
        ...     "edges": [{"from": 1, "to": 2, "weights": [3]}], "red": {"ammo": 0}})
        >>> m.with_(robots=2).start_positions
        (0, 0)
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
                if not _finite(value) or not value > 0:
                    raise ModelError(
                        f"weight_scale: must be a finite number > 0, got {_fmt(value)}")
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

    def out_neighbors(self, node: int) -> NDArray[np.int64]:
        """Indices of the out-neighbours of node index ``node`` (self-loop included)."""
        return self.edges[self.edges[:, 0] == node, 1]

    def node_index(self, label: Node) -> int:
        """Index of a node label; raises ModelError naming the label if unknown."""
        for i, n in enumerate(self.nodes):
            if n == label and type(n) is type(label):
                return i
        for i, n in enumerate(self.nodes):  # allow "3" for 3 on the command line
            if str(n) == str(label):
                return i
        raise ModelError(f"node {_fmt(label)}: not a node of model '{self.name}'")

    def graph_index(self, name: str | int) -> int:
        """Index of a graph name; raises ModelError if unknown."""
        for i, g in enumerate(self.graphs):
            if g == name or str(g) == str(name):
                return i
        raise ModelError(f"graph {_fmt(name)}: not a graph of model '{self.name}' "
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
                         f"{_fmt(self.nodes[self.goal])} ({shown}{more}): moving off the goal "
                         "is dominated by staying")
        if self.pruned_nodes:
            shown = ", ".join(_fmt(x) for x in self.pruned_nodes[:8])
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

    def discount_condition(self) -> tuple[bool, float]:
        """Check the paper's condition :math:`\\gamma \\ge 1 - C_{min}/d_{max}` on the joint graph.

        For M robots the joint graph has :math:`C'_{min} = C_{min}` and
        :math:`d'_{max} = M\\,d_{max}`. Returns ``(holds, threshold)``.
        """
        from .bounds import shortest_distances  # local: bounds imports model

        d = shortest_distances(self, self.W_max)
        d_max = float(np.max(d)) * self.robots
        if d_max <= 0:
            return True, 0.0
        threshold = 1.0 - self.C_min / d_max
        return bool(self.discount >= threshold), threshold

    def check_discount(self) -> None:
        """Warn (``ModelWarning``) when the discount condition of the paper fails."""
        if self.discount >= 1.0:
            return
        holds, threshold = self.discount_condition()
        if not holds:
            warnings.warn(
                f"discount: gamma = {self.discount:g} < 1 - C_min/d_max = {threshold:.12g}; "
                "the lower bound J_lower and the guarantee that blue reaches the goal "
                "(Theorems 2 and 3) may not hold",
                ModelWarning,
                stacklevel=2,
            )


def _deepcopy(x: Any) -> Any:
    if isinstance(x, dict):
        return {k: _deepcopy(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_deepcopy(v) for v in x]
    return x


def _build(spec: Any, problems: list[str]) -> Model | None:  # noqa: C901 - one linear checklist
    if not isinstance(spec, Mapping):
        problems.append(f"model: expected a mapping of keys (name, goal, graphs, ...), "
                        f"got {type(spec).__name__}")
        return None
    _unknown_keys("", spec, _TOP_KEYS, problems)
    for key in _REQUIRED:
        if key not in spec:
            problems.append(f"{key}: required key is missing")

    name = spec.get("name")
    if "name" in spec and (not isinstance(name, str) or not name.strip()):
        problems.append(f"name: must be a non-empty string, got {_fmt(name)}")
    description = spec.get("description", "")
    if description is None:
        description = ""
    if not isinstance(description, str):
        problems.append(f"description: must be a string, got {_fmt(description)}")

    # graphs
    graphs = spec.get("graphs")
    gnames: list = []
    if "graphs" in spec:
        if not isinstance(graphs, list) or not graphs:
            problems.append(f"graphs: must be a non-empty list of graph names, got {_fmt(graphs)}")
        else:
            for i, g in enumerate(graphs):
                if not _is_label(g):
                    problems.append(f"graphs[{i}]: graph names are strings or integers, "
                                    f"got {_fmt(g)}")
                elif g in gnames:
                    problems.append(f"graphs[{i}]: duplicate graph name {_fmt(g)}")
                else:
                    gnames.append(g)
    K = len(graphs) if isinstance(graphs, list) and graphs else None

    # discount
    raw_discount = spec.get("discount", "auto")
    discount = AUTO_DISCOUNT
    if raw_discount == "auto" or raw_discount is None:
        discount = AUTO_DISCOUNT
    elif not _finite(raw_discount) or not 0 < raw_discount <= 1:
        problems.append(f"discount: must be 'auto' or a number in (0, 1], got {_fmt(raw_discount)}"
                        f"{_num_hint(raw_discount)}")
    else:
        discount = float(raw_discount)

    # nodes and edges
    nodes: list = []
    index: dict = {}

    def add_node(label: Any) -> int:
        key = (type(label).__name__ == "str", label)
        if key not in index:
            index[key] = len(nodes)
            nodes.append(label)
        return index[key]

    def lookup(label: Any) -> int | None:
        return index.get((type(label).__name__ == "str", label))

    goal = spec.get("goal")
    if "goal" in spec and not _is_label(goal):
        problems.append(f"goal: node labels are integers or strings, got {_fmt(goal)}")
        goal = None

    listed = spec.get("nodes")
    if listed is not None:
        if not isinstance(listed, list) or not listed:
            problems.append(f"nodes: must be a non-empty list of node labels, got {_fmt(listed)}")
            listed = None
        else:
            for j, lab in enumerate(listed):
                if not _is_label(lab):
                    problems.append(f"nodes[{j}]: node labels are integers or strings, "
                                    f"got {_fmt(lab)}")
                elif lookup(lab) is not None:
                    problems.append(f"nodes[{j}]: duplicate node {_fmt(lab)}")
                else:
                    add_node(lab)

    edges = spec.get("edges")
    edge_rows: list[tuple[int, int]] = []
    weight_rows: list[list[float]] = []
    seen: dict[tuple[int, int], int] = {}
    if "edges" in spec:
        if not isinstance(edges, list) or not edges:
            problems.append("edges: must be a non-empty list of {from, to, weights} mappings")
            edges = []
        for i, e in enumerate(edges):
            where = f"edges[{i}]"
            if not isinstance(e, Mapping):
                problems.append(f"{where}: expected a mapping {{from, to, weights}}, got {_fmt(e)}")
                continue
            _unknown_keys(where, e, _EDGE_KEYS, problems)
            bad = False
            for key in _EDGE_KEYS:
                if key not in e:
                    problems.append(f"{where}.{key}: required key is missing")
                    bad = True
            if bad:
                continue
            u, v, w = e["from"], e["to"], e["weights"]
            for key, lab in (("from", u), ("to", v)):
                if not _is_label(lab):
                    problems.append(f"{where}.{key}: node labels are integers or strings, "
                                    f"got {_fmt(lab)}")
                    bad = True
            if not isinstance(w, list):
                problems.append(f"{where}.weights: must be a list with one weight per graph, "
                                f"got {_fmt(w)}")
                bad = True
            elif K is not None and len(w) != K:
                problems.append(f"{where}.weights: expected {K} weights (one per graph), "
                                f"got {len(w)}")
                bad = True
            else:
                for j, x in enumerate(w):
                    if not _finite(x):
                        problems.append(f"{where}.weights[{j}]: must be a finite number, "
                                        f"got {_fmt(x)}{_num_hint(x)}")
                        bad = True
                    elif x < 0:
                        problems.append(f"{where}.weights[{j}]: negative weight {x} "
                                        "(edge costs must be >= 0)")
                        bad = True
            if listed is not None:
                for key, lab in (("from", u), ("to", v)):
                    if lookup(lab) is None:
                        problems.append(f"{where}.{key}: unknown node {_fmt(lab)} (not listed "
                                        "in nodes)")
                        bad = True
            if bad:
                continue
            a, b = add_node(u), add_node(v)
            if (a, b) in seen:
                problems.append(f"{where}: duplicate edge {_fmt(u)} -> {_fmt(v)} "
                                f"(first given as edges[{seen[(a, b)]}])")
                continue
            seen[(a, b)] = i
            edge_rows.append((a, b))
            weight_rows.append([float(x) for x in w])

    gi = None
    if goal is not None and "goal" in spec:
        gi = lookup(goal)
        if gi is None and edge_rows:
            problems.append(f"goal: {_fmt(goal)} is not a node of any edge")
        elif gi is None and not edge_rows:
            gi = add_node(goal)

    wait_cost = spec.get("wait_cost")
    if wait_cost is not None and (not _finite(wait_cost) or wait_cost < 0):
        problems.append(f"wait_cost: must be a finite number >= 0, got {_fmt(wait_cost)}"
                        f"{_num_hint(wait_cost)}")
        wait_cost = None

    # red
    red = spec.get("red")
    ammo = 0
    moves_spec: Any = "complete"
    if "red" in spec:
        if not isinstance(red, Mapping):
            problems.append(f"red: expected a mapping {{ammo, moves}}, got {_fmt(red)}")
            red = {}
        _unknown_keys("red", red, _RED_KEYS, problems)
        if "ammo" not in red:
            problems.append("red.ammo: required key is missing")
        else:
            ammo = red["ammo"]
            if not _is_int(ammo) or ammo < 0:
                problems.append(f"red.ammo: must be an integer >= 0, got {_fmt(ammo)}")
                ammo = 0
        moves_spec = red.get("moves", "complete")
        if moves_spec is None:
            moves_spec = "complete"

    red_moves: list[tuple[int, ...]] = []
    if K is not None and len(gnames) == K:
        gidx = {g: i for i, g in enumerate(gnames)}
        if moves_spec == "complete":
            red_moves = [tuple(range(K)) for _ in range(K)]
        elif isinstance(moves_spec, Mapping):
            targets: list[set[int]] = [{k} for k in range(K)]
            for src, dsts in moves_spec.items():
                if src not in gidx:
                    problems.append(f"red.moves.{_key(src)}: unknown graph {_fmt(src)} "
                                    f"(graphs: {', '.join(map(str, gnames))})")
                    continue
                if not isinstance(dsts, list):
                    problems.append(f"red.moves.{_key(src)}: must be a list of graph names, "
                                    f"got {_fmt(dsts)}")
                    continue
                for j, d in enumerate(dsts):
                    if not _is_label(d) or d not in gidx:
                        problems.append(f"red.moves.{_key(src)}[{j}]: unknown graph {_fmt(d)} "
                                        f"(graphs: {', '.join(map(str, gnames))})")
                    else:
                        targets[gidx[src]].add(gidx[d])
            red_moves = [tuple(sorted(t)) for t in targets]
        else:
            problems.append(f"red.moves: must be 'complete' or a mapping graph -> [graphs], "
                            f"got {_fmt(moves_spec)}")

    # robots and start
    robots = spec.get("robots", 1)
    if not _is_int(robots) or robots < 1:
        problems.append(f"robots: must be an integer >= 1, got {_fmt(robots)}")
        robots = 1
    elif robots > MAX_ROBOTS:
        problems.append(f"robots: at most {MAX_ROBOTS} robots are supported, got {robots}")
        robots = 1
    start = spec.get("start")
    start_positions: list[int] = []
    start_graph = 0
    if start is None:
        problems.append("start: required key is missing (start: {positions: [node], graph: name})")
        start = {}
    elif not isinstance(start, Mapping):
        problems.append(f"start: expected a mapping {{positions, graph}}, got {_fmt(start)}")
        start = {}
    else:
        _unknown_keys("start", start, _START_KEYS, problems)
        if "positions" not in start:
            problems.append("start.positions: required key is missing")
    pos = start.get("positions") if isinstance(start, Mapping) else None
    if pos is not None:
        if _is_label(pos):
            pos = [pos]
        if not isinstance(pos, list) or not pos:
            problems.append(f"start.positions: must be a node or a list of nodes, got {_fmt(pos)}")
        elif len(pos) not in (1, robots):
            problems.append(f"start.positions: {len(pos)} nodes given for {robots} robots "
                            "(give one node per robot, or a single node for all)")
        else:
            for j, lab in enumerate(pos):
                idx = lookup(lab) if _is_label(lab) else None
                if idx is None:
                    problems.append(f"start.positions[{j}]: unknown node {_fmt(lab)}")
                else:
                    start_positions.append(idx)
            if len(start_positions) == 1:
                start_positions = start_positions * robots
    if isinstance(start, Mapping) and "graph" in start:
        g = start["graph"]
        if g not in gnames:
            problems.append(f"start.graph: unknown graph {_fmt(g)} "
                            f"(graphs: {', '.join(map(str, gnames))})")
        else:
            start_graph = gnames.index(g)

    if problems or gi is None or K is None:
        return None

    # edges leaving the goal: accepted, and dropped as dominated (docs/theory.md)
    dropped = [seen[e] for e in edge_rows if e[0] == gi and e[1] != gi]
    kept = [j for j, e in enumerate(edge_rows) if not (e[0] == gi and e[1] != gi)]
    edge_rows = [edge_rows[j] for j in kept]
    weight_rows = [weight_rows[j] for j in kept]
    if (gi, gi) in seen and any(w != 0 for w in weight_rows[edge_rows.index((gi, gi))]):
        problems.append(f"edges[{seen[(gi, gi)]}].weights: the goal's self-loop must weigh 0 "
                        "in every graph")

    # every node must reach the goal, or be pruned when the model asks for it
    prune = spec.get("prune_unreachable", False)
    if not isinstance(prune, bool):
        problems.append(f"prune_unreachable: must be true or false, got {_fmt(prune)}")
        prune = False
    n = len(nodes)
    G = nx.DiGraph()
    G.add_nodes_from(range(n))
    G.add_edges_from(edge_rows)
    can_reach = nx.ancestors(G, gi) | {gi}
    stuck = [i for i in range(n) if i not in can_reach]
    pruned: list = []
    if stuck and not prune:
        shown = ", ".join(_fmt(nodes[s]) for s in stuck[:8]) + (", ..." if len(stuck) > 8 else "")
        problems.append(f"edges: node(s) {shown} cannot reach the goal {_fmt(nodes[gi])} "
                        "(set prune_unreachable: true to drop them)")
    elif stuck:
        for j, i in enumerate(start_positions if len(set(start_positions)) > 1
                              else start_positions[:1]):
            if i not in can_reach:
                problems.append(f"start.positions[{j}]: node {_fmt(nodes[i])} cannot reach the "
                                f"goal {_fmt(nodes[gi])} (pruned by prune_unreachable)")
        new_index = {old: new for new, old in enumerate(i for i in range(n) if i in can_reach)}
        pruned = [nodes[i] for i in stuck]
        nodes = [nodes[i] for i in range(n) if i in can_reach]
        kept = [j for j, (a, b) in enumerate(edge_rows) if a in can_reach and b in can_reach]
        edge_rows = [(new_index[edge_rows[j][0]], new_index[edge_rows[j][1]]) for j in kept]
        weight_rows = [weight_rows[j] for j in kept]
        gi = new_index[gi]
        start_positions = [new_index.get(i, 0) for i in start_positions]
        n = len(nodes)
    if problems:
        return None

    # goal loop and wait loops
    explicit = set(edge_rows)
    if (gi, gi) not in explicit:
        edge_rows.append((gi, gi))
        weight_rows.append([0.0] * K)
    if wait_cost is not None:
        for a in range(n):
            if a != gi and (a, a) not in explicit:
                edge_rows.append((a, a))
                weight_rows.append([float(wait_cost)] * K)

    E = np.array(edge_rows, dtype=np.int64).reshape(-1, 2)
    Wt = np.array(weight_rows, dtype=np.float64).reshape(-1, K)

    # zero weights off the goal
    off = ~((E[:, 0] == gi) & (E[:, 1] == gi))
    zero = off & (Wt.min(axis=1) == 0)
    if zero.any():
        labels = [f"{_fmt(nodes[E[e, 0]])} -> {_fmt(nodes[E[e, 1]])}" for e in np.flatnonzero(zero)]
        where = "wait_cost" if all(E[e, 0] == E[e, 1] and (E[e, 0], E[e, 1]) not in explicit
                                   for e in np.flatnonzero(zero)) else "edges"
        msg = (f"{where}: zero weight on edge(s) off the goal ({', '.join(labels[:5])}"
               f"{', ...' if len(labels) > 5 else ''}); the theory needs C_min > 0")
        if discount >= 1.0:
            problems.append(msg + " when discount = 1")
        else:
            warnings.warn(msg + "; the discount condition cannot hold", ModelWarning,
                          stacklevel=3)

    # magnitudes: the value and every stage payoff are sums of at most robots * nodes weights
    # (a path per robot), and the certificates need them far from overflow and underflow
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

    if problems:
        return None

    clean = {
        "name": name,
        "description": description,
        "goal": goal,
        "graphs": list(gnames),
        "edges": [{"from": e["from"], "to": e["to"], "weights": list(e["weights"])}
                  for e in spec["edges"]],
        "red": {"ammo": ammo, "moves": _deepcopy(moves_spec)},
        "robots": robots,
        "start": {"positions": [nodes[i] for i in start_positions]
                  if len(set(start_positions)) > 1 else [nodes[start_positions[0]]],
                  "graph": gnames[start_graph]},
        "discount": raw_discount if raw_discount is not None else "auto",
    }
    if wait_cost is not None:
        clean["wait_cost"] = wait_cost
    if prune:
        clean["prune_unreachable"] = True
    if listed is not None:
        clean["nodes"] = list(listed)
    order = ("name", "description", "goal", "graphs", "nodes", "edges", "wait_cost", "red",
             "robots", "start", "discount", "prune_unreachable")
    clean = {k: clean[k] for k in order if k in clean}
    return Model(
        name=name, nodes=tuple(nodes), goal=gi, graphs=tuple(gnames), edges=E, weights=Wt,
        red_moves=tuple(red_moves), ammo=int(ammo), robots=int(robots),
        start_positions=tuple(start_positions), start_graph=start_graph, discount=discount,
        description=description, spec=clean, dropped_goal_edges=tuple(dropped),
        pruned_nodes=tuple(pruned),
    )
