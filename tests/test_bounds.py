"""The security bounds against the paper's formulas, and the one red security bound."""

from __future__ import annotations

import math

import networkx as nx
import numpy as np
import pytest

import adgt
from adgt.bounds import (
    discount_condition,
    lower_bound,
    red_security_exponent,
    red_security_scores,
)
from adgt.policy import red_security_policy
from adgt.state_space import JointStateGraph
from conftest import tiny_random_model

TOL = 1e-12

# Four nodes; node 3 reaches the goal 4 but cannot be reached from the start 1, so the game has
# P = 3 joint positions (1, 2, 4) on a graph of N = 4 nodes.
FOUR = {
    "name": "four", "goal": 4, "graphs": ["a", "b"], "wait_cost": 2, "discount": 0.7,
    "edges": [{"from": 1, "to": 2, "weights": [4, 7]}, {"from": 1, "to": 4, "weights": [8, 9]},
              {"from": 2, "to": 4, "weights": [3, 2]}, {"from": 3, "to": 4, "weights": [4, 8]}],
    "red": {"ammo": 1}, "start": {"positions": [1], "graph": "a"},
}


@pytest.fixture(scope="module")
def four() -> JointStateGraph:
    return JointStateGraph.from_model(adgt.Model.from_dict(FOUR))


def paper_scores(game: JointStateGraph) -> np.ndarray:
    """eq. redSecurityStratAction for one robot, written out with networkx: for graphs k, k+
    and node p, min over the out-neighbours j of p of W^k_pj + gamma^(N-1) d_{G^k+}(j, N)."""
    model = game.model
    N, K, gamma = model.num_nodes, model.num_graphs, model.discount
    W = model.W
    dist = []
    for k in range(K):
        G = nx.DiGraph()
        G.add_weighted_edges_from((i, j, W[k, i, j]) for i in range(N) for j in range(N)
                                  if i != j and np.isfinite(W[k, i, j]))
        d = nx.single_source_dijkstra_path_length(G.reverse(), model.goal)
        dist.append([d.get(i, math.inf) for i in range(N)])
    out = np.empty((K, K, game.num_positions))
    for p, (node,) in enumerate(game.positions.tolist()):
        for k in range(K):
            for kp in range(K):
                out[k, kp, p] = min(W[k, node, j] + gamma ** (N - 1) * dist[kp][j]
                                    for j in range(N) if np.isfinite(W[k, node, j]))
    return out


def test_red_security_exponent_counts_every_node_of_the_graph(four):
    # the exponent is N - 1 = 3 (the graph's nodes), not P - 1 = 2 (the joint positions), for
    # policy.red_security_policy and bounds.lower_bound alike
    assert four.num_positions == 3
    assert red_security_exponent(four) == 3


def test_red_security_scores_by_hand(four):
    # d_a(1) = min(4 + 3, 8) = 7, d_a(2) = 3; d_b(1) = min(7 + 2, 9) = 9, d_b(2) = 2
    f = 0.7**3
    p1 = four.start
    scores = red_security_scores(four)
    # on graph a at node 1: wait (2), go to 2 (4) or to the goal (8)
    assert scores[0, 0, p1] == pytest.approx(min(2 + f * 7, 4 + f * 3, 8), abs=TOL)
    assert scores[0, 1, p1] == pytest.approx(min(2 + f * 9, 4 + f * 2, 8), abs=TOL)
    assert lower_bound(four)[1, 0, p1] == pytest.approx(4 + f * 2, abs=TOL)  # switch to b
    assert lower_bound(four)[0, 0, p1] == pytest.approx(2 + f * 7, abs=TOL)  # no ammo: stay


@pytest.mark.parametrize("seed", range(4))
def test_red_security_scores_are_the_papers_formula(four, seed):
    np.testing.assert_allclose(red_security_scores(four), paper_scores(four), rtol=TOL)
    game = JointStateGraph.from_model(tiny_random_model(5, seed, K=3, discount=0.95))
    np.testing.assert_allclose(red_security_scores(game), paper_scores(game), rtol=TOL)


def test_red_security_policy_plays_the_bound(four):
    # with gamma^(P-1) the policy would stay on a at node 1 (5.43 > 4.98); with the
    # paper's gamma^(N-1) switching to b is worth more (4.686 > 4.401)
    red = red_security_policy(four)
    assert red.strategy(([1], "a", 1)) == [{"graph": "b", "probability": 1.0}]


@pytest.mark.parametrize(("robots", "reduce"), [(1, True), (2, True), (2, False), (3, True)])
def test_policy_picks_a_maximiser_of_the_bound(robots, reduce):
    model = tiny_random_model(5, robots, K=3, ammo=2, robots=robots, discount=0.9)
    game = JointStateGraph.from_model(model, reduce=reduce)
    expected = math.comb(5 + robots - 1, robots) if reduce else 5**robots
    assert red_security_exponent(game) == expected - 1
    scores, bound = red_security_scores(game), lower_bound(game)
    red = red_security_policy(game)
    for a in range(game.num_ammo):
        for k in range(game.num_graphs):
            picked = red.prob[a, k].argmax(axis=1)  # (P,), deterministic
            got = scores[k, picked, np.arange(game.num_positions)]
            got[game.terminal] = 0.0
            np.testing.assert_allclose(got, bound[a, k], rtol=1e-9, atol=1e-12)


def test_discount_condition_lives_in_bounds(two_branches):
    m = two_branches.with_(discount=0.5)
    holds, threshold = discount_condition(m)
    assert not hasattr(m, "discount_condition") and not hasattr(m, "check_discount")
    assert not holds and threshold == pytest.approx(1 - 1 / 12)


def _superlu_policy_values(nxt, c, gamma, goal):
    """The policy system solved by SuperLU (the reference of the substitution's bits)."""
    import scipy.sparse as sp
    import scipy.sparse.linalg as spla

    n = nxt.size
    rows = np.arange(n)
    keep = rows != goal
    A = sp.csc_matrix((np.r_[np.ones(n), np.full(n - 1, -gamma)],
                       (np.r_[rows, rows[keep]], np.r_[rows, nxt[keep]])), shape=(n, n))
    return spla.spsolve(A, c)


def _successors(shape, n, rng):
    if shape == "chain":
        return np.minimum(np.arange(n) + 1, n - 1)
    if shape == "tree":
        return np.array([int(rng.integers(i)) if i else 0 for i in range(n)])
    if shape == "star":
        return np.zeros(n, dtype=np.int64)
    if shape == "near-chain":
        return np.maximum(np.arange(n) - 1 - rng.integers(0, 3, n), 0)
    return rng.integers(0, n, n)  # anything: cycles, nodes entering waiting ones


@pytest.mark.parametrize("shape", ["chain", "tree", "star", "near-chain", "any"])
def test_policy_values_are_superlus_bits(shape):
    from adgt.bounds import _policy_values

    rng = np.random.default_rng(["chain", "tree", "star", "near-chain", "any"].index(shape))
    for trial in range(150):
        n = int(rng.integers(2, 200))
        nxt = _successors(shape, n, rng)
        goal = n - 1 if shape == "chain" else 0
        perm = rng.permutation(n)  # relabel: the elimination order is not the labels'
        inv = np.empty(n, dtype=np.int64)
        inv[perm] = np.arange(n)
        nxt, goal = inv[nxt[perm]], int(inv[goal])
        nxt[goal] = goal
        if trial % 3 == 0:  # some nodes wait (a node entering one goes to SuperLU)
            waits = np.flatnonzero(rng.random(n) < 0.1)
            nxt[waits] = waits
        gamma = float(rng.choice([1 - 1e-9, 0.999, 0.9, 0.5, 0.3, rng.random()]))
        c = rng.choice([1.0, 2.0, 4.0, 8.0, 0.1, 3.3], n) * rng.choice([1.0, 1e-9, 1e9])
        c[goal] = 0.0
        got = _policy_values(nxt, c, gamma, goal)
        assert np.array_equal(got, _superlu_policy_values(nxt, c, gamma, goal)), trial


def test_small_discounted_distances_need_no_scipy():
    import subprocess
    import sys
    from pathlib import Path

    code = ("import sys, adgt\nfrom adgt.bounds import discounted_distances\n"
            "m = adgt.load_model('models/two-branches.yaml')\n"
            "assert m.discount < 1\n"
            "print([list(discounted_distances(m, k)) for k in range(m.num_graphs)])\n"
            "assert 'scipy' not in sys.modules\n")
    root = Path(__file__).resolve().parents[1]
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          cwd=root, timeout=120)
    assert proc.returncode == 0, proc.stderr


def test_discounted_distances_are_superlus_on_the_models(monkeypatch):
    import warnings
    from pathlib import Path

    from adgt import bounds
    from adgt.generators import random_model

    files = sorted((Path(__file__).resolve().parents[1] / "models").glob("*.yaml"))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        models = [adgt.load_model(f) for f in files if not f.name.endswith(".study.yaml")]
    assert len(models) >= 5
    models += [random_model(n, seed=s, discount=g) for n in (6, 12) for s in range(3)
               for g in ("auto", 0.9, 0.5)]
    got = [[bounds.discounted_distances(m, k) for k in range(m.num_graphs)] for m in models]
    monkeypatch.setattr(bounds, "_policy_values", _superlu_policy_values)
    for m, ds in zip(models, got, strict=True):
        for k, d in enumerate(ds):
            assert np.array_equal(d, bounds.discounted_distances(m, k)), (m.name, k)


def test_bounds_in_chunks_of_actions_are_the_whole_arrays_bits(monkeypatch):
    """The security bounds' minima over actions, chunk by chunk, give the same bits as one
    pass over all the actions (elementwise sums and per-position minima)."""
    import numpy as np

    from adgt import bounds
    from adgt.generators import random_model
    from adgt.state_space import JointStateGraph

    game = JointStateGraph.from_model(random_model(6, seed=2, robots=2, ammo=2))
    whole = {}
    for chunk in (1 << 40, 7, 1):
        monkeypatch.setattr(bounds, "_CHUNK", chunk)
        got = (bounds.upper_bound(game), bounds.red_security_scores(game))
        whole.setdefault("ref", got)
        for a, b in zip(got, whole["ref"], strict=True):
            assert np.array_equal(a, b)
