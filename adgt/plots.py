"""Pictures of games, equilibria and trajectories (matplotlib, no display needed).

Four figures, each a :class:`matplotlib.figure.Figure` you can save with ``fig.savefig``:

* :func:`draw_model`: the K graphs side by side with their edge weights (colour and width grow
  with the weight, on one scale for all graphs), the goal in gold, the start in blue, and red's
  action graph (which graphs red may switch to from which).
* :func:`draw_policy`: an equilibrium at one state: blue's mixed moves as arrows on the current
  graph (width and label = expected number of robots taking the edge), red's mixed choice of
  the next graph as bars, and blue's joint moves as a list.
* :func:`draw_sensitivity`: a tornado of the largest value gradients and the gradient as edge
  widths on each graph (:func:`adgt.sensitivity`).
* :func:`draw_trajectory`: the robots' positions at a few steps of a play, with the current
  graph, red's remaining ammo and the cost so far, and arrows for the last two moves (solid:
  the step just taken, dotted: the one before), as the paper's Figure bigGameSolution.

Layouts are deterministic: ``"layered"`` (default) puts nodes in columns by hop distance from
the start (the goal last) and orders each column by the barycentre of its neighbours;
``"spring"`` is networkx's spring layout with a fixed ``seed``. The same model always gives
the same picture.

matplotlib is an optional dependency (``pip install "adgt[plot]"``); it is imported when a
function of this module is called, with the non-interactive Agg backend unless another
backend was already selected.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import networkx as nx
import numpy as np

from .errors import AdgtError, OptionError
from .model import Model

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from .result import SolveResult

__all__ = [
    "IMAGE_FORMATS",
    "LAYOUTS",
    "WHATS",
    "TrajectoryStep",
    "check_output_path",
    "draw",
    "draw_model",
    "draw_policy",
    "draw_sensitivity",
    "draw_trajectory",
    "node_layout",
    "save_figure",
    "trajectory_steps",
]

#: Names accepted by ``layout=``.
LAYOUTS = ("layered", "spring")

_BLUE = "#1f5fbf"
_GOAL_FILL = "#ffd54f"
_START_FILL = "#cfe0ff"
_NODE_FILL = "#ffffff"
_RED = "#c62828"
_FADED = 0.35
_FONT = 10.0


def _plt():
    """Import pyplot lazily, on the Agg backend unless one was chosen already."""
    try:
        import matplotlib
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise AdgtError("plots need matplotlib: pip install 'adgt[plot]'") from exc
    if "matplotlib.pyplot" not in __import__("sys").modules:
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


# ---------------------------------------------------------------------------- layout
def _digraph(model: Model) -> nx.DiGraph:
    G = nx.DiGraph()
    G.add_nodes_from(range(model.num_nodes))
    G.add_edges_from((int(a), int(b)) for a, b in model.edges.tolist() if a != b)
    return G


def node_layout(model: Model, layout: str = "layered", seed: int = 0) -> dict[int, tuple]:
    """Deterministic 2-D positions of the model's nodes (keys are node indices).

    Parameters
    ----------
    model : Model
        The scenario.
    layout : {"layered", "spring"}
        ``"layered"`` (a Sugiyama-style drawing): nodes in columns, the goal in the last one.
        For an acyclic graph a node's column is the length of the longest path reaching it,
        so every edge points right; otherwise it is the hop distance from the start nodes.
        Edges spanning several columns get placeholder slots in the columns they cross, and
        each column is ordered by the barycentre of its neighbours (four sweeps).
        ``"spring"``: :func:`networkx.spring_layout` with ``seed``.
    seed : int
        Seed of the spring layout (ignored by ``"layered"``).

    Returns
    -------
    dict
        ``{node index: (x, y)}``.

    Raises
    ------
    OptionError
        For an unknown layout name.

    Examples
    --------
    >>> import adgt
    >>> m = adgt.load_model("models/two-branches.yaml")
    >>> pos = node_layout(m)
    >>> pos[m.node_index(1)][0] < pos[m.goal][0]
    True
    """
    return _layout(model, layout, seed)[0]


def _layout(model: Model, layout: str, seed: int) -> tuple[dict[int, tuple], dict[tuple, tuple]]:
    """Node positions, and for long edges the point their curve should pass through."""
    if layout not in LAYOUTS:
        raise OptionError(f"layout: unknown layout {layout!r}; choose one of {', '.join(LAYOUTS)}")
    G = _digraph(model)
    if layout == "spring":
        return _spring_positions(G, seed), {}
    layer = _node_columns(model, G)
    H, chains = _with_placeholders(G, layer)
    ys = _column_heights(H, layer)
    pos = {n: (float(layer[n]), ys[n]) for n in G.nodes}
    return pos, _bend_points(chains, layer, ys)


def _spring_positions(G: nx.DiGraph, seed: int) -> dict[int, tuple]:
    """Spring layout rescaled so that neighbouring nodes sit about 1.4 units apart."""
    raw = nx.spring_layout(G, seed=seed)
    xy = np.array([raw[n] for n in G.nodes], dtype=float).reshape(-1, 2)
    if len(xy) > 1:
        dist = np.linalg.norm(xy[:, None, :] - xy[None, :, :], axis=2)
        np.fill_diagonal(dist, np.inf)
        xy *= 1.4 / max(float(np.median(dist.min(axis=1))), 1e-9)
    return {int(n): (float(x), float(y)) for n, (x, y) in zip(G.nodes, xy, strict=True)}


def _node_columns(model: Model, G: nx.DiGraph) -> dict[Any, int]:
    """Column of every node: longest-path layering (hops from the start with cycles), the
    goal last, unreachable nodes by their distance to the goal."""
    starts = sorted(set(model.start_positions))
    if nx.is_directed_acyclic_graph(G):
        # longest-path layering: every edge points to a later column
        hop: dict[int, int] = {}
        for n in nx.lexicographical_topological_sort(G):
            hop[n] = max((hop[u] + 1 for u in G.predecessors(n) if u in hop), default=0)
    else:  # with cycles: hop distance from the start nodes
        hop = dict(nx.multi_source_dijkstra_path_length(G, starts, weight=lambda u, v, d: 1))
    hop = {n: d for n, d in hop.items() if n != model.goal}
    to_goal = nx.single_source_shortest_path_length(G.reverse(copy=False), model.goal)
    last = max([*hop.values(), 0]) + 1  # the goal gets the last column
    layer: dict[Any, int] = {}
    for n in G.nodes:
        if n == model.goal:
            layer[n] = last
        elif n in hop:
            layer[n] = min(hop[n], last - 1)
        else:  # unreachable from the start: place it by its distance to the goal
            layer[n] = max(0, last - to_goal.get(n, last))
    return layer


def _with_placeholders(G: nx.DiGraph, layer: dict[Any, int]) -> tuple[nx.DiGraph, dict]:
    """``G`` with placeholder ("dummy") nodes on edges spanning several columns (their columns
    are added to ``layer``), and each long edge's chain of placeholders."""
    H = nx.DiGraph()
    H.add_nodes_from(G.nodes)
    chains: dict[tuple, list] = {}
    for u, v in sorted(G.edges):
        if layer[v] - layer[u] > 1:
            chain = [("dummy", u, v, c) for c in range(layer[u] + 1, layer[v])]
            for d in chain:
                layer[d] = d[3]
            nx.add_path(H, [u, *chain, v])
            chains[(u, v)] = chain
        else:
            H.add_edge(u, v)
    return H, chains


def _column_heights(H: nx.DiGraph, layer: dict[Any, int]) -> dict[Any, float]:
    """Height of every node of ``H`` in its column, ordered by the barycentre heuristic."""
    columns: dict[int, list] = {}
    for n in sorted(H.nodes, key=lambda n: (isinstance(n, tuple), str(n) if isinstance(n, tuple)
                                            else n)):
        columns.setdefault(layer[n], []).append(n)
    ys: dict[Any, float] = {}

    def place() -> None:
        for col in columns.values():
            h = len(col)
            for i, n in enumerate(col):
                ys[n] = (h - 1) / 2.0 - i

    place()
    order = sorted(columns)
    for sweep in range(4):  # barycentre heuristic: forward on predecessors, back on successors
        forward = sweep % 2 == 0
        for c in (order[1:] if forward else order[::-1][1:]):
            col = columns[c]

            def bary(n: Any, forward: bool = forward) -> float:
                nbrs = H.predecessors(n) if forward else H.successors(n)
                near = [ys[m] for m in nbrs if layer[m] != layer[n]]
                return -float(np.mean(near)) if near else -ys[n]

            keyed = sorted(col, key=lambda n: (bary(n), str(n)))
            col[:] = keyed
            place()
    return ys


def _bend_points(chains: dict, layer: dict[Any, int], ys: dict[Any, float]) -> dict[tuple, tuple]:
    """The point each long edge's curve passes through: its middle placeholder."""
    bends = {}
    for e, chain in chains.items():
        mid = chain[len(chain) // 2] if len(chain) % 2 else None
        if mid is not None:
            bends[e] = (float(layer[mid]), ys[mid])
        else:  # even number of placeholders: between the two middle ones
            a, b = chain[len(chain) // 2 - 1], chain[len(chain) // 2]
            bends[e] = ((layer[a] + layer[b]) / 2.0, (ys[a] + ys[b]) / 2.0)
    return bends


# ---------------------------------------------------------------------------- drawing helpers
def _label(model: Model, i: int) -> str:
    return str(model.nodes[i])


def _weight_text(w: float) -> str:
    return f"{w:g}"


@dataclass(frozen=True)
class _Scale:
    """One colour and width scale for the edge weights of every graph of a model."""

    lo: float
    hi: float

    def unit(self, w: float) -> float:
        return 0.0 if self.hi <= self.lo else (w - self.lo) / (self.hi - self.lo)

    def color(self, w: float):
        return _cmap()(self.unit(w))

    def width(self, w: float) -> float:
        return 1.2 + 2.8 * self.unit(w)


def _cmap():
    from matplotlib.colors import LinearSegmentedColormap

    return LinearSegmentedColormap.from_list("adgt_cost", ["#7fa7d9", "#f0a050", "#c62828"])


def _scale(model: Model) -> _Scale:
    off = model.edges[:, 0] != model.edges[:, 1]
    w = model.weights[off]
    return _Scale(float(w.min()), float(w.max())) if w.size else _Scale(0.0, 1.0)


def _curved(model: Model) -> set[tuple[int, int]]:
    pairs = {(int(a), int(b)) for a, b in model.edges.tolist() if a != b}
    return {(a, b) for a, b in pairs if (b, a) in pairs}


def _rad(pos: Mapping, a: Any, b: Any, curved: set, bends: Mapping | None = None) -> float:
    if (a, b) in curved:
        return 0.18  # both directions exist: bend each to its own side
    if bends and (a, b) in bends:
        # the arc3 curve's midpoint is mid + rad/2 * (dy, -dx): make it the placeholder slot
        (x1, y1), (x2, y2) = pos[a], pos[b]
        mx, my = bends[(a, b)]
        dx, dy = x2 - x1, y2 - y1
        n2 = dx * dx + dy * dy
        if n2 > 0:
            rad = 2.0 * ((mx - (x1 + x2) / 2) * dy - (my - (y1 + y2) / 2) * dx) / n2
            return float(np.clip(rad, -0.6, 0.6))
    if pos[a][0] == pos[b][0] and abs(pos[a][1] - pos[b][1]) > 1.5:
        return 0.35  # an edge along a column would cross the nodes between its ends
    return 0.0


def _on_arc(pa: tuple, pb: tuple, rad: float, s: float) -> tuple[float, float]:
    """Point at parameter s of matplotlib's ``arc3`` Bezier curve from pa to pb."""
    (x1, y1), (x2, y2) = pa, pb
    cx, cy = (x1 + x2) / 2 + rad * (y2 - y1), (y1 + y2) / 2 - rad * (x2 - x1)
    u = 1.0 - s
    return (u * u * x1 + 2 * u * s * cx + s * s * x2, u * u * y1 + 2 * u * s * cy + s * s * y2)


def _arrows(ax: Axes, pos: Mapping, boxes: Mapping, edges: Sequence[tuple], *, colors,
            widths, labels: Mapping[tuple, str] | None = None, curved: set = frozenset(),
            alpha: float = 1.0, style: str = "solid", fontsize: float = 8.0,
            label_color: str = "black", label_at: float = 0.5, zorder: float = 3,
            bends: Mapping | None = None, label_side: float = 1.0) -> None:
    """Arrows between node boxes, clipped at the boxes, with optional labels on them."""
    from matplotlib.patches import FancyArrowPatch

    for i, (a, b) in enumerate(edges):
        rad = _rad(pos, a, b, curved, bends)
        ax.add_patch(FancyArrowPatch(
            pos[a], pos[b], patchA=boxes[a].get_bbox_patch(), patchB=boxes[b].get_bbox_patch(),
            shrinkA=1.0, shrinkB=1.5, arrowstyle="-|>", mutation_scale=9 + 2.2 * widths[i],
            color=colors[i], linewidth=widths[i], linestyle=style, alpha=alpha,
            connectionstyle=f"arc3,rad={rad}", zorder=zorder))
        if labels and (a, b) in labels:
            x, y = _on_arc(pos[a], pos[b], rad, label_at)
            # beside the line, on the side the arc bends to, so arrowheads stay visible
            dx, dy = pos[b][0] - pos[a][0], pos[b][1] - pos[a][1]
            norm = math.hypot(dx, dy) or 1.0
            off = (7.0 * label_side * dy / norm, -7.0 * label_side * dx / norm)
            ax.annotate(labels[(a, b)], (x, y), xytext=off, textcoords="offset points",
                        ha="center", va="center", fontsize=fontsize, color=label_color,
                        zorder=zorder + 2,
                        bbox={"boxstyle": "round,pad=0.1", "fc": "white", "ec": "none",
                              "alpha": 0.8})


def _draw_nodes(ax: Axes, model: Model, pos: dict, *, fills: Mapping[int, str] | None = None,
                fontsize: float = _FONT) -> dict:
    """Nodes as labelled boxes (the goal gold); returns the Text artists by node index.

    The boxes are drawn *below* the arrows (which are clipped at them), so that their
    outlines are positioned before the arrows are clipped in the same draw pass.
    """
    fills = fills or {}
    boxes = {}
    for i, (x, y) in pos.items():
        goal = i == model.goal
        fc = _GOAL_FILL if goal else fills.get(i, _NODE_FILL)
        boxes[i] = ax.text(x, y, _label(model, i), ha="center", va="center", fontsize=fontsize,
                           fontweight="bold" if goal else "normal", zorder=2,
                           bbox={"boxstyle": "round,pad=0.35", "fc": fc,
                                 "ec": "#8d6e00" if goal else "#333333",
                                 "lw": 1.6 if goal else 1.0})
    return boxes


def _wait_notes(model: Model, k: int) -> tuple[str, dict[int, float]]:
    """Subtitle about waiting in graph k, and the nodes whose waiting cost differs from it."""
    loops = {int(a): float(model.weights[e, k]) for e, (a, b) in enumerate(model.edges.tolist())
             if a == b and a != model.goal}
    if not loops:
        return "no waiting", {}
    common, _ = Counter(loops.values()).most_common(1)[0]
    others = {n: w for n, w in loops.items() if w != common}
    missing = model.num_nodes - 1 - len(loops)
    text = f"waiting costs {_weight_text(common)}"
    if others:
        text += " (except where marked)"
    if missing:
        text += f"; {missing} node(s) cannot wait"
    return text, others


def _frame(ax: Axes, pos: Mapping, pad_x: float = 0.35, pad_y: float = 0.45) -> None:
    xs = [p[0] for p in pos.values()]
    ys = [p[1] for p in pos.values()]
    ax.set_xlim(min(xs) - pad_x, max(xs) + pad_x)
    ax.set_ylim(min(ys) - pad_y, max(ys) + pad_y)
    ax.set_aspect("equal", adjustable="box")  # arcs are computed in data units
    ax.set_axis_off()


def _draw_graph(ax: Axes, model: Model, k: int, pos: dict, *, scale: _Scale,
                faded: bool = False, fills: Mapping[int, str] | None = None,
                show_waits: bool = True, title: str | None = None,
                bends: Mapping | None = None) -> dict:
    """One graph G^k: edges coloured and labelled by weight, nodes as labelled boxes."""
    W = model.W[k]
    edges = [(int(a), int(b)) for a, b in model.edges.tolist() if a != b]
    boxes = _draw_nodes(ax, model, pos, fills=fills)
    ws = [float(W[a, b]) for a, b in edges]
    _arrows(ax, pos, boxes, edges, colors=[scale.color(w) for w in ws],
            widths=[scale.width(w) for w in ws],
            labels={e: _weight_text(w) for e, w in zip(edges, ws, strict=True)},
            curved=_curved(model), bends=bends,
            alpha=_FADED if faded else 1.0, label_color="#888888" if faded else "black")
    note, others = _wait_notes(model, k)
    if show_waits:
        for n, w in others.items():
            x, y = pos[n]
            ax.annotate(f"wait {_weight_text(w)}", (x, y), xytext=(0, -14),
                        textcoords="offset points", ha="center", va="top", fontsize=7.5,
                        color="#555555", zorder=5)
    if title is not None:
        ax.set_title(f"{title}\n{note}", fontsize=10)
    _frame(ax, pos)
    return boxes


def _draw_red_graph(ax: Axes, model: Model, current: int | None = None) -> None:
    """Red's action graph: one square per graph, arrows for the switches red may make."""
    K = model.num_graphs
    if K == 1:
        pos = {0: (0.0, 0.0)}
    elif K == 2:
        pos = {0: (-1.0, 0.0), 1: (1.0, 0.0)}
    else:
        pos = {k: (1.15 * math.cos(math.pi / 2 - 2 * math.pi * k / K),
                   math.sin(math.pi / 2 - 2 * math.pi * k / K)) for k in range(K)}
    cur = model.start_graph if current is None else current
    boxes = {}
    for k, (x, y) in pos.items():
        boxes[k] = ax.text(x, y, str(model.graphs[k]), ha="center", va="center",
                           fontsize=_FONT, zorder=2,
                           bbox={"boxstyle": "square,pad=0.45",
                                 "fc": "#fdecea" if k == cur else "white", "ec": _RED,
                                 "lw": 2.2 if k == cur else 1.0})
    edges = [(k, j) for k in range(K) for j in model.red_moves[k] if j != k]
    both = {(a, b) for a, b in edges if (b, a) in edges}
    _arrows(ax, pos, boxes, edges, colors=[_RED] * len(edges), widths=[1.3] * len(edges),
            curved=both)
    ax.set_title(f"red's action graph (ammo {model.ammo})\neach switch costs 1 ammo",
                 fontsize=10)
    _frame(ax, pos, pad_x=0.75, pad_y=0.45)


def _panel_size(pos: Mapping, model: Model | None = None) -> tuple[float, float]:
    """Inches for one graph panel: about 1 per layout unit, more for dense graphs."""
    xs = [p[0] for p in pos.values()]
    ys = [p[1] for p in pos.values()]
    grow = 1.0
    if model is not None:  # many edges per node need room for their labels
        moves = int(np.count_nonzero(model.edges[:, 0] != model.edges[:, 1]))
        grow = float(np.clip(moves / (1.6 * model.num_nodes), 1.0, 1.5))
    return (max(3.2, grow * 0.95 * (max(xs) - min(xs) + 1) + 0.4),
            max(2.6, grow * 0.8 * (max(ys) - min(ys) + 1) + 0.8))


def _suptitle(fig: Figure, text: str) -> None:
    """A figure title with room below it (constrained layout leaves almost none)."""
    fig.suptitle(text, fontsize=11)
    engine = fig.get_layout_engine()
    if engine is not None and hasattr(engine, "set"):
        engine.set(h_pad=0.12)


def _start_fills(model: Model) -> dict[int, str]:
    return {i: _START_FILL for i in set(model.start_positions) if i != model.goal}


def _robot_badges(ax: Axes, model: Model, pos: dict, nodes: Iterable[int]) -> None:
    """A blue badge above each node with the number of robots on it."""
    for n, c in sorted(Counter(int(v) for v in nodes).items()):
        x, y = pos[n]
        text = "1 robot" if c == 1 else f"{c} robots"
        ax.annotate(text, (x, y), xytext=(0, 15), textcoords="offset points", ha="center",
                    va="bottom", fontsize=7.5, color="white", fontweight="bold", zorder=6,
                    bbox={"boxstyle": "round,pad=0.25", "fc": _BLUE, "ec": "none"})


def _scale_bar(fig: Figure, scale: _Scale, axes: Sequence[Axes]) -> None:
    import matplotlib as mpl
    from matplotlib.colors import Normalize

    if scale.hi <= scale.lo:
        return
    sm = mpl.cm.ScalarMappable(norm=Normalize(scale.lo, scale.hi), cmap=_cmap())
    cb = fig.colorbar(sm, ax=list(axes), orientation="horizontal", fraction=0.04, pad=0.02,
                      aspect=40, shrink=0.5)
    cb.set_label("edge weight (cost of the edge in that graph)", fontsize=8)
    cb.ax.tick_params(labelsize=7)


# ---------------------------------------------------------------------------- draw_model
def _model_figure(model: Model, pos: Mapping) -> tuple[Figure, list[Axes]]:
    """A new figure for :func:`draw_model`: one panel per graph, then red's action graph (one
    row, or a grid when a row would be wider than 20 inches); unused cells switched off."""
    plt = _plt()
    K = model.num_graphs
    w, h = _panel_size(pos, model)
    red_w = 3.4
    if K * w + red_w <= 20.0:  # one row: the K graphs, then red's action graph
        fig, grid = plt.subplots(1, K + 1, figsize=(K * w + red_w, h + 1.4),
                                 layout="constrained", squeeze=False,
                                 gridspec_kw={"width_ratios": [w] * K + [red_w]})
    else:  # a grid, red's action graph in the last cell
        ncols = min(K + 1, max(2, int(18.0 // w)))
        nrows = math.ceil((K + 1) / ncols)
        fig, grid = plt.subplots(nrows, ncols, figsize=(w * ncols, (h + 0.9) * nrows + 0.5),
                                 layout="constrained", squeeze=False)
    axes = list(grid.flat)
    for extra in axes[K + 1:]:
        extra.set_axis_off()
    return fig, axes


def draw_model(model: Model, ax: Axes | Sequence[Axes] | None = None, *,
               layout: str = "layered", seed: int = 0, graph: str | int | None = None) -> Figure:
    """Draw a model: its K graphs side by side, and red's action graph.

    Parameters
    ----------
    model : Model
        The scenario.
    ax : matplotlib Axes or sequence of K + 1 Axes, optional
        Where to draw. ``None`` (default) makes a new figure with one panel per graph plus
        red's action graph. A single Axes draws one graph only (``graph``, default the start
        graph); a sequence of K + 1 Axes receives the K graphs then red's action graph.
    layout : {"layered", "spring"}
        Node layout (see :func:`node_layout`); both are deterministic.
    seed : int
        Seed of the spring layout.
    graph : str or int, optional
        With a single ``ax``: the graph (name or index) to draw.

    Returns
    -------
    matplotlib.figure.Figure
        The figure drawn on.

    Notes
    -----
    Edge colour and width grow with the weight, on one scale shared by all graphs, so the edges
    red can make expensive stand out; every weight is also written on its edge. The goal is
    gold, the start node(s) light blue; waiting costs are given under each panel's title.

    Examples
    --------
    >>> import adgt
    >>> from adgt.plots import draw_model
    >>> fig = draw_model(adgt.load_model("models/two-branches.yaml"))
    >>> len(fig.axes) >= 3    # two graphs, red's action graph (and the weight scale)
    True
    """
    pos, bends = _layout(model, layout, seed)
    scale = _scale(model)
    K = model.num_graphs
    fills = _start_fills(model)
    if ax is not None and not isinstance(ax, Sequence):
        k = model.start_graph if graph is None else model.graph_index(graph)
        _draw_graph(ax, model, k, pos, scale=scale, fills=fills, title=str(model.graphs[k]),
                    bends=bends)
        return ax.figure
    if ax is None:
        fig, axes = _model_figure(model, pos)
    else:
        axes = list(ax)
        if len(axes) != K + 1:
            raise OptionError(f"ax: expected {K + 1} axes (one per graph and red's action "
                              f"graph), got {len(axes)}")
        fig = axes[0].figure
    for k in range(K):
        title = f"{model.graphs[k]}" + ("  (start)" if k == model.start_graph else "")
        _draw_graph(axes[k], model, k, pos, scale=scale, fills=fills, title=title,
                    bends=bends)
    _draw_red_graph(axes[K], model)
    start = ", ".join(_label(model, i) for i in model.start_positions)
    _suptitle(fig, f"{model.name}: {model.robots} robot(s) start at [{start}] on "
              f"{model.graphs[model.start_graph]}; goal {_label(model, model.goal)}; "
              f"red has {model.ammo} ammo")
    if ax is None:
        _scale_bar(fig, scale, axes[:K])
    return fig


# ---------------------------------------------------------------------------- draw_policy
def _blue_edge_mass(sol: SolveResult, state) -> tuple[Counter, list[tuple[float, str]]]:
    """Expected number of robots on each move (u, v), and the joint moves as text lines."""
    mass = Counter(sol.edge_robots(state))
    lines = []
    for entry in sol.strategies(state)["blue"]:
        q = float(entry["probability"])
        moves = ", ".join(f"{u}->{v}" if u != v else f"{u} waits" for u, v in entry["moves"])
        lines.append((q, moves))
    return mass, lines


def _draw_blue_moves(ax: Axes, model: Model, k: int, pos: dict, bends: Mapping, *,
                     scale: _Scale, nodes: list[int], mass: Counter) -> None:
    """Blue's panel of :func:`draw_policy`: graph k faded, an arrow per edge with the expected
    number of robots on it, the waits next to their nodes, and the robots' badges."""
    fills = {i: _START_FILL for i in set(nodes) if i != model.goal}
    boxes = _draw_graph(ax, model, k, pos, scale=scale, faded=True, fills=fills,
                        show_waits=False, bends=bends)
    moves = [(u, v) for (u, v) in mass if u != v]
    if moves:
        _arrows(ax, pos, boxes, moves, colors=[_BLUE] * len(moves),
                widths=[1.5 + 4.5 * min(mass[e] / max(model.robots, 1), 1.0) for e in moves],
                labels={e: f"{mass[e]:.3g}" for e in moves}, curved=_curved(model),
                fontsize=9, label_color=_BLUE, label_at=0.45, zorder=3.5, bends=bends,
                label_side=-1.0)
    for (u, v), q in mass.items():
        if u == v and u != model.goal:  # robots at the goal stay there for free
            x, y = pos[u]
            ax.annotate(f"wait {q:.3g}", (x, y), xytext=(0, -16), textcoords="offset points",
                        ha="center", va="top", fontsize=8.5, color=_BLUE, fontweight="bold",
                        zorder=6)
    _robot_badges(ax, model, pos, nodes)
    what = "probability of each move" if model.robots == 1 else \
        "expected number of robots on each move"
    ax.set_title(f"blue on {model.graphs[k]}: {what}", fontsize=10)


def _draw_red_choice(ax_red: Axes, sol: SolveResult, a: int, k: int, p: int) -> None:
    """Red's panel of :func:`draw_policy`: a bar per next graph with its probability."""
    model = sol.model
    red = sol.red_strategy(a, k, p)
    names = [f"{g} (stay)" if j == k else str(g) for j, g in enumerate(model.graphs)]
    colors = ["#fdecea" if j != k else "#e0e0e0" for j in range(model.num_graphs)]
    bars = ax_red.barh(range(len(names)), red, color=colors, edgecolor=_RED)
    ax_red.set_yticks(range(len(names)), names, fontsize=8.5)
    ax_red.invert_yaxis()
    ax_red.set_xlim(0, 1.18)
    ax_red.set_xlabel("probability", fontsize=8)
    ax_red.tick_params(axis="x", labelsize=7)
    for b, q in zip(bars, red, strict=True):
        ax_red.text(b.get_width() + 0.02, b.get_y() + b.get_height() / 2, f"{q:.3g}",
                    va="center", fontsize=8.5)
    allowed = sol.game.red_rows(k, a)
    ax_red.set_title(f"red: next graph (now {model.graphs[k]}, ammo {a};\n"
                     f"{len(allowed)} choice(s) allowed)", fontsize=10)
    for side in ("top", "right"):
        ax_red.spines[side].set_visible(False)


def _draw_move_list(ax_txt: Axes, lines: list[tuple[float, str]], max_moves: int) -> None:
    """The text panel of :func:`draw_policy`: blue's most likely joint moves."""
    ax_txt.set_axis_off()
    shown = lines[:max_moves]
    body = "\n".join(f"{q:6.3f}  {m}" for q, m in shown)
    if len(lines) > len(shown):
        rest = sum(q for q, _ in lines[len(shown):])
        body += f"\n{rest:6.3f}  ({len(lines) - len(shown)} more joint moves)"
    ax_txt.text(0.0, 1.0, "blue's joint moves:\n" + body, va="top", ha="left",
                family="monospace", fontsize=8, transform=ax_txt.transAxes)


def draw_policy(sol: SolveResult, state=None, *, layout: str = "layered", seed: int = 0,
                max_moves: int = 8) -> Figure:
    """Draw the equilibrium at a state: blue's mixed moves and red's mixed next graph.

    Parameters
    ----------
    sol : SolveResult
        A solved game (:func:`adgt.solve`).
    state : tuple, optional
        ``(positions, graph, ammo)`` with labels, e.g. ``([1, 1], "g1", 1)``; ``None`` (default)
        is the start state.
    layout : {"layered", "spring"}
        Node layout (see :func:`node_layout`).
    seed : int
        Seed of the spring layout.
    max_moves : int
        Number of blue joint moves listed (the most likely first).

    Returns
    -------
    matplotlib.figure.Figure
        Left: the current graph (weights faded) with blue arrows whose width and label are the
        expected number of robots taking each edge (for one robot: the probability); waiting is
        written next to the node. Right: red's probabilities of each next graph, and blue's
        joint moves with their probabilities.

    Examples
    --------
    >>> import adgt
    >>> from adgt.plots import draw_policy
    >>> sol = adgt.solve(adgt.load_model("models/two-branches.yaml"))
    >>> fig = draw_policy(sol)
    """
    plt = _plt()
    model = sol.model
    a, k, p = sol.state_index(state)
    nodes = [int(i) for i in sol.game.positions[p]]
    labels = [model.nodes[i] for i in nodes]
    pos, bends = _layout(model, layout, seed)
    scale = _scale(model)
    mass, lines = _blue_edge_mass(sol, (labels, model.graphs[k], a))

    fig = plt.figure(figsize=(11.5, 5.4), layout="constrained")
    gs = fig.add_gridspec(2, 2, width_ratios=[2.4, 1.0], height_ratios=[1.0, 1.0],
                          wspace=0.02, hspace=0.08)
    ax = fig.add_subplot(gs[:, 0])
    ax_red = fig.add_subplot(gs[0, 1])
    ax_txt = fig.add_subplot(gs[1, 1])

    _draw_blue_moves(ax, model, k, pos, bends, scale=scale, nodes=nodes, mass=mass)
    _draw_red_choice(ax_red, sol, a, k, p)
    _draw_move_list(ax_txt, lines, max_moves)
    lo, up = sol.interval((labels, model.graphs[k], a))
    value = f"value {0.5 * (lo + up):.6g}" if sol.converged else \
        f"value in [{lo:.6g}, {up:.6g}] (not converged)"
    per = f", {0.5 * (lo + up) / model.robots:.6g} per robot" if model.robots > 1 and \
        sol.converged else ""
    _suptitle(fig, f"{model.name}: equilibrium at positions [{', '.join(map(str, labels))}], "
              f"graph {model.graphs[k]}, ammo {a}: {value}{per}")
    return fig


# ---------------------------------------------------------------------------- sensitivity
def _draw_tornado(ax: Axes, sens: Any, rows: list, order: list[tuple[int, int]]) -> None:
    """Tornado panel of :func:`draw_sensitivity`: a bar per (edge, graph) in ``order``."""
    vals = sens.gradient[tuple(np.array(order).T)] if order else np.zeros(0)
    names = [f"{r['from']}->{r['to']} ({r['graph']})" if r["from"] != r["to"]
             else f"{r['from']} waits ({r['graph']})" for r in rows]
    bars = ax.barh(range(len(rows)), vals, color=_BLUE, alpha=0.8)
    for b, (e, k) in zip(bars, order, strict=True):
        if not sens.differentiable[e, k]:
            b.set_hatch("//")
            b.set_alpha(0.45)
        if sens.directional is not None:
            lo, hi = sens.directional[e, k]
            y = b.get_y() + b.get_height() / 2
            ax.plot([min(lo, hi), max(lo, hi)], [y, y], color="black", lw=2)
    ax.set_yticks(range(len(rows)), names, fontsize=8)
    ax.invert_yaxis()
    ax.axvline(0, color="#888888", lw=0.8)
    ax.set_xlabel("dV/dW (expected discounted traversals)", fontsize=8)
    ax.set_title(f"largest gradients{'' if sens.unique else ' (hatched: possible kink)'}",
                 fontsize=10)
    for side in ("top", "right"):
        ax.spines[side].set_visible(False)


def _draw_gradient_graph(axk: Axes, sens: Any, k: int, pos: dict, bends: Mapping, *,
                         scale: _Scale, gmax: float) -> None:
    """Graph panel k of :func:`draw_sensitivity`: blue arrows as wide as the gradient."""
    model = sens.game.model
    boxes = _draw_graph(axk, model, k, pos, scale=scale, faded=True, show_waits=False,
                        fills=_start_fills(model), bends=bends)
    mass = {(int(u), int(v)): float(g) for (u, v), g in
            zip(sens.edges.tolist(), sens.gradient[:, k], strict=True) if g > 1e-9}
    moves = [e for e in mass if e[0] != e[1]]
    if moves:
        _arrows(axk, pos, boxes, moves, colors=[_BLUE] * len(moves),
                widths=[0.8 + 5.0 * mass[e] / gmax for e in moves],
                labels={e: f"{mass[e]:.3g}" for e in moves}, curved=_curved(model),
                fontsize=8.5, label_color=_BLUE, label_at=0.45, zorder=3.5, bends=bends,
                label_side=-1.0)
    for (u, v), g in mass.items():
        if u == v:
            x, y = pos[u]
            axk.annotate(f"wait {g:.3g}", (x, y), xytext=(0, -16),
                         textcoords="offset points", ha="center", va="top", fontsize=8,
                         color=_BLUE, fontweight="bold", zorder=6)
    axk.set_title(f"dV/dW on {model.graphs[k]}", fontsize=10)


def draw_sensitivity(sens: Any, *, top: int = 12, layout: str = "layered",
                     seed: int = 0) -> Figure:
    """Draw a sensitivity analysis: a tornado of the largest gradients and the gradient as
    edge widths on each graph.

    Parameters
    ----------
    sens : Sensitivity
        From :func:`adgt.sensitivity`.
    top : int
        Number of (edge, graph) bars in the tornado.
    layout, seed
        Node layout (see :func:`node_layout`).

    Returns
    -------
    matplotlib.figure.Figure
        Left: :math:`\\partial V/\\partial W^k_{uv}` of the ``top`` weights (hatched: a
        possible kink; with one-sided derivatives, their range as a black bar). Right: one
        panel per graph, weights faded, blue arrows as wide as the gradient (label: its
        value; waiting written under the node).

    Examples
    --------
    >>> import adgt
    >>> from adgt.plots import draw_sensitivity
    >>> sens = adgt.sensitivity(adgt.solve(adgt.load_model("models/two-branches.yaml")))
    >>> fig = draw_sensitivity(sens)
    """
    plt = _plt()
    model = sens.game.model
    K = model.num_graphs
    rows = sens.top(top)
    order = [divmod(int(i), K) for i in sens.order()[:top]]
    pos, bends = _layout(model, layout, seed)
    w, h = _panel_size(pos, model)
    fig = plt.figure(figsize=(4.8 + w * K, max(4.2, h, 0.32 * len(rows) + 1.5)),
                     layout="constrained")
    gs = fig.add_gridspec(1, K + 1, width_ratios=[1.3] + [w / 4.0] * K)
    ax = fig.add_subplot(gs[0, 0])
    _draw_tornado(ax, sens, rows, order)
    scale = _scale(model)
    gmax = float(np.abs(sens.gradient).max()) or 1.0
    for k in range(K):
        axk = fig.add_subplot(gs[0, k + 1])
        _draw_gradient_graph(axk, sens, k, pos, bends, scale=scale, gmax=gmax)
    _suptitle(fig, f"{model.name}: sensitivity of the value {sens.value:.6g} "
              f"(dV/dgamma {sens.d_discount:.4g})")
    return fig


# ---------------------------------------------------------------------------- trajectories
@dataclass(frozen=True)
class TrajectoryStep:
    """One step of a play, as labels.

    Attributes
    ----------
    t : int
        Time step.
    positions : tuple
        Node label of each robot at time t.
    graph : str
        Current graph :math:`\\mathcal G(t)`.
    ammo : int
        Red's remaining ammo :math:`\\alpha(t)`.
    cost : float
        Cost so far, :math:`\\sum_{t' < t} C(t')` (undiscounted).
    """

    t: int
    positions: tuple
    graph: Any
    ammo: int
    cost: float


def _get(row: Any, *names: str) -> Any:
    for n in names:
        if isinstance(row, Mapping) and n in row:
            return row[n]
        if not isinstance(row, Mapping) and hasattr(row, n):
            return getattr(row, n)
    raise OptionError(f"trajectory: a step has none of the fields {', '.join(names)}")


def trajectory_steps(trajectory: Any) -> list[TrajectoryStep]:
    """Normalise a trajectory into a list of :class:`TrajectoryStep`.

    Parameters
    ----------
    trajectory : object
        A :class:`adgt.simulation.Trajectory` (or anything with ``rows()``, ``to_records()``,
        ``records()`` or ``steps``), or a sequence of mappings or
        objects with the fields ``positions``, ``graph``, ``ammo`` and ``cost`` (also accepted:
        ``cumulative_cost``, ``cost_so_far``) and optionally ``t``.

    Returns
    -------
    list of TrajectoryStep

    Raises
    ------
    OptionError
        If the steps lack a field or the trajectory is empty.
    """
    rows: Any = trajectory
    if not isinstance(trajectory, Mapping | list | tuple):
        for attr in ("rows", "to_records", "records", "steps"):
            got = getattr(trajectory, attr, None)
            if got is not None:
                rows = got() if callable(got) else got
                break
    out = []
    for i, row in enumerate(rows):
        if isinstance(row, TrajectoryStep):
            out.append(row)
            continue
        try:
            t = int(_get(row, "t", "time", "step"))
        except OptionError:
            t = i
        positions = _get(row, "positions", "position")
        if not isinstance(positions, list | tuple | np.ndarray):
            positions = [positions]
        out.append(TrajectoryStep(
            t=t, positions=tuple(positions.tolist() if isinstance(positions, np.ndarray)
                                 else positions),
            graph=_get(row, "graph"), ammo=int(_get(row, "ammo")),
            cost=float(_get(row, "cost", "cumulative_cost", "cost_so_far", "total_cost"))))
    if not out:
        raise OptionError("trajectory: no steps to draw")
    return out


def _default_times(n: int) -> list[int]:
    if n <= 4:
        return list(range(n))
    # the first time of the play, the last, and two evenly in between
    idx = np.unique(np.round(np.linspace(1, n - 1, 4)).astype(int))
    return [int(i) for i in idx]


def _moves_between(model: Model, before: Sequence, after: Sequence) -> Counter:
    pairs = zip(before, after, strict=True)
    return Counter((model.node_index(u), model.node_index(v)) for u, v in pairs)


def _draw_step(ax: Axes, model: Model, steps: list[TrajectoryStep], i: int, pos: dict,
               bends: Mapping, *, scale: _Scale) -> None:
    """Panel of :func:`draw_trajectory` for step i: the graph of the step, the last two moves
    (solid, then dotted), who waited, the robots and red's ammo."""
    st = steps[i]
    k = model.graph_index(st.graph)
    nodes = [model.node_index(x) for x in st.positions]
    boxes = _draw_graph(ax, model, k, pos, scale=scale, faded=True, show_waits=False,
                        fills={v: _START_FILL for v in set(nodes) if v != model.goal},
                        bends=bends)
    for back, style in ((2, "dotted"), (1, "solid")):
        if i - back < 0:
            continue
        mv = _moves_between(model, steps[i - back].positions,
                            steps[i - back + 1].positions)
        edges = [e for e in mv if e[0] != e[1]]
        if edges:
            _arrows(ax, pos, boxes, edges, colors=[_BLUE] * len(edges),
                    widths=[1.6 + 1.8 * (mv[e] - 1) + (0.6 if style == "solid" else 0)
                            for e in edges],
                    labels={e: f"x{mv[e]}" for e in edges if mv[e] > 1} or None,
                    curved=_curved(model), style=style, label_color=_BLUE,
                    label_at=0.32, zorder=3.5, bends=bends)
    if i >= 1:
        stayed = _moves_between(model, steps[i - 1].positions, st.positions)
        for (u, v), c in stayed.items():
            if u == v and u != model.goal:
                x, y = pos[u]
                ax.annotate("waited" if c == 1 else f"{c} waited", (x, y), xytext=(0, -14),
                            textcoords="offset points", ha="center", va="top", fontsize=8,
                            color=_BLUE, fontweight="bold", zorder=6)
    _robot_badges(ax, model, pos, nodes)
    chevrons = "\u25b2" * st.ammo + "\u25b3" * max(model.ammo - st.ammo, 0)
    ax.set_title(f"t = {st.t}: graph {st.graph}, cost so far {st.cost:g}\n"
                 f"red ammo {chevrons} ({st.ammo})", fontsize=10)


def draw_trajectory(model: Model, trajectory: Any, *, times: Sequence[int] | None = None,
                    layout: str = "layered", seed: int = 0, ncols: int | None = None) -> Figure:
    """Draw a play: robot positions, graph, ammo and cost at a few time steps.

    Parameters
    ----------
    model : Model
        The scenario that was played (``sol.model``).
    trajectory : object
        A trajectory of :func:`adgt.simulation.simulate`, or steps as accepted by
        :func:`trajectory_steps`. Robot ``m`` is the ``m``-th entry of every step's positions.
    times : sequence of int, optional
        Indices of the steps to draw; by default up to four steps spread over the play.
    layout : {"layered", "spring"}
        Node layout (see :func:`node_layout`).
    seed : int
        Seed of the spring layout.
    ncols : int, optional
        Panels per row (default: all in one row, at most 4).

    Returns
    -------
    matplotlib.figure.Figure
        One panel per step drawn: the graph of that step (weights faded), a blue badge with
        the number of robots on each node, solid blue arrows for the move just made (width =
        number of robots) and dotted ones for the move before, red's ammo as filled/empty
        chevrons and the cost so far in the title.

    Raises
    ------
    OptionError
        For a step index outside the trajectory.
    """
    plt = _plt()
    steps = trajectory_steps(trajectory)
    idx = list(times) if times is not None else _default_times(len(steps))
    for i in idx:
        if not 0 <= i < len(steps):
            raise OptionError(f"times: step {i} is outside the trajectory (0..{len(steps) - 1})")
    pos, bends = _layout(model, layout, seed)
    scale = _scale(model)
    n = len(idx)
    w, h = _panel_size(pos, model)
    if ncols is None:  # at most 4 (and about 16 inches) per row, rows balanced
        most = min(n, max(1, int(16.0 // w)), 4)
        ncols = math.ceil(n / math.ceil(n / most))
    nrows = math.ceil(n / ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(w * ncols, (h + 0.9) * nrows),
                             squeeze=False, layout="constrained")
    for j, ax in enumerate(axes.flat):
        if j >= n:
            ax.set_axis_off()
            continue
        _draw_step(ax, model, steps, idx[j], pos, bends, scale=scale)
    _suptitle(fig, f"{model.name}: a play ({len(steps) - 1} steps; solid arrows: last move, "
              "dotted: the move before)")
    return fig


# ---------------------------------------------------------------------------- one entry point
#: What :func:`draw` can draw (``adgt draw --what``).
WHATS = ("model", "policy", "trajectory", "sensitivity")
#: Image formats :func:`save_figure` writes, by extension.
IMAGE_FORMATS = ("png", "svg", "pdf")


def check_output_path(path: str) -> str:
    """Return the format of an output file name (its extension), or raise OptionError."""
    ext = str(path).rsplit(".", 1)[-1].lower() if "." in str(path) else ""
    if ext not in IMAGE_FORMATS:
        raise OptionError(f"path: {path!r} must end in one of "
                          f"{', '.join('.' + f for f in IMAGE_FORMATS)}")
    return ext


def draw(what: str, model: Model, data: Any = None, *, seed: int = 0,
         layout: str = "layered") -> Figure:
    """Draw one of :data:`WHATS` from data the caller computed, as ``adgt draw --what`` does.

    Parameters
    ----------
    what : {"model", "policy", "trajectory", "sensitivity"}
        ``"model"``: :func:`draw_model`; ``"policy"``: :func:`draw_policy` at the start state;
        ``"trajectory"``: :func:`draw_trajectory`; ``"sensitivity"``:
        :func:`draw_sensitivity`.
    model : Model
        The scenario.
    data : SolveResult, Trajectory or Sensitivity, optional
        What is drawn besides the model: the solution (``"policy"``), a play
        (``"trajectory"``, e.g. :func:`adgt.simulation.simulate` of the equilibrium) or the
        value's derivatives (``"sensitivity"``, :func:`adgt.sensitivity`); unused for
        ``"model"``.
    seed : int
        Seed of the spring layout.
    layout : {"layered", "spring"}
        Node layout.

    Returns
    -------
    matplotlib.figure.Figure

    Raises
    ------
    OptionError
        For an unknown ``what``, or missing data.
    """
    if what not in WHATS:
        raise OptionError(f"what: unknown picture {what!r}; choose one of {', '.join(WHATS)}")
    if what == "model":
        return draw_model(model, layout=layout, seed=seed)
    if data is None:
        needs = {"policy": "a SolveResult (adgt.solve(model))",
                 "trajectory": "a trajectory (adgt.simulate)",
                 "sensitivity": "a Sensitivity (adgt.sensitivity)"}[what]
        raise OptionError(f"data: drawing the {what} needs {needs}")
    if what == "policy":
        return draw_policy(data, layout=layout, seed=seed)
    if what == "sensitivity":
        return draw_sensitivity(data, layout=layout, seed=seed)
    return draw_trajectory(model, data, layout=layout, seed=seed)


def save_figure(fig: Figure, path: str, *, dpi: int = 150) -> None:
    """Save a figure as PNG, SVG or PDF (by the file's extension) and close it.

    Raises
    ------
    OptionError
        If the extension is not one of :data:`IMAGE_FORMATS`.
    """
    fmt = check_output_path(path)
    try:
        fig.savefig(path, format=fmt, dpi=dpi)
    finally:
        _plt().close(fig)
