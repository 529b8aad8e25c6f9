"""Blue's strategy in the typed game: a finite controller over the public states.

Node 0 plays the most capable red's full-information equilibrium, node ``1 + t`` type t's, at
every public state (at :math:`(p, k, \\bar\\alpha - c)` of that game, clipped at 0 ammo); every
other node is an upper backup (:class:`~adgt.bayes.backup.UpperBackup`): a mixture over blue's
moves at one public state and, after blue's move and red's pick, a mixture over the nodes of
the next state. Every alpha-vector of :class:`~adgt.bayes.bounds.BeliefBounds` is one node's
proved worst-case cost against each type, so the controller started at the node that attains
the upper end at the prior guarantees it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .backup import UpperBackup
from .public_game import PublicGame

__all__ = ["BlueController"]


@dataclass
class _Node:
    state: tuple[int, int, int]
    backup: UpperBackup


class BlueController:
    """Blue's finite controller (see the module notes)."""

    def __init__(self, pg: PublicGame) -> None:
        self.pg = pg
        self.nodes: list[_Node | None] = [None] * (1 + pg.num_types)

    @property
    def num_nodes(self) -> int:
        """Number of nodes, the fixed ones included."""
        return len(self.nodes)

    def add(self, state: tuple[int, int, int], backup: UpperBackup) -> int:
        """Add a backup node; returns its index."""
        self.nodes.append(_Node(state, backup))
        return len(self.nodes) - 1

    def _full(self, node: int) -> tuple:
        pg = self.pg
        if node == 0:
            return pg.capable, pg.model.ammo
        t = node - 1
        return pg.full[t], pg.model.red_types[t].ammo

    def stage(self, node: int, c: int, k: int, p: int
              ) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
        """Blue's global actions and probabilities at node ``node`` in public state (c, k, p)."""
        n = self.nodes[node]
        if n is None:
            sol, ammo = self._full(node)
            return sol.blue.at(max(ammo - c, 0), k, p)
        if n.state != (c, k, p):
            raise ValueError(f"controller node {node} belongs to state {n.state}, not "
                             f"{(c, k, p)}")
        keep = n.backup.x > 0
        return n.backup.acts[keep], n.backup.x[keep]

    def is_public(self) -> bool:
        """Whether every continuation is a single node: blue's node is then a function of the
        public history, and red's best reply to the controller is an MDP per type."""
        return all(n is None or all(nodes.size == 1 for nodes, _ in n.backup.cont.values())
                   for n in self.nodes)

    def red_best_reply(self) -> NDArray[np.float64]:
        """Type by type, red's exact best-reply value against every node from its state,
        shape (num_nodes, T) (0 where the type is not alive).

        Red is granted sight of blue's node (the outcome of blue's private continuation
        draws): exactly red's best reply when :meth:`is_public`, an upper bound of it
        otherwise. Nodes only continue with nodes made before them, so one pass in order
        solves the MDP; the full-information nodes take their exact values from
        :attr:`PublicGame.value_assumed`.
        """
        pg = self.pg
        T, gamma = pg.num_types, pg.model.discount
        V = np.zeros((self.num_nodes, T))
        c0, k0, p0 = pg.start
        V[: 1 + T] = pg.value_assumed[:, c0, k0, p0, :]
        for n in range(1 + T, self.num_nodes):
            node = self.nodes[n]
            c, k, p = node.state
            acts = node.backup.acts
            nxt = pg.game.act_next[acts]
            allowed = pg.allowed(c, k)
            for t in np.flatnonzero(pg.alive(c)):
                best = 0.0
                for r in np.flatnonzero(allowed[:, t]):
                    tot = 0.0
                    for i in np.flatnonzero(node.backup.x > 0):
                        q = int(nxt[i])
                        cont = 0.0
                        if not pg.is_terminal(q):
                            c2, k2, p2 = pg.successor(c, k, q, int(r))
                            ids, probs = node.backup.cont.get((int(i), int(r)),
                                                              (np.zeros(1, int), np.ones(1)))
                            cont = sum(pr * (pg.value_assumed[m, c2, k2, p2, t] if m <= T
                                             else V[m, t])
                                       for m, pr in zip(ids, probs, strict=True))
                        tot += node.backup.x[i] * (pg.game.act_cost[acts[i], k] + gamma * cont)
                    best = max(best, tot)
                V[n, t] = best
        return V

    def next(self, node: int, c: int, k: int, p: int, act: int, r: int
             ) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
        """The nodes (and probabilities) blue continues with after global action ``act`` and
        red's pick ``r`` at public state (c, k, p)."""
        n = self.nodes[node]
        if n is None:
            return np.array([node]), np.ones(1)
        i = int(np.flatnonzero(n.backup.acts == act)[0])
        return n.backup.cont.get((i, r), (np.zeros(1, dtype=np.int64), np.ones(1)))
