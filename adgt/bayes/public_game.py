"""The public game of a typed model: what blue sees, and each red type's place in it.

Red's type :math:`\\theta` (``red.types``) is drawn once from the prior :math:`b_0` and fixes its
initial ammo :math:`\\bar\\alpha_\\theta` and action graph. Blue sees the positions, the graph and
therefore the number :math:`c` of switches so far, never the type; the *public state* is
:math:`s = (p, k, c)`, and type :math:`\\theta` is at its full-information state
:math:`(p, k, \\bar\\alpha_\\theta - c)` (alive while :math:`c \\le \\bar\\alpha_\\theta`).

Public states are numbered ``s = (c * K + k) * P + p`` over the positions of the most capable
red's joint state graph (the positions depend on the graph and the robots only, so every type's
game has the same ones).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..certify import round_down, round_up
from ..model import Model
from ..result import SolveResult
from ..state_space import JointStateGraph
from .misspecification import cross_evaluate

__all__ = ["PublicGame"]


@dataclass(eq=False)
class PublicGame:
    """The public states of a typed model and the certified full-information corners.

    Attributes
    ----------
    model : Model
        The typed model.
    game : JointStateGraph
        The joint state graph of the most capable red (:meth:`Model.capable_model`): its
        positions and blue actions are every type's.
    prior : ndarray, shape (T,)
        :math:`b_0`, the types' probabilities as given.
    full : list of SolveResult
        The full-information solution of each type.
    capable : SolveResult
        The full-information solution of the most capable red.
    lower_corner, upper_corner : ndarray, shape (C, K, P, T)
        Type :math:`\\theta`'s certified full-information bracket at its state
        :math:`(p, k, \\bar\\alpha_\\theta - c)`: the value at the belief that is sure of
        :math:`\\theta` (0 where the type is not alive).
    upper_capable : ndarray, shape (C, K, P)
        The most capable red's certified upper end at :math:`(p, k, \\bar\\alpha - c)`: an upper
        bound on what blue pays by playing that red's equilibrium, against every type.
    upper_assumed : ndarray, shape (1 + T, C, K, P, T)
        ``upper_assumed[h, c, k, p, t]``: a proved upper bound of what blue pays from public
        state (c, k, p) against type t when it plays the full-information equilibrium of the
        most capable red (h = 0) or of type h - 1, evaluated exactly
        (:func:`~adgt.bayes.misspecification.cross_evaluate`); ``inf`` where not proved.
    value_assumed : ndarray, shape (1 + T, C, K, P, T)
        The exact costs that ``upper_assumed`` bounds (red's best reply by policy iteration).
    cost_down, cost_up : ndarray, shape (A, K)
        The stage costs rounded outwards (the robots' weights are summed in floating point).
    """

    model: Model
    game: JointStateGraph
    prior: NDArray[np.float64]
    full: list[SolveResult]
    capable: SolveResult
    lower_corner: NDArray[np.float64] = field(init=False, repr=False)
    upper_corner: NDArray[np.float64] = field(init=False, repr=False)
    upper_capable: NDArray[np.float64] = field(init=False, repr=False)
    cost_down: NDArray[np.float64] = field(init=False, repr=False)
    cost_up: NDArray[np.float64] = field(init=False, repr=False)
    upper_assumed: NDArray[np.float64] = field(init=False, repr=False)
    value_assumed: NDArray[np.float64] = field(init=False, repr=False)
    _allowed: NDArray[np.bool_] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        C, K, P, T = self.num_layers, self.num_graphs, self.num_positions, self.num_types
        ammo = self.ammo
        self.lower_corner = np.zeros((C, K, P, T))
        self.upper_corner = np.zeros((C, K, P, T))
        for t, sol in enumerate(self.full):
            for c in range(ammo[t] + 1):
                self.lower_corner[c, :, :, t] = sol.v_lower[ammo[t] - c]
                self.upper_corner[c, :, :, t] = sol.v_upper[ammo[t] - c]
        a_max = self.model.ammo
        self.upper_capable = np.stack([self.capable.v_upper[a_max - c] for c in range(C)])
        M = self.model.robots
        cost = self.game.act_cost
        self.cost_down = round_down(cost, M - 1) if M > 1 else cost
        self.cost_up = round_up(cost, M - 1) if M > 1 else cost
        # allowed[c, k, r, t]: type t, alive at layer c, may pick next graph r from graph k
        allowed = np.zeros((C, K, K, T), dtype=bool)
        for t, rt in enumerate(self.model.red_types):
            for c in range(min(ammo[t], C - 1) + 1):
                for k in range(K):
                    if ammo[t] - c >= 1:
                        allowed[c, k, list(rt.moves[k]), t] = True
                    else:
                        allowed[c, k, k, t] = True
        self._allowed = allowed
        self.upper_assumed = np.full((1 + T, C, K, P, T), np.inf)
        self.value_assumed = np.zeros((1 + T, C, K, P, T))
        for h, sol in enumerate([self.capable, *self.full]):
            for t, target in enumerate(self.full):
                ce = cross_evaluate(sol, target.game)
                for c in range(ammo[t] + 1):
                    self.value_assumed[h, c, :, :, t] = ce.values[ammo[t] - c]
                up = ce.upper
                if sol is target:  # its own certified bracket bounds the same strategy
                    up = target.v_upper if T == 1 else np.minimum(up, target.v_upper)
                for c in range(ammo[t] + 1):
                    self.upper_assumed[h, c, :, :, t] = up[ammo[t] - c]
        for t in range(T):  # a type that is not alive carries no weight
            self.upper_assumed[:, ammo[t] + 1:, :, :, t] = 0.0
        # the most capable red's own bound holds against every type
        for t in range(T):
            self.upper_assumed[0, :, :, :, t] = np.minimum(
                self.upper_assumed[0, :, :, :, t],
                np.where((np.arange(C) <= ammo[t])[:, None, None], self.upper_capable, 0.0))

    # ------------------------------------------------------------------ sizes
    @property
    def num_types(self) -> int:
        """Number of red types T."""
        return len(self.model.red_types)

    @property
    def num_layers(self) -> int:
        """Number of switch counts C = max ammo + 1."""
        return self.model.ammo + 1

    @property
    def num_graphs(self) -> int:
        """Number of graphs K."""
        return self.model.num_graphs

    @property
    def num_positions(self) -> int:
        """Number of joint positions P."""
        return self.game.num_positions

    @property
    def ammo(self) -> NDArray[np.int64]:
        """Each type's initial ammo, shape (T,)."""
        return np.array([t.ammo for t in self.model.red_types], dtype=np.int64)

    @property
    def start(self) -> tuple[int, int, int]:
        """The start state as ``(c, k, p)``."""
        return 0, self.model.start_graph, self.game.start

    # ------------------------------------------------------------------ structure
    def alive(self, c: int) -> NDArray[np.bool_]:
        """Which types can be at switch count ``c`` (ammo at least c), shape (T,)."""
        return self.ammo >= c

    def allowed(self, c: int, k: int) -> NDArray[np.bool_]:
        """``allowed[r, t]``: type t may pick next graph r at graph k after c switches."""
        return self._allowed[c, k]

    def successor(self, c: int, k: int, q: int, r: int) -> tuple[int, int, int]:
        """The public state after blue moves to position q and red picks graph r."""
        return c + (r != k), r, q

    def is_terminal(self, p: int) -> bool:
        """Whether p is the position with every robot at the goal."""
        return p == self.game.terminal

    def actions(self, p: int) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
        """Blue's global action indices at position p and their next positions."""
        lo, hi = self.game.act_ptr[p], self.game.act_ptr[p + 1]
        return np.arange(lo, hi), self.game.act_next[lo:hi]

    def labels(self, c: int, k: int, p: int) -> dict[str, Any]:
        """The public state with labels: positions, graph, switches."""
        positions, graph, _ = self.game.state_labels(0, k, p)
        return {"positions": list(positions), "graph": graph, "switches": int(c)}
