"""Edges leaving the goal are dominated and dropped; unreachable nodes are pruned on request.

Truth: the same model written without those edges / nodes, and an independent value iteration
(tests/test_independent.py) in which robots at the goal really may leave it.
"""

from __future__ import annotations

import numpy as np
import pytest
from test_independent import reference_value

import adgt
from adgt.generators import random_spec


def _solve(model: adgt.Model) -> adgt.SolveResult:
    return adgt.solve(model, tol=1e-10)


def _same_solution(a: adgt.SolveResult, b: adgt.SolveResult) -> None:
    assert np.array_equal(a.game.positions, b.game.positions)
    assert np.array_equal(a.game.act_next, b.game.act_next)
    np.testing.assert_array_equal(a.v_lower, b.v_lower)
    np.testing.assert_array_equal(a.v_upper, b.v_upper)
    np.testing.assert_array_equal(a.red_prob, b.red_prob)
    np.testing.assert_array_equal(a.blue_act, b.blue_act)
    np.testing.assert_array_equal(a.blue_prob, b.blue_prob)


@pytest.mark.parametrize(("seed", "robots"), [(0, 1), (3, 1), (5, 2), (8, 2), (11, 3)])
def test_verbatim_paper_generator_solves_the_same(seed, robots):
    """The paper's generator written out verbatim (goal out-edges and unreachable nodes)."""
    n = 7 if robots < 3 else 5
    kw = dict(seed=seed, ammo=1, robots=robots, discount=1.0)
    plain = adgt.Model.from_dict(random_spec(n, **kw))
    raw = random_spec(n, verbatim=True, **kw)
    verbatim = adgt.Model.from_dict(raw)
    goal_out = [i for i, e in enumerate(raw["edges"]) if e["from"] == raw["goal"]
                and e["to"] != raw["goal"]]
    assert verbatim.dropped_goal_edges == tuple(goal_out)
    assert plain.dropped_goal_edges == () and plain.pruned_nodes == ()
    assert verbatim.nodes == plain.nodes and verbatim.goal == plain.goal
    np.testing.assert_array_equal(verbatim.W, plain.W)
    _same_solution(_solve(verbatim), _solve(plain))


def test_some_generated_instance_has_goal_edges_and_pruned_nodes():
    found_edges = found_pruned = False
    for seed in range(20):
        m = adgt.Model.from_dict(random_spec(7, seed=seed, verbatim=True))
        found_edges |= bool(m.dropped_goal_edges)
        found_pruned |= bool(m.pruned_nodes)
    assert found_edges and found_pruned


def _hand(goal_edges: bool, robots: int, positions: list, discount: float) -> dict:
    edges = [{"from": 1, "to": 2, "weights": [2, 6]}, {"from": 1, "to": 3, "weights": [5, 3]},
             {"from": 2, "to": 4, "weights": [4, 1]}, {"from": 3, "to": 4, "weights": [2, 5]},
             {"from": 2, "to": 3, "weights": [1, 1]}]
    if goal_edges:
        edges[2:2] = [{"from": 4, "to": 1, "weights": [1, 1]},
                      {"from": 4, "to": 3, "weights": [1, 2]}]
    return {"name": "h", "goal": 4, "graphs": ["a", "b"], "edges": edges, "wait_cost": 1,
            "red": {"ammo": 1}, "robots": robots, "start": {"positions": positions},
            "discount": discount}


@pytest.mark.parametrize(("robots", "positions"), [(1, [1]), (2, [1, 4]), (3, [4, 1, 4]),
                                                   (3, [1, 2, 3])])
def test_same_values_and_strategies_several_robots_gamma_1(robots, positions):
    with_edges = adgt.Model.from_dict(_hand(True, robots, positions, 1.0))
    without = adgt.Model.from_dict(_hand(False, robots, positions, 1.0))
    assert with_edges.dropped_goal_edges == (2, 3)
    assert "dropped 2 edge(s) leaving the goal 4" in with_edges.load_notes()[0]
    _same_solution(_solve(with_edges), _solve(without))


@pytest.mark.slow
@pytest.mark.filterwarnings("ignore::adgt.ModelWarning")
@pytest.mark.parametrize(("robots", "positions"), [(2, [1, 4]), (2, [2, 3])])
def test_leaving_the_goal_really_is_dominated(robots, positions):
    """Independent value iteration where robots at the goal may use the goal's out-edges."""
    spec = _hand(True, robots, positions, 0.8)
    model = adgt.Model.from_dict(spec)
    W = np.full((2, 4, 4), np.inf)  # nodes 1..4 are indices 0..3 in the order of the edges
    for e in spec["edges"]:
        i, j = model.node_index(e["from"]), model.node_index(e["to"])
        W[:, i, j] = e["weights"]
    for i in range(4):
        W[:, i, i] = 0.0 if i == model.goal else 1.0
    ref = reference_value(model, iters=200, W=W)
    assert _solve(model).value() == pytest.approx(ref, rel=1e-9)


def test_prune_unreachable():
    spec = _hand(False, 1, [1], 1.0)
    spec["edges"] += [{"from": 1, "to": 7, "weights": [1, 1]},
                      {"from": 7, "to": 8, "weights": [1, 1]}]
    with pytest.raises(adgt.ModelError, match=r"node\(s\) 7, 8 cannot reach the goal 4 "
                                              r"\(set prune_unreachable: true"):
        adgt.Model.from_dict(spec)
    pruned = adgt.Model.from_dict({**spec, "prune_unreachable": True})
    assert pruned.pruned_nodes == (7, 8)
    assert "pruned 2 node(s) that cannot reach the goal: 7, 8" in pruned.load_notes()
    plain = adgt.Model.from_dict(_hand(False, 1, [1], 1.0))
    assert pruned.nodes == plain.nodes
    np.testing.assert_array_equal(pruned.W, plain.W)
    assert adgt.Model.from_dict(pruned.to_dict()).pruned_nodes == (7, 8)  # round trip
    assert _solve(pruned).value() == _solve(plain).value()


def test_validate_and_info_report_what_was_dropped(tmp_path, capsys):
    import json

    import yaml

    from adgt.cli import main

    spec = _hand(True, 2, [1, 4], 1.0)
    spec["edges"] += [{"from": 1, "to": 7, "weights": [1, 1]}]
    spec["prune_unreachable"] = True
    path = tmp_path / "m.yaml"
    path.write_text(yaml.safe_dump(spec))
    assert main(["validate", str(path)]) == 0
    out = capsys.readouterr().out
    assert "dropped 2 edge(s) leaving the goal 4 (edges[2], edges[3])" in out
    assert "pruned 1 node(s) that cannot reach the goal: 7" in out
    assert main(["info", str(path)]) == 0
    assert "note:             dropped 2 edge(s)" in capsys.readouterr().out
    assert main(["info", str(path), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["dropped_goal_edges"] == 2 and d["pruned_nodes"] == [7]
