"""Models from the objects people already have: networkx graphs, weight arrays, graph files.

Every converter builds the specification dictionary of the YAML schema (``docs/models.md``)
and hands it to :meth:`Model.from_dict <adgt.model.Model.from_dict>`, so a converted model is
validated exactly like a YAML file and its problems are the same one-line messages
(``goal: 9 is not a node of any edge``, ...); a message about ``edges[i]`` is followed by the
edge's endpoints (and attribute), since the input has no ``edges`` list to look ``i`` up
in. The specification lists ``nodes`` explicitly, so index ``i`` of
:attr:`Model.W <adgt.model.Model.W>` is the ``i``-th node of the input.
"""

from __future__ import annotations

import numbers
import re
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .errors import ModelError, OptionError
from .model import Model, Node

__all__ = ["spec_from_networkx", "spec_from_arrays", "from_networkx", "from_arrays",
           "read_graph", "import_spec", "GRAPH_FORMATS"]

#: File formats :func:`read_graph` (and ``adgt import``) understand.
GRAPH_FORMATS = ("graphml", "gml", "edgelist")


def _plain(x: Any) -> Any:
    """NumPy scalars as Python numbers (so the specification dumps as YAML); others unchanged."""
    if isinstance(x, bool | np.bool_):
        return x
    if isinstance(x, numbers.Integral):
        return int(x)
    if isinstance(x, numbers.Real):
        return float(x)
    return x


def _common(spec: dict, *, name: str, goal: Any, start: Any, graphs: Sequence, ammo: int,
            moves: Any, robots: int, start_graph: Any, wait_cost: float | None,
            discount: float | str, description: str, prune_unreachable: bool) -> dict:
    spec.update({"name": name, "description": description, "goal": _plain(goal),
                 "graphs": [_plain(g) for g in graphs], "red": {"ammo": ammo, "moves": moves},
                 "robots": robots, "discount": discount})
    positions = start if isinstance(start, list | tuple) else [start]
    spec["start"] = {"positions": [_plain(x) for x in positions]}
    if start_graph is not None:
        spec["start"]["graph"] = start_graph
    if wait_cost is not None:
        spec["wait_cost"] = wait_cost
    if prune_unreachable:
        spec["prune_unreachable"] = True
    return spec




def spec_from_networkx(G: Any, *, weights: str | Sequence[str], goal: Node, start: Any,
                       graphs: Sequence[str] | None = None, name: str = "networkx",
                       ammo: int = 0, moves: Any = "complete", robots: int = 1,
                       start_graph: str | None = None, wait_cost: float | None = None,
                       discount: float | str = "auto", description: str = "",
                       prune_unreachable: bool = False) -> dict:
    """The YAML specification of a networkx graph (see :func:`from_networkx`)."""
    import networkx as nx

    if not isinstance(G, nx.Graph):
        raise ModelError(f"graph: expected a networkx Graph or DiGraph, got {type(G).__name__}")
    if G.is_multigraph():
        raise ModelError("graph: multigraphs are not supported (adgt has one edge per "
                         "ordered pair of nodes); merge the parallel edges first")
    attrs = [weights] if isinstance(weights, str) else list(weights)
    if not attrs:
        raise ModelError("weights: name at least one edge attribute (one per graph)")
    pairs = list(G.edges(data=True))
    found = sorted({str(k) for _, _, d in pairs for k in d})
    for i, a in enumerate(attrs):
        if pairs and all(a not in d for _, _, d in pairs):  # a misspelt name: say it once
            raise ModelError(f"weights[{i}]: no edge has the attribute {a!r} (edge attributes: "
                             f"{', '.join(found) or 'none'})")
    if not G.is_directed():  # an undirected edge is both directions
        pairs += [(v, u, d) for u, v, d in pairs if u != v]
    edges = [{"from": _plain(u), "to": _plain(v), "weights": [_plain(d.get(a)) for a in attrs]}
             for u, v, d in pairs]
    spec = {"nodes": [_plain(x) for x in G.nodes if G.degree(x) > 0], "edges": edges}
    return _common(spec, name=name, goal=goal, start=start,
                   graphs=attrs if graphs is None else graphs, ammo=ammo, moves=moves,
                   robots=robots, start_graph=start_graph, wait_cost=wait_cost,
                   discount=discount, description=description,
                   prune_unreachable=prune_unreachable)


_EDGE_FIELD = re.compile(r"^edges\[(\d+)\](?:\.weights\[(\d+)\])?:")


def _validate(spec: dict, attrs: Sequence[str] | None = None) -> Model:
    """``Model.from_dict``, with each ``edges[i]`` message naming the edge's endpoints too."""
    try:
        return Model.from_dict(spec)
    except ModelError as exc:
        lines = []
        for line in exc.problems:
            m = _EDGE_FIELD.match(line)
            if m:
                e = spec["edges"][int(m.group(1))]
                what = f"edge {e['from']!r} -> {e['to']!r}"
                if m.group(2) is not None and attrs is not None:
                    what += f", attribute {attrs[int(m.group(2))]!r}"
                line = f"{line} ({what})"
            lines.append(line)
        raise ModelError(lines, source=exc.source) from None


def from_networkx(G: Any, *, weights: str | Sequence[str], goal: Node, start: Any,
                  **options: Any) -> Model:
    """A model from a ``networkx.DiGraph`` (a ``Graph``'s edges go both ways).

    Parameters
    ----------
    G : networkx.Graph or networkx.DiGraph
        Nodes are the labels (integers or strings); nodes without any edge are left out.
    weights : str or list of str
        One edge attribute per graph: ``W^k_{ij}`` is ``G[i][j][weights[k]]``.
    goal : Node
        The goal node N.
    start : Node or list of Node
        Start node of every robot, or one node per robot.
    graphs : list of str, optional
        Graph names (default: the attribute names).
    name, description : str
        Identification.
    ammo : int
        Red's ammo :math:`\\bar\\alpha` (default 0).
    moves : "complete" or mapping
        Red's action graph (``red.moves`` of the YAML schema).
    robots : int
        Number of blue robots M.
    start_graph : str, optional
        Graph at the start (default: the first).
    wait_cost : float, optional
        Adds a waiting self-loop of this weight at every node without one.
    discount : float or "auto"
        The discount factor :math:`\\gamma`.
    prune_unreachable : bool
        Remove the nodes that cannot reach the goal instead of refusing the model.

    Raises
    ------
    ModelError
        The messages of a YAML model, each ``edges[i]`` one followed by the edge and attribute
        (a missing attribute: ``edges[4].weights[1]: must be a finite number, got None
        (edge 3 -> 4, attribute 'night')``).

    Examples
    --------
    >>> import networkx as nx
    >>> G = nx.DiGraph()
    >>> G.add_edge(1, 2, day=2, night=5); G.add_edge(2, 3, day=4, night=1)
    >>> from_networkx(G, weights=["day", "night"], goal=3, start=1).graphs
    ('day', 'night')
    """
    attrs = [weights] if isinstance(weights, str) else list(weights)
    return _validate(spec_from_networkx(G, weights=weights, goal=goal, start=start, **options),
                     attrs)


def spec_from_arrays(W: Any, *, goal: Node | None = None, start: Any = None,
                     labels: Sequence[Node] | None = None, graphs: Sequence[str] | None = None,
                     name: str = "arrays", ammo: int = 0, moves: Any = "complete",
                     robots: int = 1, start_graph: str | None = None,
                     wait_cost: float | None = None, discount: float | str = "auto",
                     description: str = "", prune_unreachable: bool = False) -> dict:
    """The YAML specification of a (K, N, N) weight array (see :func:`from_arrays`)."""
    arr = np.asarray(W, dtype=float) if not isinstance(W, np.ndarray) else W
    if arr.ndim == 2:
        arr = arr[None]
    if arr.ndim != 3 or arr.shape[1] != arr.shape[2] or 0 in arr.shape:
        raise ModelError(f"W: expected an array of shape (K, N, N) (or (N, N) for K = 1), "
                         f"got shape {tuple(np.shape(W))}")
    K, N, _ = arr.shape
    arr = arr.astype(float)
    if labels is None:
        labels = list(range(1, N + 1))  # the paper's 1..N
    labels = [_plain(x) for x in labels]
    if len(labels) != N:
        raise ModelError(f"labels: expected {N} node labels (one per row of W), "
                         f"got {len(labels)}")
    graphs = [f"g{k + 1}" for k in range(K)] if graphs is None else list(graphs)
    present = ~np.isnan(arr) & ~np.isposinf(arr)  # -inf is kept: a negative weight
    mixed = present.any(axis=0) & ~present.all(axis=0)
    if mixed.any():
        i, j = map(int, np.argwhere(mixed)[0])
        k = int(np.flatnonzero(~present[:, i, j])[0])
        raise ModelError(f"W[{k}, {i}, {j}]: no edge {labels[i]!r} -> {labels[j]!r} in graph "
                         f"{k} but an edge in another graph (the K graphs share their edges)")
    edges = [{"from": labels[i], "to": labels[j], "weights": arr[:, i, j].tolist()}
             for i, j in np.argwhere(present[0]).tolist()]
    spec = {"nodes": labels, "edges": edges}
    return _common(spec, name=name, goal=labels[-1] if goal is None else goal,
                   start=labels[0] if start is None else start, graphs=graphs, ammo=ammo,
                   moves=moves, robots=robots, start_graph=start_graph, wait_cost=wait_cost,
                   discount=discount, description=description,
                   prune_unreachable=prune_unreachable)


def from_arrays(W: Any, *, goal: Node | None = None, start: Any = None, **options: Any) -> Model:
    """A model from the paper's weight matrices :math:`W^1..W^K`.

    Parameters
    ----------
    W : array_like, shape (K, N, N) or (N, N)
        ``W[k, i, j]`` is :math:`W^{k+1}_{ij}`; ``inf`` or ``nan`` means no edge (in every
        graph: the graphs share their edges).
    goal : Node, optional
        The goal (default: the last node, the paper's N).
    start : Node or list of Node, optional
        Start node(s) (default: the first node).
    labels : list of Node, optional
        Node labels in row order (default ``1..N``).
    graphs : list of str, optional
        Graph names (default ``g1..gK``).
    name, description : str
        Identification.
    ammo : int
        Red's ammo :math:`\\bar\\alpha` (default 0).
    moves : "complete" or mapping
        Red's action graph (``red.moves`` of the YAML schema).
    robots : int
        Number of blue robots M.
    start_graph : str, optional
        Graph at the start (default: the first).
    wait_cost : float, optional
        Adds a waiting self-loop of this weight at every node without one.
    discount : float or "auto"
        The discount factor :math:`\\gamma`.
    prune_unreachable : bool
        Remove the nodes that cannot reach the goal instead of refusing the model.

    Raises
    ------
    ModelError
        ``W: expected an array of shape (K, N, N) ...`` for a wrong shape, else the messages of
        a YAML model, each ``edges[i]`` one followed by the edge (``edges[2].weights[0]:
        negative weight -1.0 (edge costs must be >= 0) (edge 1 -> 3)``).

    Examples
    --------
    >>> import numpy as np
    >>> inf = np.inf
    >>> W = [[[inf, 2, 5], [inf, inf, 1], [inf, inf, 0]]]
    >>> from_arrays(W, wait_cost=1).nodes
    (1, 2, 3)
    """
    return _validate(spec_from_arrays(W, goal=goal, start=start, **options))


# ---------------------------------------------------------------------- files
def _int_labels(G: Any) -> Any:
    """Relabel string nodes that all spell integers (as graph files store them) to integers."""
    import networkx as nx

    try:
        mapping = {x: int(x) for x in G.nodes if isinstance(x, str)}
    except ValueError:
        return G
    if any(str(v) != k for k, v in mapping.items()):  # "01" stays text
        return G
    return nx.relabel_nodes(G, mapping, copy=True) if mapping else G


def read_graph(path: str | Path, fmt: str, *, weights: Sequence[str] = (),
               directed: bool = True) -> Any:
    """Read a graph file with networkx's readers.

    Parameters
    ----------
    path : str or Path
        The file.
    fmt : {"graphml", "gml", "edgelist"}
        ``graphml`` and ``gml`` say themselves whether they are directed; an ``edgelist`` has
        one edge per line, ``FROM TO W1 .. WK`` (the columns named by ``weights``).
    weights : list of str
        Names of the edge-list weight columns.
    directed : bool
        Whether an edge list is directed (default) or each line is both directions.

    Returns
    -------
    networkx.Graph or networkx.DiGraph
        Node labels that all spell integers become integers.
    """
    import networkx as nx

    if fmt not in GRAPH_FORMATS:
        raise OptionError(f"fmt: unknown format {fmt!r}; choose one of "
                          f"{', '.join(GRAPH_FORMATS)}")
    p = Path(path)
    if not p.is_file():
        raise ModelError("file: no such file" if not p.exists() else
                         "file: is a directory, expected a graph file", source=str(path))
    try:
        if fmt == "graphml":
            G = nx.read_graphml(p)
        elif fmt == "gml":
            G = nx.read_gml(p, label="label")
        else:
            G = nx.read_edgelist(p, create_using=nx.DiGraph if directed else nx.Graph,
                                 data=[(w, float) for w in weights])
    except (nx.NetworkXError, ValueError, TypeError, IndexError, KeyError, OSError,
            UnicodeDecodeError) as exc:  # the readers' many ways of saying "bad file"
        text = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise ModelError(f"{fmt}: cannot read the file ({text})", source=str(path)) from None
    except Exception as exc:  # xml.etree's ParseError and friends
        if type(exc).__name__ != "ParseError":
            raise
        raise ModelError(f"{fmt}: cannot read the file ({exc})", source=str(path)) from None
    return _int_labels(G)


def _node_arg(G: Any, text: Any) -> Any:
    """A node given on the command line: an integer label when the graph has one."""
    if isinstance(text, str) and text not in G and text.lstrip("-").isdigit() \
            and int(text) in G:
        return int(text)
    return text


def import_spec(path: str | Path, fmt: str, *, weights: Sequence[str], goal: Any, start: Any,
                directed: bool = True, name: str | None = None, **options: Any) -> dict:
    """The YAML specification of a graph file (``adgt import``).

    Reads the file with :func:`read_graph`, then builds the specification as
    :func:`spec_from_networkx` does; ``goal`` and ``start`` may be given as text.
    """
    G = read_graph(path, fmt, weights=weights, directed=directed)
    goal = _node_arg(G, goal)
    start = [_node_arg(G, x) for x in start] if isinstance(start, list | tuple) \
        else _node_arg(G, start)
    spec = spec_from_networkx(G, weights=list(weights), goal=goal, start=start,
                              name=name or Path(path).stem, **options)
    try:
        _validate(spec, list(weights))
    except ModelError as exc:
        raise ModelError(exc.problems, source=str(path)) from None
    return spec
