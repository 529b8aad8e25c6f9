"""Seeded acyclic typed models for the incomplete-information oracle (plain spec dicts).

:func:`random_typed_spec` draws a small layered DAG (4 to 7 nodes, the goal last, no waiting,
discount 1) with positive weights, some integers and some non-dyadic floats, and red types of
distinct ammo in 0..3 whose probabilities sum to 1 exactly (as rationals, not only in float
arithmetic), so that normalising the prior changes nothing. The public game tree is kept
small enough for the sequence-form oracle to solve each game well under a second.
"""

from __future__ import annotations

import itertools
from fractions import Fraction

import numpy as np
from bayes_oracle import game_size

__all__ = ["MAX_HISTORIES", "MIN_HISTORIES", "PRIORS", "family", "random_typed_spec", "with_prior"]

#: Priors whose float probabilities sum to exactly 1 as rationals (checked at import).
PRIORS = {2: ((0.5, 0.5), (0.25, 0.75), (0.4, 0.6), (0.35, 0.65), (0.875, 0.125)),
          3: ((0.5, 0.25, 0.25), (0.5, 0.3, 0.2), (0.2, 0.3, 0.5), (0.125, 0.625, 0.25))}
assert all(sum(map(Fraction, p)) == 1 for ps in PRIORS.values() for p in ps)

#: Integer and non-dyadic weights (the latter's rationals have huge denominators).
WEIGHTS = (1.0, 2.0, 3.0, 5.0, 8.0, 0.1, 0.3, 0.7, 1.1, 2.675, 1 / 3, 4 / 7)
#: Factors of an edge's base weight in the graphs other than its cheap one.
SWINGS = (1.0, 4.0, 10.0)
#: Smallest and largest public game tree of a drawn game (the largest take the oracle
#: about 0.2 s).
MIN_HISTORIES, MAX_HISTORIES = 15, 1500


def random_typed_spec(seed: int, robots: int = 1, graphs: int = 2, types: int = 2,
                      moves: str = "complete") -> dict:
    """A random acyclic model with red types, as the mapping a YAML file would give.

    Parameters
    ----------
    seed : int
        Seed of ``numpy.random.default_rng``; the same arguments give the same model.
    robots : {1, 2}
        Number of blue robots.
    graphs : {2, 3}
        Number of weight sets.
    types : {2, 3}
        Number of red types; their ammo levels are distinct, in 0..3.
    moves : {"complete", "chain"}
        Red's action graph: any switch, or only g0 -> g1 -> g2 (``chain``).

    Returns
    -------
    dict
        ``{name, goal, graphs, nodes, edges, red: {moves, types}, robots, start, discount}``.
    """
    if robots not in (1, 2) or graphs not in (2, 3) or types not in (2, 3) \
            or moves not in ("complete", "chain"):
        raise ValueError(f"random_typed_spec: unsupported arguments {robots, graphs, types, moves}")
    rng = np.random.default_rng([seed, robots, graphs, types, moves == "chain"])
    names = [f"g{k}" for k in range(graphs)]
    red_moves = "complete" if moves == "complete" else \
        {names[k]: [names[k + 1]] for k in range(graphs - 1)}
    while True:
        n = int(rng.integers(4, 8))  # nodes, goal included
        inner = list(range(1, n - 1))
        # two middle layers (one for 4 nodes): three or four steps, so that blue can learn
        # from a switch and still act on it
        cut = int(rng.integers(1, len(inner))) if len(inner) > 2 else 1
        layers = [[0], inner[:cut], inner[cut:]]
        layers = [layer for layer in layers if layer] + [[n - 1]]
        edges = []
        for li, layer in enumerate(layers[:-1]):
            nxt = layers[li + 1]
            for u in layer:
                targets = [int(w) for w in rng.choice(nxt, size=int(rng.integers(1, min(
                    len(nxt), 3) + 1)), replace=False)]
                if li + 2 < len(layers) and rng.random() < 0.3:
                    targets.append(n - 1)  # a shortcut to the goal
                for w in sorted(set(targets)):
                    # cheap in one graph, dearer in the others: switching the graph matters
                    base, good = float(rng.choice(WEIGHTS)), int(rng.integers(graphs))
                    edges.append({"from": u, "to": w, "weights": [
                        base * (1.0 if k == good else float(rng.choice(SWINGS)))
                        for k in range(graphs)]})
        # low ammo levels more often: one or two switches are often all red can use
        ammo = sorted(int(a) for a in rng.choice(4, size=types, replace=False,
                                                 p=(0.35, 0.35, 0.2, 0.1)))
        prior = PRIORS[types][int(rng.integers(len(PRIORS[types])))]
        start = [0] * robots
        if robots == 2 and rng.random() < 0.5:
            start[1] = int(rng.choice(layers[1]))
        spec = {
            "name": f"typed-{seed}-{robots}r-{graphs}g-{types}t-{moves}",
            "goal": n - 1,
            "graphs": names,
            "nodes": list(range(n)),
            "edges": edges,
            "red": {"moves": red_moves,
                    "types": [{"name": f"ammo{a}", "probability": p, "ammo": a}
                              for a, p in zip(ammo, prior, strict=True)]},
            "robots": robots,
            "start": {"positions": start, "graph": names[int(rng.integers(graphs))]},
            "discount": 1,
        }
        if MIN_HISTORIES <= game_size(spec) <= MAX_HISTORIES:
            return spec


def with_prior(spec: dict, probabilities, ammo=None) -> dict:
    """A copy of a typed spec with other type probabilities (and optionally other ammo)."""
    types = spec["red"]["types"]
    ammo = [t["ammo"] for t in types] if ammo is None else ammo
    new = [{**t, "probability": p, "ammo": a}
           for t, p, a in zip(types, probabilities, ammo, strict=True)]
    return {**spec, "red": {**spec["red"], "types": new}}


def family() -> list[dict]:
    """The seeded family the tests use: every (robots, graphs, types, moves), two seeds."""
    return [random_typed_spec(seed, r, g, t, m)
            for r, g, t, m in itertools.product((1, 2), (2, 3), (2, 3), ("complete", "chain"))
            for seed in range(2)]
