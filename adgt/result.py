"""The result of solving a game (after QuantEcon's ``DPSolveResult``, typed and frozen).

The result holds the values (the certified bracket and the paper's bounds) and both players'
strategies as policy objects (:class:`~adgt.policy.BluePolicy`,
:class:`~adgt.policy.RedPolicy`, exactly the solver's arrays); states are addressed through
the game (:meth:`~adgt.state_space.JointStateGraph.state_index`). Text and JSON formatting
live in :mod:`adgt.report`.
"""

from __future__ import annotations

import os
from dataclasses import InitVar, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .errors import AdgtError
from .model import Model
from .policy import BluePolicy, RedPolicy
from .report import summary_text
from .state_space import JointStateGraph, State

__all__ = ["SolveResult", "State", "relative_gap", "strategy_arrays", "value_floor"]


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
    blue : BluePolicy
        Blue's mixed strategy :math:`\\sigma_{blue}`, exactly as the solver returned (and
        certified) it: CSR over flat states ``game.flat_index(alpha, k, p)``.
    red : RedPolicy
        Red's mixed strategy :math:`\\sigma_{red}`: probability of each next graph.
    red_prob, blue_ptr, blue_act, blue_prob : ndarray (read-only properties)
        Views of the policies' arrays (``red.prob``, ``blue.ptr``, ``blue.act``,
        ``blue.prob``), kept for the solver and older callers. The constructor and
        ``dataclasses.replace`` take the strategies under these names (``blue`` and ``red``
        are built from them and cannot be passed).
    polished : bool
        Whether the bracket was tightened to the players' exact best responses to the
        returned strategies (``v_lower`` = blue's best response to red's strategy,
        ``v_upper`` = red's best response to blue's strategy, where those are tighter).
    best_response_values : tuple of ndarray or None
        Where the polish computed them (``adgt.solve``'s default does after a converged value
        iteration): the exact values ``(J^min_x, J^max_y)`` of blue's best response to the
        returned red strategy and of red's best response to the returned blue strategy, at
        every state (reused by :func:`adgt.evaluation.check_equilibrium`).
    num_iter : int
        Sweeps performed (summed over sub-games for the layered method).
    converged : bool
        Whether ``v_upper - v_lower <= tol * v_upper`` holds at every state.
    gap : float
        Largest relative bracket width over all states.
    history : list of float
        Relative bracket width after each sweep.

    Raises
    ------
    PolicyError
        If the strategy arrays are not strategies of ``game``.
    """

    game: JointStateGraph = field(repr=False)
    v_lower: NDArray[np.float64] = field(repr=False)
    v_upper: NDArray[np.float64] = field(repr=False)
    bound_lower: NDArray[np.float64] = field(repr=False)
    bound_upper: NDArray[np.float64] = field(repr=False)
    blue: BluePolicy = field(init=False, repr=False)
    red: RedPolicy = field(init=False, repr=False)
    red_prob: InitVar[NDArray[np.float64] | None] = None
    blue_ptr: InitVar[NDArray[np.int64] | None] = None
    blue_act: InitVar[NDArray[np.int64] | None] = None
    blue_prob: InitVar[NDArray[np.float64] | None] = None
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

    def __post_init__(self, red_prob, blue_ptr, blue_act, blue_prob) -> None:
        # The one mutation of a frozen result: ``blue`` and ``red`` are derived from the
        # solver's arrays (init-only, so that ``replace(res, blue_ptr=...)`` keeps working).
        if any(x is None for x in (red_prob, blue_ptr, blue_act, blue_prob)):
            raise TypeError("SolveResult: red_prob, blue_ptr, blue_act and blue_prob are "
                            "required")
        object.__setattr__(self, "red", RedPolicy(self.game, red_prob, name="equilibrium"))
        object.__setattr__(self, "blue", BluePolicy(self.game, blue_ptr, blue_act, blue_prob,
                                                    name="equilibrium"))

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_blocks(cls, *, game: JointStateGraph, v_lower, v_upper, blocks, **kw) -> SolveResult:
        """Assemble the result from the solver's per-(alpha, k) blocks (internal)."""
        strategies = block_strategy_arrays(game, blocks)
        rel = relative_gap(v_lower, v_upper, value_floor(game.model))
        return cls(game=game, v_lower=v_lower, v_upper=v_upper, gap=float(rel.max()),
                   **strategies, **kw)

    # ------------------------------------------------------------------ states
    @property
    def model(self) -> Model:
        """The solved model."""
        return self.game.model

    def state_index(self, state: State | None = None) -> tuple[int, int, int]:
        """``(alpha, k, p)`` of a state: :meth:`JointStateGraph.state_index` (same rule)."""
        return self.game.state_index(state)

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
        """Flat state index: :meth:`JointStateGraph.flat_index`."""
        return self.game.flat_index(a, k, p)

    def blue_strategy(self, a: int, k: int, p: int) -> tuple[NDArray[np.int64], NDArray]:
        """Blue's mixed strategy at indices (a, k, p): global action indices and probabilities."""
        return self.blue.at(a, k, p)

    def red_strategy(self, a: int, k: int, p: int) -> NDArray[np.float64]:
        """Red's mixed strategy at indices (a, k, p): probability of each next graph."""
        return self.red.at(a, k, p)

    def strategies(self, state: State | None = None) -> dict[str, list[dict]]:
        """Both players' mixed strategies at a state, with labels.

        Returns ``{"blue": [{"moves": [[from, to], ...], "probability": q}, ...],
        "red": [{"graph": name, "probability": q}, ...]}``; entries below
        :data:`~adgt.state_space.STRATEGY_CUTOFF` are left out.
        """
        return {"blue": self.blue.strategy(state), "red": self.red.strategy(state)}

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
        """JSON-safe summary at a state (default: the start state).

        ``adgt solve --json`` prints exactly these keys, plus ``exploitability`` and
        ``goal_probability`` when the equilibrium check runs (not with ``--no-check``).
        """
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
            "policy": self.strategies(("index", a, k, p)),
            "solver": {"method": self.method, "backend": self.solver,
                       "iterations": self.num_iter, "seconds": self.wall_time_s,
                       "tolerance": self.tol, "relative_gap": self.gap,
                       "states": self.game.num_states, "joint_actions": self.game.num_actions,
                       "stage_games": self.stage_stats, "polished": self.polished},
        }

    def summary(self, state: State | None = None) -> str:
        """A readable multi-line summary at a state: :func:`adgt.report.summary_text`."""
        return summary_text(self.to_dict(state), self.model.description)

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
    strategies (P, m) and blue's strategy, dense over all actions or sparse as a pair
    ``(actions, probabilities)`` (distinct global actions, any order). Returns ``red_prob``,
    ``blue_ptr``, ``blue_act`` and ``blue_prob``; the terminal position is pinned (red stays).
    """
    A1, K, P = game.num_ammo, game.num_graphs, game.num_positions
    red = np.zeros((A1 * K, P, K))
    counts, acts, probs = [], [], []
    for b, (rows, x, y) in enumerate(blocks):
        red[b][:, list(rows)] = x
        if isinstance(y, tuple):  # sparse: sorted by action, the zeros dropped
            act, prob = y
            order = np.argsort(act, kind="stable")
            act, prob = act[order], prob[order]
            nz = act[prob > 0]
            val = prob[prob > 0]
        else:
            nz = np.flatnonzero(y > 0)
            val = y[nz]
        pos = np.searchsorted(game.act_ptr, nz, side="right") - 1
        counts.append(np.bincount(pos, minlength=P))
        acts.append(nz)
        probs.append(val)
    red = red.reshape(A1, K, P, K)
    red[:, :, game.terminal, :] = 0.0
    for k in range(K):
        red[:, k, game.terminal, k] = 1.0
    ptr = np.concatenate([[0], np.cumsum(np.concatenate(counts))]).astype(np.int64)
    return {"red_prob": red, "blue_ptr": ptr, "blue_act": np.concatenate(acts),
            "blue_prob": np.concatenate(probs)}


def block_strategy_arrays(game: JointStateGraph, blocks: dict) -> dict[str, NDArray]:
    """:func:`strategy_arrays` of the solver's per-(alpha, k) blocks (``rows``, red's ``x``
    and blue's sparse ``y_col``, ``y_prob``)."""
    return strategy_arrays(game, ((blocks[(a, k)].rows, blocks[(a, k)].x,
                                   (blocks[(a, k)].y_col, blocks[(a, k)].y_prob))
                                  for a in range(game.num_ammo)
                                  for k in range(game.num_graphs)))


def _array_view(player: str, name: str, doc: str) -> property:
    return property(lambda self: getattr(getattr(self, player), name), doc=doc)


# Read-only views with the solver's names, attached after the dataclass is built so that the
# init-only arguments of the same names keep their ``None`` defaults.
SolveResult.red_prob = _array_view("red", "prob", "Red's strategy, ``red.prob``, shape "
                                   "(ammo + 1, K, P, K).")
SolveResult.blue_ptr = _array_view("blue", "ptr", "Blue's CSR pointer, ``blue.ptr``.")
SolveResult.blue_act = _array_view("blue", "act", "Blue's global actions, ``blue.act``.")
SolveResult.blue_prob = _array_view("blue", "prob", "Blue's probabilities, ``blue.prob``.")
