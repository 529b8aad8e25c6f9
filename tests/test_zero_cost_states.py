"""States where blue can keep every cost at 0 start at the proved upper bound 0."""

from __future__ import annotations

import sys
import warnings
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest

import adgt
from adgt.generators import random_model
from adgt.shapley import _zero_cost_states
from adgt.state_space import JointStateGraph

sys.path.insert(0, str(Path(__file__).resolve().parent))
from oracle import solve_exact  # noqa: E402

MODELS = Path(__file__).resolve().parents[1] / "models"
GAMMA_12 = 1 - 1e-12


def _model(spec: dict) -> adgt.Model:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", adgt.ModelWarning)
        return adgt.Model.from_dict(spec)


def _solve(model: adgt.Model, **kw) -> adgt.SolveResult:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", adgt.ModelWarning)
        return adgt.solve(model, **kw)


def free_on_one_graph(ammo: int = 1, discount: float = GAMMA_12) -> adgt.Model:
    """Waiting at node 1 is free on g1 only; red can switch to g2 while it has ammo."""
    return _model({
        "name": "free-on-g1", "goal": 3, "graphs": ["g1", "g2"],
        "edges": [{"from": 1, "to": 2, "weights": [1, 4]},
                  {"from": 2, "to": 3, "weights": [4, 1]},
                  {"from": 1, "to": 1, "weights": [0, 5]},
                  {"from": 2, "to": 2, "weights": [3, 3]}], "wait_cost": 1,
        "red": {"ammo": ammo, "moves": "complete"}, "robots": 1,
        "start": {"positions": [1], "graph": "g1"}, "discount": discount})


@pytest.mark.parametrize("seed", [0, 3])
def test_free_waiting_closes_at_once_with_value_zero(seed):
    # gamma = 1 - 1e-12 and wait_cost 0: blue waits forever; value iteration would need
    # hundreds of sweeps (or strategy iteration) to bring U down to 0
    model = random_model(5, seed=seed, robots=1, ammo=1).with_(wait_cost=0, discount=GAMMA_12)
    sol = _solve(model)
    assert sol.converged and sol.stage_stats["verified"]
    assert sol.interval() == (0.0, 0.0)
    assert sol.num_iter == 0
    assert np.all(sol.v_upper == 0.0)


def test_free_states_are_the_greatest_closed_set():
    model = free_on_one_graph()
    game = JointStateGraph.from_model(model)
    Z, act = _zero_cost_states(game)
    g1, g2 = model.graphs.index("g1"), model.graphs.index("g2")
    node1 = int(np.flatnonzero([tuple(p) == (model.nodes.index(1),)
                                for p in game.positions])[0])
    # ammo 0 on g1: red cannot switch, so free waiting at node 1 is safe forever
    assert Z[0, g1, node1] and game.act_next[act[0, g1, node1]] == node1
    # with ammo red switches to g2, where waiting costs 5: not free
    assert not Z[1, g1, node1] and not Z[:, g2].any()
    assert act[~Z].tolist() == [-1] * int((~Z).sum())


def test_no_zero_costs_no_free_states():
    game = JointStateGraph.from_model(adgt.load_model(MODELS / "two-branches.yaml"))
    Z, act = _zero_cost_states(game)
    assert not Z.any() and np.all(act == -1)


@pytest.mark.parametrize("ammo", [0, 1])
def test_partly_free_game_contains_the_exact_value(ammo):
    model = free_on_one_graph(ammo, discount=0.9)  # (the oracle's iteration needs gamma < 1)
    sol = _solve(model)
    exact = solve_exact(model)
    lo, up = sol.interval()
    elo, eup = exact.interval()
    assert Fraction(lo) <= eup and elo <= Fraction(up)
    assert sol.converged and sol.stage_stats["verified"]
    assert (lo == 0.0) == (ammo == 0)
