"""Models from networkx graphs, weight arrays and graph files equal the equivalent YAML model."""

from __future__ import annotations

import json

import networkx as nx
import numpy as np
import pytest
import yaml

import adgt
from adgt.cli import main

YAML = """
name: city
goal: 4
graphs: [day, night]
edges:
  - {from: 1, to: 2, weights: [2, 6]}
  - {from: 1, to: 3, weights: [5, 3]}
  - {from: 2, to: 4, weights: [4, 1]}
  - {from: 3, to: 4, weights: [2, 5]}
  - {from: 2, to: 3, weights: [1, 1]}
wait_cost: 1
red: {ammo: 1}
robots: 2
start: {positions: [1]}
"""
SPEC = yaml.safe_load(YAML)
OPTIONS = dict(name="city", ammo=1, robots=2, wait_cost=1)


def same_model(a: adgt.Model, b: adgt.Model) -> None:
    """Every field that defines the game is equal (the order of the edges aside)."""
    assert a.nodes == b.nodes and a.goal == b.goal and a.graphs == b.graphs
    np.testing.assert_array_equal(a.W, b.W)
    assert (a.red_moves, a.ammo, a.robots) == (b.red_moves, b.ammo, b.robots)
    assert (a.start_positions, a.start_graph, a.discount) == \
        (b.start_positions, b.start_graph, b.discount)


def city_graph() -> nx.DiGraph:
    G = nx.DiGraph()
    for e in SPEC["edges"]:
        G.add_edge(e["from"], e["to"], day=e["weights"][0], night=e["weights"][1])
    return G


def test_from_networkx_equals_yaml():
    ref = adgt.loads_model(YAML)
    m = adgt.from_networkx(city_graph(), weights=["day", "night"], goal=4, start=1,
                                 **OPTIONS)
    same_model(m, ref)
    assert adgt.solve(m).value() == pytest.approx(adgt.solve(ref).value(), rel=1e-12)
    same_model(adgt.loads_model(adgt.dumps_model(m)), m)  # the dumped YAML loads back


def test_undirected_graph_is_both_directions():
    H = nx.Graph()
    H.add_edge("a", "b", w=2)
    H.add_edge("b", "c", w=3)
    m = adgt.from_networkx(H, weights="w", goal="c", start="a")
    W = m.W[0]
    a, b, c = (m.node_index(x) for x in "abc")
    assert W[a, b] == W[b, a] == 2 and W[b, c] == 3 and W[c, b] == np.inf  # c: goal, dropped
    assert m.dropped_goal_edges == (3,)


def test_from_arrays_equals_yaml():
    ref = adgt.loads_model(YAML)
    W = ref.W.copy()
    W[1][np.isinf(W[1])] = np.nan  # nan is "no edge" too
    m = adgt.from_arrays(W, labels=ref.nodes, graphs=["day", "night"], goal=4, start=1,
                               ammo=1, robots=2)
    same_model(m, ref)


def test_from_arrays_defaults_are_the_papers():
    inf = np.inf
    m = adgt.from_arrays([[[1, 2, 5], [inf, 1, 1], [inf, inf, 0]]])
    assert m.nodes == (1, 2, 3) and m.nodes[m.goal] == 3 and m.start_positions == (0,)
    assert m.graphs == ("g1",)


def _message(fn) -> str:
    with pytest.raises(adgt.ModelError) as exc:
        fn()
    return str(exc.value)


def test_bad_inputs_get_the_yaml_messages():
    bad = yaml.safe_load(YAML)
    bad["edges"][3]["weights"] = [2, None]
    G = city_graph()
    del G[3][4]["night"]
    yaml_msg = "weights[1]: must be a finite number, got None"
    assert _message(lambda: adgt.Model.from_dict(bad)) == f"edges[3].{yaml_msg}"
    assert _message(lambda: adgt.from_networkx(G, weights=["day", "night"], goal=4,
                                                     start=1, **OPTIONS)) \
        == f"edges[4].{yaml_msg} (edge 3 -> 4, attribute 'night')"

    bad = yaml.safe_load(YAML)
    bad["edges"][0]["weights"] = [-2, 6]
    G = city_graph()
    G[1][2]["day"] = -2
    msg = "edges[0].weights[0]: negative weight -2 (edge costs must be >= 0)"
    assert _message(lambda: adgt.Model.from_dict(bad)) == msg
    assert _message(lambda: adgt.from_networkx(G, weights=["day", "night"], goal=4,
                                                     start=1, **OPTIONS)) == \
        msg + " (edge 1 -> 2, attribute 'day')"
    W = adgt.loads_model(YAML).W
    W[0, 0, 1] = -2
    assert "negative weight -2.0 (edge costs must be >= 0)" in _message(
        lambda: adgt.from_arrays(W, goal=4))

    bad = yaml.safe_load(YAML)
    bad["goal"] = 9
    assert _message(lambda: adgt.Model.from_dict(bad)) == _message(
        lambda: adgt.from_networkx(city_graph(), weights=["day", "night"], goal=9,
                                         start=1, **OPTIONS)) == \
        "goal: 9 is not a node of any edge"

    assert _message(lambda: adgt.from_networkx(city_graph(), weights=["day", "nite"],
                                                     goal=4, start=1)) == \
        "weights[1]: no edge has the attribute 'nite' (edge attributes: day, night)"
    assert _message(lambda: adgt.from_arrays(np.ones((2, 3, 4)))) == \
        "W: expected an array of shape (K, N, N) (or (N, N) for K = 1), got shape (2, 3, 4)"
    W = adgt.loads_model(YAML).W
    W[1, 0, 1] = np.inf
    assert "(the K graphs share their edges)" in _message(lambda: adgt.from_arrays(W))
    assert _message(lambda: adgt.from_networkx(nx.MultiDiGraph([(1, 2)]), weights="w",
                                                     goal=2, start=1)).startswith(
        "graph: multigraphs are not supported")


def _write(fmt: str, path) -> None:
    G = city_graph()
    if fmt == "graphml":
        nx.write_graphml(G, path)
    elif fmt == "gml":
        nx.write_gml(G, path)
    else:
        path.write_text("".join(f"{u} {v} {d['day']} {d['night']}\n"
                                for u, v, d in G.edges(data=True)))


@pytest.mark.parametrize("fmt", ["graphml", "gml", "edgelist"])
def test_import_validate_solve_round_trip(fmt, tmp_path, capsys):
    src = tmp_path / f"city.{fmt}"
    _write(fmt, src)
    out = tmp_path / "city.yaml"
    assert main(["import", str(src), "--format", fmt, "--weights", "day,night", "--goal", "4",
                 "--start", "1", "--ammo", "1", "--robots", "2", "--wait-cost", "1",
                 "--name", "city", "--out", str(out)]) == 0
    imported = adgt.load_model(out)
    same_model(imported, adgt.loads_model(YAML))
    capsys.readouterr()
    assert main(["validate", str(out)]) == 0
    assert "valid model 'city'" in capsys.readouterr().out
    assert main(["solve", str(out), "--json"]) == 0
    value = json.loads(capsys.readouterr().out)["value"]
    assert value == pytest.approx(adgt.solve(adgt.loads_model(YAML)).value(), rel=1e-9)


def test_import_errors_are_one_line(tmp_path, capsys):
    src = tmp_path / "g.edgelist"
    src.write_text("1 2 3\n2 3 x\n")
    assert main(["import", str(src), "--format", "edgelist", "--weights", "w", "--goal", "3",
                 "--start", "1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"adgt: error: {src}: edgelist: cannot read")
    src.write_text("1 2 3\n2 3 4\n")
    assert main(["import", str(src), "--format", "edgelist", "--weights", "w", "--goal", "9",
                 "--start", "1"]) == 2
    assert capsys.readouterr().err.strip() == \
        f"adgt: error: {src}: goal: '9' is not a node of any edge"
    assert main(["import", str(tmp_path / "none.gml"), "--format", "gml", "--weights", "w",
                 "--goal", "3", "--start", "1"]) == 2
    assert "file: no such file" in capsys.readouterr().err
