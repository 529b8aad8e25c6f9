"""The result of solving a game (after QuantEcon's ``DPSolveResult``, typed and frozen).

The result holds the values (the certified bracket and the paper's bounds) and both players'
strategies as policy objects (:class:`~adgt.policy.BluePolicy`,
:class:`~adgt.policy.RedPolicy`, exactly the solver's arrays); states are addressed through
the game (:meth:`~adgt.state_space.JointStateGraph.state_index`). Text and JSON formatting
live in :mod:`adgt.summary`.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .errors import AdgtError, PolicyError
from .model import Model
from .policy import BluePolicy, RedPolicy
from .state_space import JointStateGraph, State
from .summary import summary_text

__all__ = ["SolveResult", "State"]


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
        Blue's mixed strategy :math:`\\sigma_{blue}`, the one the bracket certifies and the
        best responses evaluate (the LP's, clipped at 0 and renormalised per state): CSR over
        flat states ``game.flat_index(alpha, k, p)``.
    red : RedPolicy
        Red's mixed strategy :math:`\\sigma_{red}`: probability of each next graph.
    red_prob, blue_ptr, blue_act, blue_prob : ndarray (read-only properties)
        The policies' arrays (``red.prob``, ``blue.ptr``, ``blue.act``, ``blue.prob``), as
        the solver and :mod:`adgt.certify` use them; :func:`adgt._brackets.strategy_policies`
        builds ``blue`` and ``red`` from such arrays.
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
        If ``blue`` or ``red`` is not a policy of ``game``.
    """

    game: JointStateGraph = field(repr=False)
    v_lower: NDArray[np.float64] = field(repr=False)
    v_upper: NDArray[np.float64] = field(repr=False)
    bound_lower: NDArray[np.float64] = field(repr=False)
    bound_upper: NDArray[np.float64] = field(repr=False)
    blue: BluePolicy = field(repr=False)
    red: RedPolicy = field(repr=False)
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

    def __post_init__(self) -> None:
        for name, cls in (("blue", BluePolicy), ("red", RedPolicy)):
            pol = getattr(self, name)
            if not isinstance(pol, cls):
                raise PolicyError(f"SolveResult.{name}: expected a {cls.__name__}, got "
                                  f"{type(pol).__name__}")
            if pol.game is not self.game:
                raise PolicyError(f"SolveResult.{name}: a policy of another game; build it "
                                  "from the result's JointStateGraph")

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
    @property
    def red_prob(self) -> NDArray[np.float64]:
        """Red's strategy, ``red.prob``, shape (ammo + 1, K, P, K)."""
        return self.red.prob

    @property
    def blue_ptr(self) -> NDArray[np.int64]:
        """Blue's CSR pointer over the flat states, ``blue.ptr``."""
        return self.blue.ptr

    @property
    def blue_act(self) -> NDArray[np.int64]:
        """Blue's global actions, ``blue.act``."""
        return self.blue.act

    @property
    def blue_prob(self) -> NDArray[np.float64]:
        """Blue's probabilities, ``blue.prob``."""
        return self.blue.prob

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
        """A readable multi-line summary at a state: :func:`adgt.summary.summary_text`."""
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
