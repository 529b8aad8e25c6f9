"""Sampled play of the typed game, with blue's belief over red's types at every step.

Chance draws red's type from the prior (or it is given). At every step blue plays its
controller (:class:`~adgt.bayes.controller.BlueController`) from the node that attains the
upper end; red of the drawn type plays its equilibrium stage strategy at the public state and
the current belief (the lower backup's split, :func:`~adgt.bayes.backup.lower_backup`; once
the belief is sure of one type, that type's full-information equilibrium). Blue's belief then
follows Bayes' rule from red's type-dependent strategy:
:math:`b'(\\theta) \\propto b(\\theta)\\, y_\\theta(r)`. A switch, or no switch, is what moves it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..errors import OptionError
from .backup import lower_backup
from .result import BayesResult

__all__ = ["TypedTrajectory", "simulate_typed"]


@dataclass(frozen=True, eq=False)
class TypedTrajectory:
    """One sampled play of the typed game; row t is the state at time t.

    Attributes
    ----------
    red_type : str
        The type chance drew (blue never sees it).
    positions, graphs : list
        Joint position labels and graph names at each time.
    switches : list of int
        How many times red has switched so far (what blue sees of red's ammo).
    beliefs : list of dict
        Blue's belief over the types at each time.
    cost : list of float
        Cumulative undiscounted cost before each time.
    reached_goal : bool
    """

    red_type: str
    positions: list[tuple]
    graphs: list[str]
    switches: list[int]
    beliefs: list[dict]
    cost: list[float]
    reached_goal: bool

    def to_dict(self) -> dict:
        """JSON-safe form."""
        return {"red_type": self.red_type, "reached_goal": self.reached_goal,
                "steps": [{"t": t, "positions": list(p), "graph": g, "switches": c,
                           "belief": b, "cost": x}
                          for t, (p, g, c, b, x) in enumerate(zip(
                              self.positions, self.graphs, self.switches, self.beliefs,
                              self.cost, strict=False))]}

    def table(self) -> str:
        """The play as an aligned text table, one row per step."""
        names = list(self.beliefs[0])
        head = ["t", "positions", "graph", "switches", *[f"b({n})" for n in names], "cost"]
        rows = [[str(t), " ".join(map(str, p)), g, str(c), *[f"{b[n]:.4f}" for n in names],
                 f"{x:.6g}"]
                for t, (p, g, c, b, x) in enumerate(zip(self.positions, self.graphs,
                                                        self.switches, self.beliefs,
                                                        self.cost, strict=False))]
        w = [max(len(r[i]) for r in [head, *rows]) for i in range(len(head))]
        lines = ["  ".join(h.rjust(n) for h, n in zip(r, w, strict=False)) for r in [head, *rows]]
        return f"red's type: {self.red_type} (hidden from blue)\n" + "\n".join(lines)


def _red_stage(res: BayesResult, c: int, k: int, p: int, b: NDArray[np.float64]
               ) -> NDArray[np.float64]:
    """Red's stage strategy y[r, t] at a public state and belief."""
    pg = res.public
    T, K = pg.num_types, pg.num_graphs
    if np.count_nonzero(b) == 1:
        t = int(np.flatnonzero(b)[0])
        y = np.zeros((K, T))
        y[:, t] = pg.full[t].red.at(pg.model.red_types[t].ammo - c, k, p)
        return y
    lo = lower_backup(res.bounds, c, k, p, b, "simplex")
    if lo is None:  # pragma: no cover - the LP is always feasible
        raise OptionError("simulate: red's stage strategy could not be computed")
    return lo.y


def simulate_typed(res: BayesResult, *, seed: int | np.random.Generator | None = None,
                   red_type: str | None = None, max_steps: int = 10_000) -> TypedTrajectory:
    """Sample one play of the typed game (see the module notes)."""
    rng = np.random.default_rng(seed)
    pg, ctl = res.public, res.controller
    names = [t.name for t in res.model.red_types]
    prior = res.prior / res.prior.sum()
    if red_type is None:
        theta = int(rng.choice(len(names), p=prior))
    elif red_type in names:
        theta = names.index(red_type)
    else:
        raise OptionError(f"red type: unknown {red_type!r} (types: {', '.join(names)})")
    (c, k, p), b = pg.start, prior.copy()
    node = res.blue_node()
    game = pg.game
    out = {"positions": [], "graphs": [], "switches": [], "beliefs": [], "cost": []}
    cost, t = 0.0, 0
    while True:
        pos, graph, _ = game.state_labels(0, k, p)
        out["positions"].append(pos)
        out["graphs"].append(graph)
        out["switches"].append(c)
        out["beliefs"].append({n: float(x) for n, x in zip(names, b, strict=False)})
        out["cost"].append(cost)
        if pg.is_terminal(p) or t >= max_steps:
            break
        acts, probs = ctl.stage(node, c, k, p)
        act = int(acts[rng.choice(acts.size, p=probs / probs.sum())])
        y = _red_stage(res, c, k, p, b)
        col = np.maximum(y[:, theta], 0.0)
        r = int(rng.choice(col.size, p=col / col.sum()))
        cost += float(game.act_cost[act, k])
        nodes, nprobs = ctl.next(node, c, k, p, act, r)
        node = int(nodes[rng.choice(nodes.size, p=nprobs / nprobs.sum())])
        post = b * y[r]
        b = post / post.sum() if post.sum() > 0 else b
        c, k, p = pg.successor(c, k, int(game.act_next[act]), r)
        t += 1
    return TypedTrajectory(red_type=names[theta], reached_goal=pg.is_terminal(p), **out)
