"""The equilibrium explorer: one self-contained HTML page per solved game.

:func:`write_html` (``adgt report``, :meth:`SolveResult.to_html`) writes a single HTML file with
inline SVG and a small plain JavaScript program, no network access: it opens from disk and can
be mailed or put on a web page. :func:`page_data` computes everything the page shows, in
Python, from the :class:`~adgt.result.SolveResult`; the page only looks values up and draws:

* the model: the K weight sets (one graph at a time), red's action graph, the goal, and the node
  layout of :func:`adgt.plots.node_layout`;
* per state :math:`s = (p, k, \\alpha)`: the certified bracket :math:`[L, U]`, the bounds
  :math:`\\underline J` and :math:`\\bar J`, blue's joint mixed strategy
  (:meth:`~adgt.result.SolveResult.strategies`), the expected number of robots on each edge
  (:meth:`~adgt.result.SolveResult.edge_robots`, as ``adgt draw --what policy``) and red's
  next-graph distribution;
* plays: trajectories sampled by :func:`adgt.simulation.simulate` (the sampler of
  ``adgt simulate``) for a few seeds, and the most likely play (both players take their most
  probable action, until the goal, a repeated state or ``max_steps``);
* the value at the start positions and graph against red's ammo
  :math:`\\alpha = 0..\\bar\\alpha` (the layered solve computes every level), and the
  expected cost of blue's equilibrium, security and naive strategies against red's exact best
  response and against red's equilibrium strategy (:func:`adgt.evaluation.evaluate`, as
  ``adgt evaluate``).

Size. By default the page embeds only the states reachable from the start state when both
players follow the equilibrium (moves of probability at least 1e-9, plus every state of the
embedded plays), at most ``max_states`` of them (:data:`MAX_STATES`; the nearest to the start,
in breadth-first order), and says how many states were left out; ``all_states=True`` embeds
every state of a game with at most ``max_states`` states. A state takes 200-300 bytes of the
page, so the default limit keeps a page under about 6 MB (measured sizes:
``docs/performance.md``). The page states the adgt version and the SHA-256 of the model
(:func:`model_hash`).

Typed models (``red.types``: blue does not know red's ammo; :class:`adgt.bayes.BayesResult`)
get their own page, :func:`typed_page_data`: the model and the prior, the proved Bayesian
bracket at the prior, each type's full-information bracket, the value of information and the
worst-type premium, red's best reply to blue's strategy per type (exact when blue's
controller is public, an upper bound otherwise: :meth:`~adgt.bayes.BayesResult.check`), and
sampled plays (:func:`adgt.bayes.play.simulate_typed`, chance's draw fixed to each type in
turn) with blue's belief over the types at every step. Its value lives on the belief simplex,
so no per-state table is embedded.
"""

from __future__ import annotations

import hashlib
import html
import json
import math
import os
from collections.abc import Iterable
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from . import __version__
from .errors import OptionError
from .result import SolveResult
from .state_space import STRATEGY_CUTOFF

if TYPE_CHECKING:
    from .bayes.result import BayesResult

__all__ = ["MAX_STATES", "model_hash", "reachable_states", "most_likely_play",
           "page_data", "typed_page_data", "page_html", "write_html"]

#: Default cap on the states a page embeds (200-300 bytes each: about 6 MB at most).
MAX_STATES = 20_000
_DEFAULT_SEEDS = (0, 1, 2, 3, 4)


def model_hash(model: Any) -> str:
    """SHA-256 (hex) of the model's specification as canonical JSON (sorted keys)."""
    text = json.dumps(model.to_dict(), sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def reachable_states(sol: SolveResult, *, threshold: float = STRATEGY_CUTOFF
                     ) -> list[tuple[int, int, int]]:
    """States ``(alpha, k, p)`` reachable from the start when both players follow the equilibrium.

    A move counts when its probability is at least ``threshold`` (blue's joint action and red's
    next graph, independently); the goal states are included and not expanded. Returned in
    breadth-first order from the start state.
    """
    game = sol.game
    start = game.start_state
    seen = {start}
    order = [start]
    i = 0
    while i < len(order):
        a, k, p = order[i]
        i += 1
        if p == game.terminal:
            continue
        acts, probs = sol.blue_strategy(a, k, p)
        nxt = [int(game.act_next[j]) for j, q in zip(acts, probs, strict=True) if q >= threshold]
        graphs = np.flatnonzero(sol.red_strategy(a, k, p) >= threshold).tolist()
        for k2 in graphs:
            for p2 in nxt:
                s = (a - int(k2 != k), int(k2), p2)
                if s not in seen:
                    seen.add(s)
                    order.append(s)
    return order


def most_likely_play(sol: SolveResult, *, max_steps: int = 200) -> dict:
    """The play in which both players always take their most probable action.

    Blue takes its most probable joint action (the first of
    :meth:`~adgt.result.SolveResult.strategies`), red its most probable next graph (the
    lowest index among ties). Stops at the goal, after ``max_steps`` steps, or when a state
    repeats (the play would cycle for ever).

    Returns
    -------
    dict
        ``{"states": [(alpha, k, p), ...], "cost": [...], "end": "goal" | "cycle" |
        "max_steps"}``; ``cost`` is the cumulative undiscounted cost, as in
        :class:`adgt.simulation.Trajectory`.
    """
    game = sol.game
    a, k, p = game.start_state
    states, cost, seen = [(a, k, p)], [0.0], {(a, k, p)}
    end = "max_steps"
    for _ in range(max_steps):
        if p == game.terminal:
            end = "goal"
            break
        acts, probs = sol.blue_strategy(a, k, p)
        j = int(acts[int(np.argmax(probs))])
        k2 = int(np.argmax(sol.red_strategy(a, k, p)))
        cost.append(cost[-1] + float(game.act_cost[j, k]))
        a, k, p = a - int(k2 != k), k2, int(game.act_next[j])
        states.append((a, k, p))
        if (a, k, p) in seen:
            end = "cycle"
            break
        seen.add((a, k, p))
    else:
        if p == game.terminal:
            end = "goal"
    return {"states": states, "cost": cost, "end": end}


def _num(x: float) -> float | None:
    x = float(x)
    return x if math.isfinite(x) else None


def _comparison(sol: SolveResult) -> list[dict]:
    """Blue's equilibrium, security and naive strategies against red's best response and
    against red's equilibrium strategy, exact (as ``adgt evaluate``)."""
    from .evaluation import evaluate, named_policies

    game = sol.game
    rows = []
    for blue in ("equilibrium", "security", "naive"):
        row: dict[str, Any] = {"blue": blue}
        for red in ("best-response", "equilibrium"):
            bp, rp = named_policies(game, blue, red, solution=sol)
            row[red] = _num(evaluate(game, bp, rp).value())
        rows.append(row)
    return rows


def page_data(sol: SolveResult | BayesResult, *, seeds: Iterable[int] = _DEFAULT_SEEDS,
              max_steps: int = 200, all_states: bool = False, compare: bool = True,
              max_states: int | None = None) -> dict:
    """Everything the explorer page shows, as JSON-safe data.

    Parameters
    ----------
    sol : SolveResult or BayesResult
        The solved game; a typed model's result is handed to :func:`typed_page_data` (with
        ``seeds``, ``max_steps`` and ``compare``).
    seeds : iterable of int
        Seeds of the sampled plays (:func:`adgt.simulation.simulate` of the equilibrium).
    max_steps : int
        Cap on the length of each play.
    all_states : bool
        Embed every state instead of those reachable under the equilibrium.
    max_states : int, optional
        Cap on the embedded states (default :data:`MAX_STATES`): the reachable states nearest
        to the start are kept (the plays' states always are); with ``all_states`` a bigger game
        is refused.
    compare : bool
        Compute the security / naive comparison (exact best responses; the slow part on big
        games).

    Returns
    -------
    dict
        Node and graph data, ``positions`` (joint positions as node indices, only those of
        embedded states), ``states`` keyed ``"alpha,k,i"`` with ``i`` an index into
        ``positions``: ``{"lo", "up", "jl", "ju", "blue": [[probability, [u, v, ...], next
        i], ...], "red": [[graph, probability], ...], "mass": [[u, v, robots], ...]}``, plus
        ``ammo_curve``, ``comparison``, ``plays`` and ``counts``.

    Raises
    ------
    OptionError
        For ``all_states`` on a game with more than ``max_states`` states (or on a typed
        model), or a bad ``max_steps`` or ``max_states``.
    """
    if sol.model.is_typed:
        if all_states:
            raise OptionError("all_states: a model with red.types has a value per state and "
                              "belief; its page shows the bracket at the prior and the plays")
        if max_states is not None:  # a bad value is refused, though no state is embedded
            _check_page_options(sol.public.game, max_steps, max_states, False)
        return typed_page_data(sol, seeds=seeds, max_steps=max_steps, compare=compare)
    cap = _check_page_options(sol.game, max_steps, max_states, all_states)
    game, model = sol.game, sol.model
    plays = _plays(sol, seeds, max_steps)
    chosen, num_reachable = _chosen_states(sol, plays, all_states, cap)
    local: dict[int, int] = {}  # joint position -> its index in the page's "positions"
    for _, _, p in chosen:
        local.setdefault(p, len(local))
    states = _state_entries(sol, chosen, local)
    positions = [None] * len(local)
    for p, i in local.items():
        positions[i] = game.positions[p].tolist()

    a0, k0, p0 = game.start_state
    curve = [{"ammo": a, "lo": float(sol.v_lower[a, k0, p0]), "up": float(sol.v_upper[a, k0, p0])}
             for a in range(game.num_ammo)]
    return {
        "format": "adgt-explorer",
        "adgt_version": __version__,
        "model_hash": model_hash(model),
        "model": _model_data(model, game),
        "converged": bool(sol.converged),
        "solver": {"method": sol.method, "backend": sol.solver, "tolerance": sol.tol,
                   "relative_gap": float(sol.gap), "iterations": int(sol.num_iter)},
        "start": f"{a0},{k0},{local[p0]}",
        "terminal": local.get(game.terminal),
        "positions": positions,
        "states": states,
        "counts": {"embedded": len(states), "total": int(game.num_states),
                   "left_out": int(game.num_states) - len(states),
                   "all_states": bool(all_states),
                   "reachable": num_reachable,
                   "max_states": cap},
        "ammo_curve": curve,
        "comparison": _comparison(sol) if compare else [],
        "plays": plays,
    }


def _check_page_options(game: Any, max_steps: Any, max_states: Any, all_states: bool) -> int:
    """Raise OptionError for a bad ``max_steps`` or ``max_states``, or for ``all_states`` on a
    game bigger than the cap; return the cap on the embedded states."""
    if not (isinstance(max_steps, int) and max_steps >= 1):
        raise OptionError(f"max_steps: must be an integer >= 1, got {max_steps!r}")
    cap = MAX_STATES if max_states is None else max_states
    if not (isinstance(cap, int) and cap >= 1):
        raise OptionError(f"max_states: must be an integer >= 1, got {max_states!r}")
    if all_states and game.num_states > cap:
        raise OptionError(f"all_states: the game has {game.num_states} states, more than the "
                          f"page's limit of {cap} (max_states); embed the reachable states "
                          "only")
    return cap


def _plays(sol: SolveResult, seeds: Iterable[int], max_steps: int) -> list[dict]:
    """The sampled equilibrium plays (one per seed), then the most likely play."""
    from .policy import equilibrium_policies
    from .simulation import simulate

    game, model = sol.game, sol.model
    blue_pol, red_pol = equilibrium_policies(sol)
    plays = []
    for seed in seeds:
        run = simulate(game, blue_pol, red_pol, seed=int(seed), max_steps=max_steps)
        plays.append({"name": f"seed {int(seed)}", "seed": int(seed),
                      "positions": [[model.node_index(x) for x in pos] for pos in run.positions],
                      "graphs": [model.graph_index(g) for g in run.graphs],
                      "ammo": list(run.ammo), "cost": list(run.cost),
                      "reached_goal": bool(run.reached_goal)})
    likely = most_likely_play(sol, max_steps=max_steps)
    plays.append({"name": "most likely", "seed": None,
                  "positions": [game.positions[p].tolist() for _, _, p in likely["states"]],
                  "graphs": [k for _, k, _ in likely["states"]],
                  "ammo": [a for a, _, _ in likely["states"]], "cost": likely["cost"],
                  "reached_goal": likely["end"] == "goal", "end": likely["end"]})
    return plays


def _chosen_states(sol: SolveResult, plays: list[dict], all_states: bool, cap: int
                   ) -> tuple[list[tuple[int, int, int]], int | None]:
    """The ``(alpha, k, p)`` states to embed, and the number of reachable states (``None``
    with ``all_states``): every state, or the ``cap`` reachable ones nearest to the start
    plus every state of the plays."""
    game = sol.game
    if all_states:
        return [(a, k, p) for a in range(game.num_ammo) for k in range(game.num_graphs)
                for p in range(game.num_positions)], None
    reach = reachable_states(sol)
    chosen = reach[:cap]
    have = set(chosen)
    for play in plays:  # a sampled play may take a move below the threshold
        for pos, k, a in zip(play["positions"], play["graphs"], play["ammo"], strict=True):
            s = (a, k, game.position_index(pos))
            if s not in have:
                have.add(s)
                chosen.append(s)
    return chosen, len(reach)


def _state_entries(sol: SolveResult, chosen: list[tuple[int, int, int]],
                   local: dict[int, int]) -> dict[str, dict]:
    """The page's entry of every chosen state, keyed ``"alpha,k,i"``; the joint positions that
    blue's moves reach are added to ``local``."""
    game, model = sol.game, sol.model
    states = {}
    for a, k, p in chosen:
        labels = game.state_labels(a, k, p)
        strat = sol.strategies(labels)
        blue = []
        for e in strat["blue"]:
            moves = [(model.node_index(u), model.node_index(v)) for u, v in e["moves"]]
            q = game.position_index([v for _, v in moves])
            blue.append([e["probability"], [x for m in moves for x in m],
                         local.setdefault(q, len(local))])
        states[f"{a},{k},{local[p]}"] = {
            "lo": float(sol.v_lower[a, k, p]), "up": float(sol.v_upper[a, k, p]),
            "jl": _num(sol.bound_lower[a, k, p]), "ju": _num(sol.bound_upper[a, k, p]),
            "blue": blue,
            "red": [[model.graph_index(e["graph"]), e["probability"]] for e in strat["red"]],
            "mass": [[u, v, m] for (u, v), m in sol.edge_robots(labels).items()],
        }
    return states


def _model_data(model: Any, game: Any) -> dict:
    """The model as the page draws it: nodes, graphs, weighted edges, red's moves (every
    type's, for a typed model), layout."""
    from .plots import node_layout

    pos = node_layout(model)
    return {
        "name": model.name, "description": (model.description or "").strip(),
        "nodes": [str(x) for x in model.nodes], "goal": int(model.goal),
        "graphs": [str(g) for g in model.graphs],
        "edges": [[int(u), int(v), [float(w) for w in ws]] for (u, v), ws in
                  zip(model.edges.tolist(), model.weights.tolist(), strict=True)],
        "red_moves": [list(map(int, r)) for r in model.red_moves],
        "robots": int(model.robots), "ammo": int(model.ammo),
        "discount": float(model.discount), "reduced": bool(game.reduced),
        "layout": [list(pos[i]) for i in range(model.num_nodes)],
    }


def _bracket(b: tuple[float, float]) -> list[float]:
    return [float(b[0]), float(b[1])]


def typed_page_data(res: BayesResult, *, seeds: Iterable[int] = _DEFAULT_SEEDS,
                    max_steps: int = 200, compare: bool = True) -> dict:
    """Everything the explorer page of a typed model shows, as JSON-safe data.

    Parameters
    ----------
    res : BayesResult
        The solved typed game (:func:`adgt.solve` on a model with ``red.types``).
    seeds : iterable of int
        For each seed, one play per type (:func:`adgt.bayes.play.simulate_typed` with chance's
        draw fixed to that type), in the types' order.
    max_steps : int
        Cap on the length of each play.
    compare : bool
        Compute red's best reply to blue's strategy, per type
        (:meth:`~adgt.bayes.BayesResult.check`), once the bracket has closed.

    Returns
    -------
    dict
        ``format`` ``"adgt-explorer-typed"``, the ``model`` (as the plain page's), ``start``
        (positions as node indices, graph), ``types``
        (name, probability, ammo, moves, ``value_interval``: the full-information bracket),
        ``bracket`` (the proved Bayesian bracket at the prior), ``value_of_information`` and
        ``worst_type_premium`` (proved brackets), ``best_reply`` (or ``None``) and ``plays``:
        ``{"name", "red_type", "seed", "positions": [[node, ...], ...], "graphs",
        "switches", "beliefs": [[b per type], ...], "cost", "reached_goal"}``.

    Raises
    ------
    OptionError
        For a bad ``max_steps``.
    """
    from .bayes.play import simulate_typed

    if not (isinstance(max_steps, int) and max_steps >= 1):
        raise OptionError(f"max_steps: must be an integer >= 1, got {max_steps!r}")
    model, pg = res.model, res.public
    names = [t.name for t in model.red_types]
    full = {f["type"]: f for f in res.full_information()}
    types = [{"name": t.name, "probability": float(t.probability), "ammo": int(t.ammo),
              "moves": [list(map(int, r)) for r in t.moves],
              "value_interval": _bracket(full[t.name]["value_interval"])}
             for t in model.red_types]
    plays = []
    for seed in seeds:
        for name in names:
            run = simulate_typed(res, seed=int(seed), red_type=name, max_steps=max_steps)
            plays.append({"name": f"{name}, seed {int(seed)}", "red_type": name,
                          "seed": int(seed),
                          "positions": [[model.node_index(x) for x in pos]
                                        for pos in run.positions],
                          "graphs": [model.graph_index(g) for g in run.graphs],
                          "switches": [int(c) for c in run.switches],
                          "beliefs": [[float(b[n]) for n in names] for b in run.beliefs],
                          "cost": [float(x) for x in run.cost],
                          "reached_goal": bool(run.reached_goal)})
    best = None
    if compare and res.converged:
        chk = res.check()
        best = {"per_type": [_num(chk["per_type"][n]) for n in names],
                "expected": _num(chk["expected"]), "exact": bool(chk["exact"]),
                "meaning": chk["meaning"]}
    _, k0, p0 = pg.start
    return {
        "format": "adgt-explorer-typed",
        "adgt_version": __version__,
        "model_hash": model_hash(model),
        "model": _model_data(model, pg.game),
        "converged": bool(res.converged),
        "solver": {"method": res.method, "backend": res.solver, "tolerance": res.tol,
                   "iterations": int(res.num_iter), "seconds": float(res.wall_time_s)},
        "start": {"positions": pg.game.positions[p0].tolist(), "graph": int(k0)},
        "types": types,
        "bracket": _bracket(res.interval()),
        "value_of_information": _bracket(res.value_of_information()),
        "worst_type_premium": _bracket(res.worst_type_premium()),
        "best_reply": best,
        "plays": plays,
    }


def page_html(data: dict) -> str:
    """The explorer page for :func:`page_data`'s (or :func:`typed_page_data`'s) ``data``: one
    HTML document, no external resources (the template, style and script are
    ``adgt/explorer.{html,css,js}``)."""
    payload = json.dumps(data, separators=(",", ":"), allow_nan=False)
    payload = payload.replace("<", "\\u003c")  # no "</script>" or "<!--" in the embedded JSON
    title = html.escape(f"{data['model']['name']}: equilibrium explorer (adgt)")
    page = {ext: resources.files("adgt").joinpath(f"explorer.{ext}").read_text(encoding="utf-8")
            for ext in ("html", "css", "js")}
    return (page["html"].replace("@TITLE@", title).replace("@CSS@", page["css"])
            .replace("@JS@", page["js"]).replace("@DATA@", payload))


def write_html(sol: SolveResult | BayesResult, path: str | os.PathLike[str],
               **options: Any) -> Path:
    """Write the explorer page of a solved game, plain or typed, to ``path`` (``options``:
    :func:`page_data`).

    Returns
    -------
    pathlib.Path
        The path written.

    Raises
    ------
    OptionError
        If the file cannot be written, or for bad options.

    Examples
    --------
    >>> import adgt, tempfile, os
    >>> sol = adgt.solve(adgt.load_model("models/two-branches.yaml"))
    >>> out = sol.to_html(os.path.join(tempfile.mkdtemp(), "game.html"))
    >>> out.read_text().startswith("<!DOCTYPE html>")
    True
    """
    path = Path(path)
    text = page_html(page_data(sol, **options))
    try:
        path.write_text(text, encoding="utf-8")
    except OSError as exc:
        raise OptionError(f"path: cannot write {str(path)!r} ({exc.strerror})") from None
    return path
