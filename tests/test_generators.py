"""The paper's modified Erdos-Renyi generator: every rule of Sec. V-B, seeding, CLI."""

from __future__ import annotations

import itertools
from collections import Counter

import networkx as nx
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from adgt import load_model
from adgt.cli import main
from adgt.errors import ModelError, OptionError
from adgt.generators import random_model, random_spec
from conftest import examples

PAPER = (2, 4, 8)


def _original_graph(num_nodes: int, seed: int, p: float = 0.5) -> nx.DiGraph:
    """Redraw the edge matrix the way the module docstring documents it."""
    rng = np.random.default_rng(seed)
    while True:
        adj = rng.random((num_nodes, num_nodes)) < p
        np.fill_diagonal(adj, False)
        if adj.any():
            break
    G = nx.DiGraph()
    G.add_nodes_from(range(num_nodes))
    G.add_edges_from(zip(*np.nonzero(adj), strict=True))
    return G


def _expected_pair(G: nx.DiGraph) -> tuple[int, int, int]:
    """Independent reimplementation of the start/goal rule: longest hop distance, first pair
    in row-major order."""
    best = (-1, None, None)
    lengths = dict(nx.all_pairs_shortest_path_length(G))
    for s in sorted(G):
        for g in sorted(G):
            d = lengths[s].get(g)
            if d is not None and d > best[0]:
                best = (d, s, g)
    return best


def _hops(model) -> int:
    G = nx.DiGraph()
    G.add_edges_from((int(u), int(v)) for u, v in model.edges if u != v)
    return nx.shortest_path_length(G, 0, model.goal)


@given(num_nodes=st.integers(2, 9), seed=st.integers(0, 2**32 - 1))
@settings(max_examples=examples(60), deadline=None)
def test_every_rule_of_the_paper(num_nodes, seed):
    m = random_model(num_nodes, seed=seed)
    N = m.num_nodes
    # labels 1..N, start 1, goal N, on graph g1 with the paper's defaults
    assert sorted(m.nodes) == list(range(1, N + 1))
    assert m.nodes[m.goal] == N and m.nodes[m.start_positions[0]] == 1
    assert m.graphs == ("g1", "g2", "g3") and m.start_graph == 0
    assert m.ammo == 6 and m.robots == 1 and m.red_moves == ((0, 1, 2),) * 3
    # pruning: N <= N_max, as many nodes as reach the goal in the original draw
    G = _original_graph(num_nodes, seed)
    d, s, g = _expected_pair(G)
    assert N == len(nx.ancestors(G, g)) + 1 <= num_nodes
    # start/goal: the longest unweighted distance survives pruning
    assert _hops(m) == d
    for (u, v), w in zip(m.edges.tolist(), m.weights.tolist(), strict=True):
        if u == v == m.goal:
            assert w == [0, 0, 0]
        elif u == v:
            assert w == [1, 1, 1]  # every non-goal self-loop weighs 1
        else:
            assert u != m.goal  # the goal is absorbing
            assert sorted(w) == list(PAPER)  # a permutation of {2, 4, 8}
    loops = {u for u, v in m.edges.tolist() if u == v}
    assert loops == set(range(N))
    # the non-loop edges are exactly the original ones among kept nodes, minus the goal's
    kept = nx.ancestors(G, g) | {g}
    assert sum(1 for u, v in m.edges.tolist() if u != v) == sum(
        1 for u, v in G.edges if u in kept and v in kept and u != g)


def test_same_seed_same_instance_and_generator_seed():
    a = random_spec(7, seed=11)
    assert a == random_spec(7, seed=11)
    assert a == random_spec(7, seed=np.random.default_rng(11), name="random-n7-seed11")
    assert a != random_spec(7, seed=12)
    # a shared Generator advances: two draws from it differ
    rng = np.random.default_rng(5)
    assert random_spec(6, seed=rng)["edges"] != random_spec(6, seed=rng)["edges"]


def test_pinned_instance_is_stable_across_platforms_and_versions():
    """Golden values: changing them breaks every recorded study, so this must never drift."""
    m = random_model(8, seed=3)
    assert m.num_nodes == 8
    first = [(e["from"], e["to"], e["weights"]) for e in m.to_dict()["edges"][:6]]
    assert first == [(1, 3, [4, 8, 2]), (1, 5, [2, 8, 4]), (2, 1, [2, 8, 4]),
                     (2, 5, [4, 8, 2]), (2, 6, [2, 4, 8]), (2, 7, [4, 8, 2])]
    assert len(m.to_dict()["edges"]) == 26


def test_weight_permutations_are_uniform():
    counts: Counter = Counter()
    for seed in range(40):
        for e in random_spec(8, seed=seed)["edges"]:
            counts[tuple(e["weights"])] += 1
    assert set(counts) == set(itertools.permutations(PAPER))
    total = sum(counts.values())
    chi2 = sum((c - total / 6) ** 2 / (total / 6) for c in counts.values())
    assert chi2 < 20.5  # 5 degrees of freedom, p ~ 0.001


def test_edge_probability_and_parameters():
    full = random_model(5, seed=0, edge_probability=1.0)
    # complete digraph: nothing pruned, every pair an edge except those leaving the goal
    assert full.num_nodes == 5
    assert sum(1 for u, v in full.edges.tolist() if u != v) == 5 * 4 - 4
    m = random_model(6, seed=2, weights=(1, 3, 5, 7), num_graphs=2, ammo=2, robots=3,
                     discount=0.99)
    assert m.num_graphs == 2 and m.ammo == 2 and m.robots == 3 and m.discount == 0.99
    assert m.start_positions == (0, 0, 0)
    for (u, v), w in zip(m.edges.tolist(), m.weights.tolist(), strict=True):
        if u != v:
            assert len(set(w)) == 2 and set(w) <= {1, 3, 5, 7}
    # sparse graphs prune more
    sizes = [random_model(8, seed=s, edge_probability=0.15).num_nodes for s in range(30)]
    assert min(sizes) < 8


@pytest.mark.parametrize(("kwargs", "field"), [
    ({"num_nodes": 1}, "num_nodes"),
    ({"num_nodes": 4.5}, "num_nodes"),
    ({"num_nodes": 5, "edge_probability": 0.0}, "edge_probability"),
    ({"num_nodes": 5, "edge_probability": 1.5}, "edge_probability"),
    ({"num_nodes": 5, "weights": ()}, "weights"),
    ({"num_nodes": 5, "weights": (2, -1, 3)}, "weights"),
    ({"num_nodes": 5, "num_graphs": 4}, "num_graphs"),
    ({"num_nodes": 5, "num_graphs": 0}, "num_graphs"),
])
def test_bad_parameters_name_the_field(kwargs, field):
    n = kwargs.pop("num_nodes")
    with pytest.raises(OptionError, match=rf"^{field}: "):
        random_model(n, **kwargs)


def test_bad_model_settings_are_model_errors():
    with pytest.raises(ModelError, match="red.ammo"):
        random_model(5, seed=0, ammo=-1)


def test_cli_random_writes_a_valid_model(tmp_path, capsys):
    out = tmp_path / "r.yaml"
    assert main(["random", "--nodes", "8", "--seed", "3", "--out", str(out)]) == 0
    assert load_model(out).to_dict() == random_model(8, seed=3).to_dict()
    assert main(["random", "--nodes", "6", "--seed", "1", "--robots", "2", "--ammo", "2"]) == 0
    text = capsys.readouterr().out
    (tmp_path / "s.yaml").write_text(text)
    m = load_model(tmp_path / "s.yaml")
    assert m.robots == 2 and m.ammo == 2
    assert m.to_dict() == random_model(6, seed=1, robots=2, ammo=2).to_dict()
    assert main(["random", "--nodes", "1"]) == 2
    assert "num_nodes" in capsys.readouterr().err


# ---------------------------------------------------------------------- road grid
def test_grid_structure_and_classes():
    from adgt.generators import grid_model, grid_spec

    spec = grid_spec(3, 4, seed=7, num_graphs=3)
    assert spec == grid_spec(3, 4, seed=7, num_graphs=3)  # a function of the seed
    m = grid_model(3, 4, seed=7)
    assert m.num_nodes == 12 and m.nodes[m.goal] == 12 and m.nodes[m.start_positions[0]] == 1
    G = nx.grid_2d_graph(3, 4)
    label = {(r, c): r * 4 + c + 1 for r, c in G.nodes}
    W = m.W
    classes = set()
    for a, b in G.edges:
        for u, v in ((label[a], label[b]), (label[b], label[a])):
            i, j = m.node_index(u), m.node_index(v)
            if u == 12:
                assert np.isinf(W[:, i, j]).all()  # off the goal: not written
                continue
            w = tuple(W[:, i, j])
            # the cyclic shifts of (2, 4, 8): each graph makes one class cheap
            assert w in {(2, 4, 8), (4, 8, 2), (8, 2, 4)}
            classes.add(w)
    assert len(classes) == 3
    assert len(m.edges) == 2 * G.number_of_edges() - 2 + 12  # minus the goal's, plus loops


def test_grid_without_ammo_is_a_shortest_path():
    from adgt.generators import grid_model

    m = grid_model(3, 3, seed=2, num_graphs=2, ammo=0, discount=1.0)
    G = nx.DiGraph()
    for (i, j), w in zip(m.edges.tolist(), m.weights[:, 0].tolist(), strict=True):
        G.add_edge(i, j, weight=w)
    ref = nx.shortest_path_length(G, m.start_positions[0], m.goal, weight="weight")
    assert adgt_value(m) == pytest.approx(ref, rel=1e-9)


def adgt_value(m) -> float:
    import adgt

    return adgt.solve(m, tol=1e-10).value()


def test_grid_cli(tmp_path, capsys):
    out = tmp_path / "g.yaml"
    assert main(["random", "--kind", "grid", "--rows", "2", "--cols", "3", "--seed", "1",
                 "--graphs", "2", "--out", str(out)]) == 0
    m = load_model(out)
    assert m.num_nodes == 6 and m.graphs == ("g1", "g2") and m.ammo == 2
    assert main(["random", "--kind", "grid", "--rows", "2"]) == 2
    assert "--cols: required with --kind grid" in capsys.readouterr().err
    assert main(["random"]) == 2
    assert "--nodes: required with --kind er" in capsys.readouterr().err
    with pytest.raises(OptionError, match="rows, cols: the grid needs at least 2 nodes"):
        from adgt.generators import grid_spec

        grid_spec(1, 1)


def test_verbatim_cli_loads_the_same_model(tmp_path):
    a, b = tmp_path / "a.yaml", tmp_path / "b.yaml"
    assert main(["random", "--nodes", "7", "--seed", "3", "--out", str(a)]) == 0
    assert main(["random", "--nodes", "7", "--seed", "3", "--verbatim", "--out", str(b)]) == 0
    ma, mb = load_model(a), load_model(b)
    assert ma.nodes == mb.nodes
    np.testing.assert_array_equal(ma.W, mb.W)
