"""Export a game to PRISM-games, and a whole solution to JSON.

PRISM-games (concurrent stochastic games, ``csg``)
--------------------------------------------------
:func:`to_prism` writes the joint state graph that :func:`adgt.solve` iterates on as a two-player
concurrent stochastic game, so an independent model checker can recompute the value
(see ``docs/export.md`` for the command line):

* state variables ``p`` (joint position index, listed in a comment), ``k`` (current graph) and
  ``al`` (red's remaining ammo); ``label "goal"`` is the joint position with every robot at the
  goal. A variable whose range would be a single value (``al`` without ammo, ``k`` with one
  graph, ``p`` with one joint position) is written as a ``const int`` instead, since PRISM
  refuses a range ``[0..0]``;
* player ``blue`` owns module ``blue`` and its actions ``b<j>`` ("move to joint position j");
  player ``red`` owns module ``red`` and its actions ``r<g>`` ("next graph is g"), available
  when ``g`` is the current graph or red has ammo and may switch to it;
* reward structure ``"cost"``: the stage cost :math:`C_k(p, p^+)` of blue's action ``b<j>``
  in the current graph k, whatever red does: one item per (blue action, graph),
  ``[b<j>] k=c : (p=i1 ? w1 : (p=i2 | p=i3) ? w2 : 0)`` (positions of equal cost grouped), so
  the number of items is linear in blue's actions times the graphs;
* a discount :math:`\\gamma < 1` is written as stopping: with probability :math:`1 - \\gamma`
  the robots jump to the goal, so the expected total cost to reach ``"goal"`` is the
  discounted cost of the game (exactly);
* the property ``<<blue>> R{"cost"}min=? [ F "goal" ]`` is the value at the start state; its
  dual ``<<red>> R{"cost"}max=? [ F "goal" ]`` must agree (the game is determined).

The export is the reduced game (multiset positions, cheapest assignment per multiset) by
default, which has the same value as the game of distinguishable robots.

Full solution (JSON)
--------------------
:func:`solution_to_dict` lists every state ``(positions, graph, ammo)`` with its certified
bracket, the paper's bounds, and both players' mixed strategies; :func:`solution_from_dict`
reads it back into a :class:`~adgt.result.SolveResult` (e.g. for ``adgt report``).
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from ._brackets import relative_gap, strategy_policies, value_floor
from .errors import ModelError, PolicyError
from .model import Model
from .result import SolveResult
from .state_space import JointStateGraph
from .summary import to_json

__all__ = [
    "FORMATS",
    "PRISM_PROPERTY",
    "to_prism",
    "write_prism",
    "solution_to_dict",
    "solution_to_json",
    "write_solution_json",
    "solution_from_dict",
    "read_solution_json",
]

#: Formats of ``adgt export --format``.
FORMATS = ("prism", "json")

#: The property whose value is the game value at the initial state.
PRISM_PROPERTY = '<<blue>> R{"cost"}min=? [ F "goal" ]'

#: Probabilities below this are left out of the JSON strategies: far below the display
#: cut-off :data:`~adgt.state_space.STRATEGY_CUTOFF`, so that a solution read back keeps its
#: strategies to the solver's precision (applied by the same labelling functions).
SAVE_CUTOFF = 1e-12


def _comment(text: Any) -> str:
    """A value safe inside a ``//`` comment (no line breaks, ASCII)."""
    s = str(text).replace("\r", " ").replace("\n", " ")
    return s.encode("ascii", "backslashreplace").decode("ascii")


def _num(x: float) -> str:
    """A PRISM double literal (shortest round-tripping repr, no ``inf``/``nan``)."""
    if not math.isfinite(x):  # pragma: no cover - validated models have finite weights
        raise ValueError(f"cannot export non-finite number {x!r}")
    r = repr(float(x))
    return r[:-2] if r.endswith(".0") else r


def _or(var: str, values: list[int]) -> str:
    return " | ".join(f"{var}={v}" for v in values)


def to_prism(model: Model, *, reduce: bool = True,
             game: JointStateGraph | None = None) -> tuple[str, str]:
    """The game as a PRISM-games concurrent stochastic game and its properties file.

    Parameters
    ----------
    model : Model
        The scenario.
    reduce : bool
        Export the reduced game (indistinguishable robots); same value.
    game : JointStateGraph, optional
        A prebuilt joint state graph of ``model``.

    Returns
    -------
    model_text, properties_text : str
        Contents of the ``.prism`` and ``.props`` files.

    Raises
    ------
    ResourceError
        If the game would not fit the memory budget (see :mod:`adgt.resources`).

    Examples
    --------
    >>> import adgt
    >>> m = adgt.Model.from_dict({"name": "e", "goal": 2, "graphs": ["a"],
    ...     "edges": [{"from": 1, "to": 2, "weights": [3]}], "red": {"ammo": 0},
    ...     "start": {"positions": [1]}, "discount": 1})
    >>> text, props = to_prism(m)
    >>> text.splitlines()[0], props.strip().splitlines()[-1]
    ('csg', '<<red>> R{"cost"}max=? [ F "goal" ]')
    """
    from .resources import check_resources

    check_resources(model, reduce=reduce, game=game)
    if game is None:
        game = JointStateGraph.from_model(model, reduce=reduce)
    discounted = model.discount < 1.0
    # a range [lo..hi] needs lo < hi: a single-valued variable is a constant
    sizes = (("p", game.num_positions, game.start), ("k", model.num_graphs, model.start_graph),
             ("al", model.ammo + 1, model.ammo))
    fixed = {name: value for name, size, value in sizes if size == 1}
    out: list[str] = ["csg", "", *_prism_header(model, game)]
    out += ["", "player blue blue endplayer", "player red red endplayer", ""]
    out += [f"const int {name} = {value};" for name, value in fixed.items()]
    if discounted:
        out += [f"const double gamma = {_num(model.discount)};"]
    if fixed or discounted:
        out.append("")
    out += [f'label "goal" = p={game.terminal};', ""]
    out += _prism_blue_module(game, fixed, discounted)
    out += _prism_red_module(model, fixed)
    out += _prism_rewards(game, model.num_graphs)
    return "\n".join(out), "\n".join(_prism_properties(model))


def _prism_header(model: Model, game: JointStateGraph) -> list[str]:
    """The comment block of the ``.prism`` file: the model, the encoding, and the legend of
    the joint positions p and graphs k."""
    P, K, ammo = game.num_positions, model.num_graphs, model.ammo
    T = game.terminal
    out = [
        f"// adgt export of model '{_comment(model.name)}'"
        + (f": {_comment(model.description.strip().splitlines()[0])}"
           if model.description.strip() else ""),
        "// Adversarial graph-traversal game as a concurrent stochastic game (PRISM-games 3).",
        f"// {model.robots} robot(s), "
        f"{'indistinguishable (multiset positions)' if game.reduced else 'distinguishable'};"
        f" {P} joint positions, {K} graphs, ammo {ammo}, discount {_num(model.discount)}.",
        "// Blue picks the next joint position (action b<j>: go to p=j), red picks the next",
        "// graph (action r<g>: next graph g; switching costs one ammo). The stage cost, in the",
        "// current graph k, is the reward structure \"cost\".",
    ]
    if model.discount < 1.0:
        out.append("// The discount is a stopping probability: with probability 1-gamma the robots "
                   "jump to the goal.")
    out.append("//")
    out.append("// joint positions p (node labels, one per robot):")
    for p in range(P):
        labels = [model.nodes[i] for i in game.positions[p]]
        tag = "  (goal)" if p == T else ("  (start)" if p == game.start else "")
        out.append(f"//   p={p}: {_comment(labels)}{tag}")
    out.append("// graphs k: " + ", ".join(f"{g}={_comment(name)}" for g, name in
                                          enumerate(model.graphs)))
    return out


def _prism_blue_module(game: JointStateGraph, fixed: dict[str, int], discounted: bool
                       ) -> list[str]:
    """Module ``blue``: one command per target joint position (with the discount, a stop to
    the goal with probability 1 - gamma)."""
    P, T = game.num_positions, game.terminal
    sources: dict[int, list[int]] = {}
    for p in range(P):
        for a in range(game.act_ptr[p], game.act_ptr[p + 1]):
            sources.setdefault(int(game.act_next[a]), []).append(p)
    out = ["module blue", ""]
    if "p" not in fixed:
        out += [f"\tp : [0..{P - 1}] init {game.start};", ""]
    for j in sorted(sources):
        guard = _or("p", sources[j])
        stop = discounted and j != T
        upd = "true" if "p" in fixed else \
            f"gamma : (p'={j}) + (1-gamma) : (p'={T})" if stop else f"(p'={j})"
        out.append(f"\t[b{j}] {guard} -> {upd};")
    return [*out, "", "endmodule", ""]


def _prism_red_module(model: Model, fixed: dict[str, int]) -> list[str]:
    """Module ``red``: one command per next graph; a switch costs one ammo."""
    K, ammo = model.num_graphs, model.ammo
    out = ["module red", ""]
    decl = [f"\tk : [0..{K - 1}] init {model.start_graph};", f"\tal : [0..{ammo}] init {ammo};"]
    decl = [d for d, name in zip(decl, ("k", "al"), strict=True) if name not in fixed]
    out += [*decl, ""] if decl else []
    for g in range(K):
        switch_from = [k for k in range(K) if k != g and g in model.red_moves[k]]
        if switch_from and ammo > 0:
            guard = f"k={g} | (al>0 & ({_or('k', switch_from)}))"
            upd = f"(k'={g}) & (al'=((k={g}) ? al : al-1))"
        else:
            guard = f"k={g}"
            upd = "true"
        out.append(f"\t[r{g}] {guard} -> {upd};")
    return [*out, "", "endmodule", ""]


def _prism_rewards(game: JointStateGraph, K: int) -> list[str]:
    """Reward structure ``cost``: the stage cost of blue's move b<j> in the current graph k,
    whatever red does; one item per (j, k) whose weight is a conditional on p (equal costs
    share a test)."""
    out = ['rewards "cost"', ""]
    cost_of: dict[tuple[int, int], dict[float, list[int]]] = {}
    for p in range(game.num_positions):
        for a in range(game.act_ptr[p], game.act_ptr[p + 1]):
            j = int(game.act_next[a])
            for k in range(K):
                c = float(game.act_cost[a, k])
                if c != 0.0:
                    cost_of.setdefault((j, k), {}).setdefault(c, []).append(p)
    for (j, k), by_cost in sorted(cost_of.items()):
        arms = [f"({_or('p', ps)}) ? {_num(c)}" if len(ps) > 1 else f"p={ps[0]} ? {_num(c)}"
                for c, ps in by_cost.items()]
        out.append(f"\t[b{j}] k={k} : ({' : '.join(arms)} : 0);")
    return [*out, "", "endrewards", ""]


def _prism_properties(model: Model) -> list[str]:
    """Lines of the ``.props`` file: the value from blue's side, then from red's."""
    return [
        f"// Properties of the adgt export of model '{_comment(model.name)}'.",
        "// Value of the game at the initial state: the least expected (discounted) cost that",
        "// blue can guarantee until every robot is at the goal, whatever red does.",
        PRISM_PROPERTY,
        "",
        "// The same value from red's side (the game is determined).",
        '<<red>> R{"cost"}max=? [ F "goal" ]',
        "",
    ]


def write_prism(model: Model, path: str | os.PathLike[str],
                props_path: str | os.PathLike[str] | None = None, *,
                reduce: bool = True) -> tuple[Path, Path]:
    """Write ``path`` (the model) and ``props_path`` (default: ``path`` with suffix ``.props``).

    Returns the two paths written.
    """
    text, props = to_prism(model, reduce=reduce)
    path = Path(path)
    ppath = Path(props_path) if props_path is not None else path.with_suffix(".props")
    path.write_text(text, encoding="utf-8")
    ppath.write_text(props, encoding="utf-8")
    return path, ppath


# ---------------------------------------------------------------------- JSON solution
def _float(x: float) -> float | None:
    x = float(x)
    return x if math.isfinite(x) else None


def solution_to_dict(result: SolveResult) -> dict:
    """The full solution: bracket, bounds and both strategies at every state.

    Returns
    -------
    dict
        JSON-safe: ``{"format": "adgt-solution", "version": 1, "model": <spec>, "converged",
        "relative_gap", "solver": {...}, "start": {...}, "states": [...]}``. Each state is
        ``{"positions", "graph", "ammo", "terminal", "value", "value_interval", "bounds",
        "blue": [{"next", "moves", "probability"}], "red": [{"graph", "probability"}]}``;
        ``value`` is ``null`` when the solve did not converge.
    """
    game, model = result.game, result.model
    A1, K, P = game.num_ammo, game.num_graphs, game.num_positions
    states = []
    for a in range(A1):
        for k in range(K):
            for p in range(P):
                lo, up = float(result.v_lower[a, k, p]), float(result.v_upper[a, k, p])
                acts, probs = result.blue.at(a, k, p)
                blue = game.label_blue(p, k, acts, probs, cutoff=SAVE_CUTOFF, with_next=True)
                red = game.label_red(result.red.at(a, k, p), cutoff=SAVE_CUTOFF)
                states.append({
                    "positions": list(game.state_labels(a, k, p)[0]),
                    "graph": model.graphs[k],
                    "ammo": a,
                    "terminal": p == game.terminal,
                    "value": 0.5 * (lo + up) if result.converged else None,
                    "value_interval": [lo, up],
                    "bounds": [_float(result.bound_lower[a, k, p]),
                               _float(result.bound_upper[a, k, p])],
                    "blue": blue,
                    "red": red,
                })
    a0, k0, p0 = game.start_state
    return {
        "format": "adgt-solution",
        "version": 1,
        "model": model.to_dict(),
        "converged": bool(result.converged),
        "relative_gap": float(result.gap),
        "solver": {"method": result.method, "backend": result.solver,
                   "tolerance": result.tol, "iterations": result.num_iter,
                   "seconds": result.wall_time_s, "reduced": game.reduced},
        "start": {"positions": list(game.state_labels(a0, k0, p0)[0]),
                  "graph": model.graphs[k0], "ammo": a0},
        "num_states": len(states),
        "states": states,
    }


def solution_to_json(result: SolveResult, *, indent: int | None = None) -> str:
    """:func:`solution_to_dict` as strict JSON text (no NaN or Infinity)."""
    return to_json(solution_to_dict(result), indent=indent)


def write_solution_json(result: SolveResult, path: str | os.PathLike[str]) -> Path:
    """Write :func:`solution_to_json` to ``path``; returns the path."""
    path = Path(path)
    path.write_text(solution_to_json(result, indent=1), encoding="utf-8")
    return path



def solution_from_dict(data: dict) -> SolveResult:
    """Rebuild a :class:`~adgt.result.SolveResult` from :func:`solution_to_dict`.

    The joint state graph is rebuilt from the embedded model; brackets, bounds and both
    strategies are read at every state (strategy entries below 1e-12 were not saved, so the
    strategies are those of the file). ``max_iter`` is not saved and is set to the number of
    sweeps performed; a non-finite bound (saved as ``null``) is read as ``inf``.

    Raises
    ------
    ModelError
        If ``data`` is not an adgt solution (``format``/``version``), its model is invalid, or a
        state or move does not belong to the model's game.
    """
    from .state_space import JointStateGraph

    if not isinstance(data, dict) or data.get("format") != "adgt-solution":
        raise ModelError("format: not an adgt solution (expected 'adgt-solution', written by "
                         "adgt export --format json)")
    if data.get("version") != 1:
        raise ModelError(f"version: unsupported solution version {data.get('version')!r} "
                         "(expected 1)")
    try:
        solver, states = data["solver"], data["states"]
        model = Model.from_dict(data["model"])
        game = JointStateGraph.from_model(model, reduce=bool(solver.get("reduced", True)))
        A1, K, P = game.num_ammo, game.num_graphs, game.num_positions
        if len(states) != game.num_states:
            raise ModelError(f"states: {len(states)} states, but the model's game has "
                             f"{game.num_states}")
        v_lo, v_up, b_lo, b_up = (np.zeros((A1, K, P)) for _ in range(4))
        red = np.zeros((A1, K, P, K))
        entries: list[list[tuple[int, float]]] = [[] for _ in range(game.num_states)]
        next_of = [dict(zip(game.act_next[game.act_ptr[p]:game.act_ptr[p + 1]].tolist(),
                            range(int(game.act_ptr[p]), int(game.act_ptr[p + 1])), strict=True))
                   for p in range(P)]
        for st in states:
            a, k, p = game.state_index((list(st["positions"]), st["graph"], st["ammo"]))
            v_lo[a, k, p], v_up[a, k, p] = st["value_interval"]
            b_lo[a, k, p], b_up[a, k, p] = (np.inf if b is None else b for b in st["bounds"])
            for e in st["red"]:
                red[a, k, p, model.graph_index(e["graph"])] = e["probability"]
            s = game.flat_index(a, k, p)
            for e in st["blue"]:
                q = game.state_index((list(e["next"]), st["graph"], st["ammo"]))[2]
                if q not in next_of[p]:
                    raise ModelError(f"states: move to {e['next']} is not an action at "
                                     f"positions {st['positions']}")
                entries[s].append((next_of[p][q], float(e["probability"])))
    except (KeyError, TypeError, ValueError) as exc:
        raise ModelError(f"solution: malformed adgt solution ({type(exc).__name__}: {exc})"
                         ) from None
    for e in entries:  # the solver's order (by action), which the samplers depend on
        e.sort()
    counts = np.array([len(e) for e in entries])
    ptr = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    flat = [x for e in entries for x in e]
    try:
        return SolveResult(
            game=game, v_lower=v_lo, v_upper=v_up, bound_lower=b_lo, bound_upper=b_up,
            **strategy_policies(game, red_prob=red, blue_ptr=ptr,
                                blue_act=np.array([j for j, _ in flat], dtype=np.int64),
                                blue_prob=np.array([q for _, q in flat])),
            num_iter=int(solver["iterations"]),
            converged=bool(data["converged"]),
            gap=float(relative_gap(v_lo, v_up, value_floor(model)).max()),
            method=str(solver["method"]), solver=str(solver["backend"]),
            tol=float(solver["tolerance"]), max_iter=int(solver["iterations"]),
            wall_time_s=float(solver["seconds"]))
    except PolicyError as exc:
        raise ModelError(f"states: not a strategy of the model's game ({exc})") from None


def read_solution_json(path: str | os.PathLike[str]) -> SolveResult:
    """Read a solution written by :func:`write_solution_json` (``adgt export --format json``).

    Raises
    ------
    ModelError
        If the file cannot be read, is not JSON, or is not an adgt solution.
    """
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as exc:
        raise ModelError(f"{path}: cannot read ({exc.strerror})") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ModelError(f"{path}: not JSON ({exc.msg}, line {exc.lineno})") from None
    return solution_from_dict(data)
