"""The result of solving a game (after QuantEcon's ``DPSolveResult``, typed and frozen)."""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .errors import AdgtError, ModelError
from .model import Model
from .state_space import JointStateGraph

__all__ = ["SolveResult", "State", "relative_gap", "strategy_arrays", "value_floor"]

#: A state as labels: (positions, graph, ammo); positions is a node or a list of nodes.
State = tuple[Any, Any, int]

_SHOW = 1e-9  # strategy entries below this are not reported


@dataclass(frozen=True, kw_only=True, eq=False)
class SolveResult:
    """Result of :func:`adgt.solve`.

    Value arrays are indexed ``[alpha, k, p]`` (ammo, graph, joint position; see
    :class:`~adgt.state_space.JointStateGraph`).

    Attributes
    ----------
    v_lower, v_upper : ndarray, shape (ammo + 1, K, P)
        The certified bracket :math:`L \\le V^* \\le U` at every state.
    bound_lower, bound_upper : ndarray, shape (ammo + 1, K, P)
        The paper's security bounds :math:`\\underline J` and :math:`\\bar J`.
    red_prob : ndarray, shape (ammo + 1, K, P, K)
        Red's mixed strategy: probability of each next graph.
    blue_ptr, blue_act, blue_prob : ndarray
        Blue's mixed strategy in CSR form over flat states ``(alpha * K + k) * P + p``:
        global action indices (``game.act_next``) and their probabilities.
    polished : bool
        Whether the bracket was tightened to the players' exact best responses to the
        returned strategies (``v_lower`` = blue's best response to red's strategy,
        ``v_upper`` = red's best response to blue's strategy, where those are tighter).
    best_response_values : tuple of ndarray or None
        With ``polished``: the exact values ``(J^min_x, J^max_y)`` of blue's best response to
        the returned red strategy and of red's best response to the returned blue strategy, at
        every state (reused by :func:`adgt.evaluation.check_equilibrium`).
    num_iter : int
        Sweeps performed (summed over sub-games for the layered method).
    converged : bool
        Whether ``v_upper - v_lower <= tol * v_upper`` holds at every state.
    gap : float
        Largest relative bracket width over all states.
    history : list of float
        Relative bracket width after each sweep.
    """

    game: JointStateGraph = field(repr=False)
    v_lower: NDArray[np.float64] = field(repr=False)
    v_upper: NDArray[np.float64] = field(repr=False)
    bound_lower: NDArray[np.float64] = field(repr=False)
    bound_upper: NDArray[np.float64] = field(repr=False)
    red_prob: NDArray[np.float64] = field(repr=False)
    blue_ptr: NDArray[np.int64] = field(repr=False)
    blue_act: NDArray[np.int64] = field(repr=False)
    blue_prob: NDArray[np.float64] = field(repr=False)
    num_iter: int
    converged: bool
    gap: float
    method: str
    solver: str
    tol: float
    max_iter: int
    wall_time_s: float
    build_time_s: float = 0.0
    history: list[float] = field(default_factory=list, repr=False)
    stage_stats: dict = field(default_factory=dict)
    polished: bool = False
    best_response_values: tuple | None = field(default=None, repr=False)

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_blocks(cls, *, game: JointStateGraph, v_lower, v_upper, blocks, **kw) -> SolveResult:
        """Assemble the result from the solver's per-(alpha, k) blocks (internal)."""
        strategies = strategy_arrays(
            game, ((blocks[(a, k)].rows, blocks[(a, k)].x, blocks[(a, k)].y)
                   for a in range(game.num_ammo) for k in range(game.num_graphs)))
        rel = relative_gap(v_lower, v_upper, value_floor(game.model))
        return cls(game=game, v_lower=v_lower, v_upper=v_upper, gap=float(rel.max()),
                   **strategies, **kw)

    # ------------------------------------------------------------------ states
    @property
    def model(self) -> Model:
        """The solved model."""
        return self.game.model

    def state_index(self, state: State | None = None) -> tuple[int, int, int]:
        """``(alpha, k, p)`` indices of a state given by labels; ``None`` is the start state."""
        if state is None:
            return self.game.start_state
        if not (isinstance(state, tuple | list) and len(state) == 3):
            raise ModelError("state: expected (positions, graph, ammo)")
        positions, graph, ammo = state
        model = self.model
        if not isinstance(positions, list | tuple):
            positions = [positions] * model.robots
        idx = [model.node_index(x) for x in positions]
        if len(idx) == 1:
            idx = idx * model.robots
        p = self.game.position_index(idx)
        k = model.graph_index(graph)
        if not (isinstance(ammo, int) and 0 <= ammo <= model.ammo):
            raise ModelError(f"state.ammo: must be an integer in [0, {model.ammo}], got {ammo!r}")
        return (ammo, k, p)

    def interval(self, state: State | None = None) -> tuple[float, float]:
        """The certified bracket ``(L, U)`` of the value at a state."""
        a, k, p = self.state_index(state)
        return float(self.v_lower[a, k, p]), float(self.v_upper[a, k, p])

    def value(self, state: State | None = None) -> float:
        """The game value V at a state (midpoint of its certified bracket).

        Raises
        ------
        AdgtError
            If the solve did not converge: use :meth:`interval` for the bracket reached.
        """
        lo, up = self.interval(state)
        if not self.converged:
            raise AdgtError(f"the value bracket did not close: [{lo:.10g}, {up:.10g}]; "
                            "raise max_iter or tol")
        return 0.5 * (lo + up)

    @property
    def v(self) -> NDArray[np.float64]:
        """Midpoint values at every state, shape (ammo + 1, K, P)."""
        return 0.5 * (self.v_lower + self.v_upper)

    def bounds(self, state: State | None = None) -> tuple[float, float]:
        """The paper's bounds :math:`(\\underline J, \\bar J)` at a state."""
        a, k, p = self.state_index(state)
        return float(self.bound_lower[a, k, p]), float(self.bound_upper[a, k, p])

    # ------------------------------------------------------------------ strategies
    def flat_index(self, a: int, k: int, p: int) -> int:
        """Flat state index ``(a * K + k) * P + p``."""
        return (a * self.game.num_graphs + k) * self.game.num_positions + p

    def blue_strategy(self, a: int, k: int, p: int) -> tuple[NDArray[np.int64], NDArray]:
        """Blue's mixed strategy at indices (a, k, p): global action indices and probabilities."""
        s = self.flat_index(a, k, p)
        lo, hi = self.blue_ptr[s], self.blue_ptr[s + 1]
        return self.blue_act[lo:hi], self.blue_prob[lo:hi]

    def red_strategy(self, a: int, k: int, p: int) -> NDArray[np.float64]:
        """Red's mixed strategy at indices (a, k, p): probability of each next graph."""
        return self.red_prob[a, k, p]

    def strategies(self, state: State | None = None) -> dict[str, list[dict]]:
        """Both players' mixed strategies at a state, with labels.

        Returns ``{"blue": [{"moves": [[from, to], ...], "probability": q}, ...],
        "red": [{"graph": name, "probability": q}, ...]}``; entries below 1e-9 are left out.
        """
        a, k, p = self.state_index(state)
        model = self.model
        acts, probs = self.blue_strategy(a, k, p)
        blue = []
        for j, q in sorted(zip(acts.tolist(), probs.tolist(), strict=True), key=lambda t: -t[1]):
            if q < _SHOW:
                continue
            moves = [[model.nodes[u], model.nodes[v]] for u, v in self.game.moves(p, j, k)]
            blue.append({"moves": moves, "probability": q})
        red = [{"graph": model.graphs[g], "probability": float(q)}
               for g, q in enumerate(self.red_strategy(a, k, p)) if q >= _SHOW]
        return {"blue": blue, "red": red}

    def edge_robots(self, state: State | None = None) -> dict[tuple[int, int], float]:
        """Expected number of robots taking each move under blue's strategy at a state.

        Keys are ``(u, v)`` node indices (``u == v``: waiting), summed over blue's joint moves
        of :meth:`strategies` weighted by their probabilities; for one robot, the probability
        of each move. These are the arrows of ``adgt draw --what policy``.
        """
        model = self.model
        mass: dict[tuple[int, int], float] = {}
        for entry in self.strategies(state)["blue"]:
            q = float(entry["probability"])
            for u, v in entry["moves"]:
                e = (model.node_index(u), model.node_index(v))
                mass[e] = mass.get(e, 0.0) + q
        return mass

    # ------------------------------------------------------------------ reports
    def to_dict(self, state: State | None = None) -> dict:
        """JSON-safe summary at a state (default: the start state), as ``adgt solve --json``."""
        model = self.model
        a, k, p = self.state_index(state)
        lo, up = float(self.v_lower[a, k, p]), float(self.v_upper[a, k, p])
        value = 0.5 * (lo + up) if self.converged else None
        nodes = [model.nodes[i] for i in self.game.positions[p]]
        return {
            "model": model.name,
            "discount": model.discount,
            "robots": model.robots,
            "start": {"positions": nodes, "graph": model.graphs[k], "ammo": a},
            "value": value,
            "value_per_robot": None if value is None else value / model.robots,
            "value_interval": [lo, up],
            "converged": self.converged,
            "bounds": {"lower": float(self.bound_lower[a, k, p]),
                       "upper": float(self.bound_upper[a, k, p])},
            "policy": self.strategies((nodes, model.graphs[k], a)),
            "solver": {"method": self.method, "backend": self.solver,
                       "iterations": self.num_iter, "seconds": self.wall_time_s,
                       "tolerance": self.tol, "relative_gap": self.gap,
                       "states": self.game.num_states, "joint_actions": self.game.num_actions,
                       "stage_games": self.stage_stats, "polished": self.polished},
        }

    def summary(self, state: State | None = None) -> str:
        """A readable multi-line summary at a state (default: the start state)."""
        d = self.to_dict(state)
        model = self.model
        lo, up = d["value_interval"]
        lines = [f"model:           {d['model']}"]
        if model.description:
            lines.append(f"description:     {model.description.strip().splitlines()[0]}")
        lines += [
            f"start:           positions {d['start']['positions']}, graph "
            f"{d['start']['graph']}, ammo {d['start']['ammo']}",
            f"robots:          {d['robots']}",
            f"discount:        {_num(d['discount'])}",
        ]
        if d["value"] is not None:
            lines.append(f"value:           {_num(d['value'])}")
            lines.append(f"value per robot: {_num(d['value_per_robot'])}")
        else:
            lines.append("value:           NOT CONVERGED (bracket below did not close)")
        lines += [
            f"certified:       [{lo:.12g}, {up:.12g}]  (relative width {_rel(lo, up):.2g})",
            f"bounds:          J_lower = {_num(d['bounds']['lower'])}, "
            f"J_upper = {_num(d['bounds']['upper'])}",
            "blue strategy:",
        ]
        for e in d["policy"]["blue"]:
            mv = ", ".join(f"{u}->{v}" for u, v in e["moves"])
            lines.append(f"  {e['probability']:.6f}  {mv}")
        lines.append("red strategy (next graph):")
        for e in d["policy"]["red"]:
            lines.append(f"  {e['probability']:.6f}  {e['graph']}")
        s = d["solver"]
        lines.append(f"solver:          {s['method']} / {s['backend']}, {s['iterations']} sweeps, "
                     f"{s['states']} states, {s['joint_actions']} joint actions, "
                     f"{s['seconds']:.3f} s")
        return "\n".join(lines)

    def to_html(self, path: str | os.PathLike[str], **options: Any) -> Path:
        """Write the equilibrium explorer, one self-contained HTML page, to ``path``.

        A thin wrapper of :func:`adgt.explorer.write_html` (``options`` are passed on, e.g.
        ``seeds``, ``all_states``); returns the path written.
        """
        from .explorer import write_html  # the explorer builds on this module

        return write_html(self, path, **options)

    def to_frame(self, *, top: int = 3, reach: bool = True) -> Any:
        """One row per state as a ``pandas.DataFrame`` (see :func:`adgt.tables.state_table`).

        Columns: positions, graph, ammo, the bracket, the bounds, both players' top moves and
        strategies, and the probability of visiting the state from the start under the
        returned strategies. Needs the optional extra ``pandas``.
        """
        from .tables import to_frame  # lazy: tables imports result

        return to_frame(self, top=top, reach=reach)

    def _repr_html_(self) -> str:
        from .display import result_html

        return result_html(self)

    def __repr__(self) -> str:
        return (f"SolveResult(model={self.model.name!r}, converged={self.converged}, "
                f"gap={self.gap:.2g}, num_iter={self.num_iter}, method={self.method!r}, "
                f"solver={self.solver!r})")


def value_floor(model: Model) -> float:
    """The absolute floor of the stopping rule: the smallest positive weight (1 if none).

    The rule is ``U - L <= tol * max(U, floor)`` at every state, so a value of 0 (or one far
    below every cost) converges with an absolute width of ``tol * floor``.
    """
    w = model.weights[model.weights > 0]
    return float(w.min()) if w.size else 1.0


def relative_gap(v_lower: NDArray[np.float64], v_upper: NDArray[np.float64],
                 floor: float = 0.0) -> NDArray:
    """Bracket width relative to ``max(|U|, floor)`` per state (0 where ``L == U``)."""
    gap = v_upper - v_lower
    scale = np.maximum(np.abs(v_upper), max(floor, 1e-300))
    with np.errstate(invalid="ignore"):
        return np.where(gap == 0, 0.0, gap / scale)


def strategy_arrays(game: JointStateGraph, blocks) -> dict[str, NDArray]:
    """Both players' strategies as :class:`SolveResult` arrays.

    ``blocks`` yields ``(rows, x, y)`` per block in ``(alpha, k)`` order: red's moves, red's
    strategies (P, m) and blue's dense strategy over all actions. Returns ``red_prob``,
    ``blue_ptr``, ``blue_act`` and ``blue_prob``; the terminal position is pinned (red stays).
    """
    A1, K, P = game.num_ammo, game.num_graphs, game.num_positions
    red = np.zeros((A1 * K, P, K))
    game_of_col = np.repeat(np.arange(P), np.diff(game.act_ptr))
    counts, acts, probs = [], [], []
    for b, (rows, x, y) in enumerate(blocks):
        red[b][:, list(rows)] = x
        nz = np.flatnonzero(y > 0)
        counts.append(np.bincount(game_of_col[nz], minlength=P))
        acts.append(nz)
        probs.append(y[nz])
    red = red.reshape(A1, K, P, K)
    red[:, :, game.terminal, :] = 0.0
    for k in range(K):
        red[:, k, game.terminal, k] = 1.0
    ptr = np.concatenate([[0], np.cumsum(np.concatenate(counts))]).astype(np.int64)
    return {"red_prob": red, "blue_ptr": ptr, "blue_act": np.concatenate(acts),
            "blue_prob": np.concatenate(probs)}


def _num(x: float) -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "n/a"
    return f"{x:.10g}"


def _rel(lo: float, up: float) -> float:
    return 0.0 if up - lo <= 0 else (up - lo) / max(abs(up), 1e-300)
