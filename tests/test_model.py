"""Model validation: every bad input gives a one-line error naming the field."""

from __future__ import annotations

import copy
import warnings

import numpy as np
import pytest

import adgt
from adgt.bounds import check_discount, discount_condition
from adgt.scenario import dumps_model, loads_model

BASE = {
    "name": "m", "goal": 4, "graphs": ["g1", "g2"],
    "edges": [
        {"from": 1, "to": 2, "weights": [1, 4]},
        {"from": 1, "to": 3, "weights": [4, 1]},
        {"from": 2, "to": 4, "weights": [8, 2]},
        {"from": 3, "to": 4, "weights": [2, 8]},
    ],
    "wait_cost": 1, "red": {"ammo": 1}, "start": {"positions": [1]},
}


def spec(**changes):
    s = copy.deepcopy(BASE)
    for key, value in changes.items():
        s[key] = value
    return s


def problems(s) -> list[str]:
    with pytest.raises(adgt.ModelError) as exc:
        adgt.Model.from_dict(s)
    lines = str(exc.value).splitlines()
    assert lines == exc.value.problems
    return lines


def test_valid_model_fields():
    m = adgt.Model.from_dict(BASE)
    assert m.nodes == (1, 2, 3, 4) and m.goal == 3 and m.num_graphs == 2
    assert m.red_moves == ((0, 1), (0, 1))
    # goal zero loop and waiting loops were added
    W = m.W
    assert W[0, 3, 3] == 0 and W[1, 0, 0] == 1 and np.isinf(W[0, 0, 3])
    assert m.C_min == 1.0 and m.discount == adgt.AUTO_DISCOUNT


@pytest.mark.parametrize(("changes", "expected"), [
    ({"edges": [{"from": 1, "to": 2, "weights": [1]}]},
     "edges[0].weights: expected 2 weights (one per graph), got 1"),
    ({"edges": [{"from": 1, "to": 4, "weights": [1, -2]}]},
     "edges[0].weights[1]: negative weight -2"),
    ({"edges": [{"from": 1, "to": 4, "weights": [1, float("nan")]}]},
     "edges[0].weights[1]: must be a finite number"),
    ({"edges": [{"from": 1, "to": 4, "weights": [1, 2]}, {"from": 1, "to": 4, "weights": [1, 2]}]},
     "edges[1]: duplicate edge 1 -> 4 (first given as edges[0])"),
    ({"edges": [{"from": 1, "to": 4, "weights": [1, 2], "cost": 3}]},
     "edges[0].cost: unknown key"),
    ({"goal": 9}, "goal: 9 is not a node of any edge"),
    ({"start": {"positions": [7]}}, "start.positions[0]: unknown node 7"),
    ({"start": {"positions": [1], "graph": "g3"}}, "start.graph: unknown graph 'g3'"),
    ({"red": {"ammo": 1, "moves": {"g1": ["g9"]}}}, "red.moves.g1[0]: unknown graph 'g9'"),
    ({"red": {"ammo": 1, "moves": {"gx": ["g1"]}}}, "red.moves.gx: unknown graph 'gx'"),
    ({"red": {"ammo": 1.5}}, "red.ammo: must be an integer >= 0"),
    ({"red": {}}, "red.ammo: required key is missing"),
    ({"discount": 0}, "discount: must be 'auto' or a number in (0, 1]"),
    ({"discount": "half"}, "discount: must be 'auto' or a number in (0, 1]"),
    ({"robots": 0}, "robots: must be an integer >= 1"),
    ({"graphs": ["g1", "g1"]}, "graphs[1]: duplicate graph name 'g1'"),
    ({"grpahs": ["g1"]}, "grpahs: unknown key (did you mean 'graphs'?)"),
    ({"wait_cost": -1}, "wait_cost: must be a finite number >= 0"),
])
def test_bad_models(changes, expected):
    lines = problems(spec(**changes))
    assert any(expected in line for line in lines), lines


def test_unreachable_goal():
    s = spec(edges=BASE["edges"] + [{"from": 5, "to": 1, "weights": [1, 1]},
                                      {"from": 6, "to": 6, "weights": [1, 1]}])
    lines = problems(s)
    assert any("edges: node(s) 6 cannot reach the goal 4" in line for line in lines)


def test_goal_loop_must_weigh_zero_edges_leaving_the_goal_are_accepted():
    s = spec(edges=BASE["edges"] + [{"from": 4, "to": 4, "weights": [0, 1]},
                                      {"from": 4, "to": 1, "weights": [1, 1]}])
    lines = problems(s)
    assert any("the goal's self-loop must weigh 0" in line for line in lines)
    assert not any("leaves the goal" in line for line in lines)


def test_zero_weight_refused_at_discount_1_warned_below():
    zero = BASE["edges"][:3] + [{"from": 3, "to": 4, "weights": [0, 8]}]
    lines = problems(spec(edges=zero, discount=1))
    assert any("zero weight on edge(s) off the goal (3 -> 4)" in line and "C_min > 0" in line
               for line in lines)
    with pytest.warns(adgt.ModelWarning, match="zero weight"):
        adgt.Model.from_dict(spec(edges=zero, discount=0.9))


def test_discount_condition_warning():
    m = adgt.Model.from_dict(spec(discount=0.5))
    holds, threshold = discount_condition(m)
    assert not holds and threshold == pytest.approx(1 - 1 / 12)
    with pytest.warns(adgt.ModelWarning, match="Theorems 2 and 3"):
        check_discount(m)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_discount(adgt.Model.from_dict(BASE))


def test_everything_reported_at_once():
    s = spec(robots=0, discount=2, red={"ammo": -1})
    lines = problems(s)
    assert len(lines) >= 3


def test_string_labels_and_moves():
    s = {"name": "bridge", "goal": "camp", "graphs": ["calm", "storm"],
         "edges": [{"from": "base", "to": "camp", "weights": [1, 5]}],
         "red": {"ammo": 2, "moves": {"calm": ["storm"]}},
         "start": {"positions": "base", "graph": "storm"}}
    m = adgt.Model.from_dict(s)
    assert m.red_moves == ((0, 1), (1,))
    assert m.start_graph == 1 and m.nodes[m.start_positions[0]] == "base"


def test_yaml_roundtrip_and_with(two_branches):
    text = dumps_model(two_branches)
    again = loads_model(text)
    assert again.to_dict() == two_branches.to_dict()
    m2 = two_branches.with_(robots=3, ammo=2)
    assert m2.start_positions == (0, 0, 0) and m2.ammo == 2
    with pytest.raises(adgt.ModelError, match="robts: unknown override"):
        two_branches.with_(robts=2)
    distinct = two_branches.with_(robots=2, positions=[1, 2])
    with pytest.raises(adgt.ModelError, match="start.positions: 2 nodes given for 3 robots"):
        distinct.with_(robots=3)


@pytest.mark.parametrize(("text", "expected"), [
    ("a: [1, 2", "yaml: line"),
    ("- 1\n- 2\n", "model: expected a mapping"),
    ("x: &a [1]\ny: *a\n", "aliases (*a) are not allowed"),
    ("a: 1\n---\nb: 2\n", "expected exactly one YAML document"),
    (b"\xff\xfe name: x", "not UTF-8"),
])
def test_yaml_errors(text, expected):
    with pytest.raises(adgt.ModelError, match=None) as exc:
        loads_model(text)
    assert expected in str(exc.value)


def test_digraph_is_the_one_networkx_view(two_branches):
    G = two_branches.digraph()
    assert set(G.nodes) == set(range(two_branches.num_nodes))
    moves = {(int(a), int(b)) for a, b in two_branches.edges.tolist() if a != b}
    assert set(G.edges) == moves  # waiting loops and the goal's loop left out
    Gw = two_branches.digraph(two_branches.W_max)
    assert all(w == two_branches.W_max[a, b] for a, b, w in Gw.edges(data="weight"))
