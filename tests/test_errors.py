"""Every documented error message (docs/models.md) is triggered here, by the API and the CLI.

Each case is a mutation of a valid specification and the message line it must produce; the
message must name the field first (``field: ...``) and the ModelError collects all problems.
"""

from __future__ import annotations

import copy
import math
import warnings
from dataclasses import dataclass
from pathlib import Path

import pytest

import adgt
from adgt.bounds import check_discount
from adgt.cli import main
from adgt.scenario import MAX_MODEL_BYTES, loads_model

ROOT = Path(__file__).resolve().parents[1]
TWO = str(ROOT / "models" / "two-branches.yaml")

BASE = {
    "name": "t",
    "goal": 4,
    "graphs": ["g1", "g2"],
    "edges": [
        {"from": 1, "to": 2, "weights": [1, 4]},
        {"from": 1, "to": 3, "weights": [4, 1]},
        {"from": 2, "to": 4, "weights": [8, 2]},
        {"from": 3, "to": 4, "weights": [2, 8]},
    ],
    "wait_cost": 1,
    "red": {"ammo": 1, "moves": "complete"},
    "robots": 1,
    "start": {"positions": [1], "graph": "g1"},
    "discount": "auto",
}


def spec(**changes) -> dict:
    """BASE with dotted-path changes; a value of DELETE removes the key."""
    s = copy.deepcopy(BASE)
    for path, value in changes.items():
        keys = path.split("__")
        d = s
        for k in keys[:-1]:
            d = d[int(k)] if isinstance(d, list) else d[k]
        last = keys[-1]
        if isinstance(d, list):
            d[int(last)] = value
        elif value is DELETE:
            del d[last]
        else:
            d[last] = value
    return s


DELETE = object()


@dataclass(frozen=True)
class Case:
    spec: object
    message: str


E = BASE["edges"]
CASES = {
    "not a mapping": Case([1, 2], "model: expected a mapping of keys (name, goal, graphs, ...), "
                                  "got list"),
    "unknown key": Case(spec(discout=0.5), "discout: unknown key (did you mean 'discount'?); "
                                           "allowed keys: name, description, goal"),
    "missing name": Case(spec(name=DELETE), "name: required key is missing"),
    "missing goal": Case(spec(goal=DELETE), "goal: required key is missing"),
    "missing graphs": Case(spec(graphs=DELETE), "graphs: required key is missing"),
    "missing edges": Case(spec(edges=DELETE), "edges: required key is missing"),
    "missing red": Case(spec(red=DELETE), "red: required key is missing"),
    "bad name": Case(spec(name="  "), "name: must be a non-empty string, got '  '"),
    "bad description": Case(spec(description=3), "description: must be a string, got 3"),
    "empty graphs": Case(spec(graphs=[]), "graphs: must be a non-empty list of graph names, "
                                          "got []"),
    "bad graph name": Case(spec(graphs=["g1", 2.5]), "graphs[1]: graph names are strings or "
                                                     "integers, got 2.5"),
    "duplicate graph": Case(spec(graphs=["g1", "g1"]), "graphs[1]: duplicate graph name 'g1'"),
    "bad discount": Case(spec(discount=1.5), "discount: must be 'auto' or a number in (0, 1], "
                                             "got 1.5"),
    "zero discount": Case(spec(discount=0), "discount: must be 'auto' or a number in (0, 1], "
                                            "got 0"),
    "discount as text": Case(spec(discount="1e-1"), "(YAML read this as text"),
    "bad goal": Case(spec(goal=[4]), "goal: node labels are integers or strings, got [4]"),
    "empty edges": Case(spec(edges=[]), "edges: must be a non-empty list of {from, to, weights} "
                                        "mappings"),
    "edge not mapping": Case(spec(edges=[*E, 7]), "edges[4]: expected a mapping "
                                                  "{from, to, weights}, got 7"),
    "edge unknown key": Case(spec(edges=[*E, {**E[0], "wieght": 1}]),
                             "edges[4].wieght: unknown key (did you mean 'weights'?)"),
    "edge missing to": Case(spec(edges=[*E, {"from": 1, "weights": [1, 1]}]),
                            "edges[4].to: required key is missing"),
    "edge bad label": Case(spec(edges=[*E, {"from": 1.5, "to": 4, "weights": [1, 1]}]),
                           "edges[4].from: node labels are integers or strings, got 1.5"),
    "weights not list": Case(spec(edges=[*E, {"from": 1, "to": 4, "weights": 3}]),
                             "edges[4].weights: must be a list with one weight per graph, got 3"),
    "wrong number of weights": Case(spec(edges=[*E, {"from": 1, "to": 4, "weights": [1]}]),
                                    "edges[4].weights: expected 2 weights (one per graph), got 1"),
    "nan weight": Case(spec(edges=[*E, {"from": 1, "to": 4, "weights": [math.nan, 1]}]),
                       "edges[4].weights[0]: must be a finite number, got nan"),
    "inf weight": Case(spec(edges=[*E, {"from": 1, "to": 4, "weights": [1, math.inf]}]),
                       "edges[4].weights[1]: must be a finite number, got inf"),
    "huge int weight": Case(spec(edges=[*E, {"from": 1, "to": 4, "weights": [10**400, 1]}]),
                            "edges[4].weights[0]: must be a finite number, got 1000"),
    "text weight": Case(spec(edges=[*E, {"from": 1, "to": 4, "weights": ["1e6", 1]}]),
                        "edges[4].weights[0]: must be a finite number, got '1e6' (YAML read "
                        "this as text"),
    "negative weight": Case(spec(edges=[*E, {"from": 1, "to": 4, "weights": [-1, 1]}]),
                            "edges[4].weights[0]: negative weight -1 (edge costs must be >= 0)"),
    "duplicate edge": Case(spec(edges=[*E, E[0]]), "edges[4]: duplicate edge 1 -> 2 "
                                                   "(first given as edges[0])"),
    "goal not a node": Case(spec(goal=9), "goal: 9 is not a node of any edge"),
    "bad wait cost": Case(spec(wait_cost=-1), "wait_cost: must be a finite number >= 0, got -1"),
    "red not mapping": Case(spec(red=3), "red: expected a mapping {ammo, moves}, got 3"),
    "red unknown key": Case(spec(red={"ammo": 1, "move": "complete"}),
                            "red.move: unknown key (did you mean 'moves'?)"),
    "missing ammo": Case(spec(red={"moves": "complete"}), "red.ammo: required key is missing"),
    "negative ammo": Case(spec(red__ammo=-1), "red.ammo: must be an integer >= 0, got -1"),
    "float ammo": Case(spec(red__ammo=1.0), "red.ammo: must be an integer >= 0, got 1.0"),
    "moves unknown source": Case(spec(red__moves={"g3": ["g1"]}),
                                 "red.moves.g3: unknown graph 'g3' (graphs: g1, g2)"),
    "moves not list": Case(spec(red__moves={"g1": "g2"}),
                           "red.moves.g1: must be a list of graph names, got 'g2'"),
    "moves unknown target": Case(spec(red__moves={"g1": ["g3"]}),
                                 "red.moves.g1[0]: unknown graph 'g3' (graphs: g1, g2)"),
    "moves unhashable target": Case(spec(red__moves={"g1": [["g2"]]}),
                                    "red.moves.g1[0]: unknown graph ['g2']"),
    "moves bad": Case(spec(red__moves="all"), "red.moves: must be 'complete' or a mapping "
                                              "graph -> [graphs], got 'all'"),
    "robots zero": Case(spec(robots=0), "robots: must be an integer >= 1, got 0"),
    "robots too many": Case(spec(robots=10**6), "robots: at most 10000 robots are supported, "
                                                "got 1000000"),
    "missing start": Case(spec(start=DELETE), "start: required key is missing "
                                              "(start: {positions: [node], graph: name})"),
    "start not mapping": Case(spec(start=[1]), "start: expected a mapping {positions, graph}, "
                                               "got [1]"),
    "start unknown key": Case(spec(start={"positions": [1], "grpah": "g1"}),
                              "start.grpah: unknown key (did you mean 'graph'?)"),
    "missing positions": Case(spec(start={"graph": "g1"}),
                              "start.positions: required key is missing"),
    "bad positions": Case(spec(start__positions=[]), "start.positions: must be a node or a list "
                                                     "of nodes, got []"),
    "positions count": Case(spec(robots=3, start__positions=[1, 2]),
                            "start.positions: 2 nodes given for 3 robots (give one node per "
                            "robot, or a single node for all)"),
    "unknown position": Case(spec(start__positions=[7]), "start.positions[0]: unknown node 7"),
    "unknown start graph": Case(spec(start__graph="g9"), "start.graph: unknown graph 'g9' "
                                                         "(graphs: g1, g2)"),
    "nodes not list": Case(spec(nodes=3), "nodes: must be a non-empty list of node labels, got 3"),
    "duplicate listed node": Case(spec(nodes=[1, 1]), "nodes[1]: duplicate node 1"),
    "bad listed node": Case(spec(nodes=[1.5]), "nodes[0]: node labels are integers or strings, "
                                               "got 1.5"),
    "unlisted node": Case(spec(nodes=[1, 2, 3, 4], edges=[*E, {"from": 3, "to": 9,
                                                              "weights": [1, 1]}]),
                          "edges[4].to: unknown node 9 (not listed in nodes)"),
    # with listed nodes an unhashable label is a ModelError (not a TypeError from the lookup)
    "list label with listed nodes": Case(spec(nodes=[1, 2, 3, 4], edges__0__from=[1]),
                                         "edges[0].from: node labels are integers or strings, "
                                         "got [1]"),
    "prune not bool": Case(spec(prune_unreachable=1),
                           "prune_unreachable: must be true or false, got 1"),
    "pruned start": Case(spec(prune_unreachable=True, start__positions=[5],
                              edges=[*E, {"from": 5, "to": 6, "weights": [1, 1]}]),
                         "start.positions[0]: node 5 cannot reach the goal 4 (pruned by "
                         "prune_unreachable)"),
    "goal loop weight": Case(spec(edges=[*E, {"from": 4, "to": 4, "weights": [0, 1]}]),
                             "edges[4].weights: the goal's self-loop must weigh 0 in every graph"),
    "zero weight at gamma 1": Case(spec(discount=1, edges=[*E[:3], {"from": 3, "to": 4,
                                                                    "weights": [0, 8]}]),
                                   "edges: zero weight on edge(s) off the goal (3 -> 4); the "
                                   "theory needs C_min > 0 when discount = 1"),
    "zero wait at gamma 1": Case(spec(discount=1, wait_cost=0),
                                 "wait_cost: zero weight on edge(s) off the goal (1 -> 1, 2 -> 2, "
                                 "3 -> 3); the theory needs C_min > 0 when discount = 1"),
    "unreachable goal": Case(spec(edges=[*E, {"from": 5, "to": 6, "weights": [1, 1]}]),
                             "edges: node(s) 5, 6 cannot reach the goal 4 (set prune_unreachable: "
                             "true to drop them)"),
}


@pytest.mark.parametrize("name", list(CASES))
def test_validation_message(name):
    case = CASES[name]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with pytest.raises(adgt.ModelError) as exc:
            adgt.Model.from_dict(case.spec)
    lines = exc.value.problems
    assert any(case.message in line for line in lines), lines
    for line in lines:  # every line names a field first
        assert ": " in line and " " not in line.split(": ")[0].replace("node(s)", "")


def test_problems_are_collected_not_first_only():
    s = spec(robots=0, discount=2, red__ammo=-1, name="")
    with pytest.raises(adgt.ModelError) as exc:
        adgt.Model.from_dict(s)
    fields = [p.split(":")[0] for p in exc.value.problems]
    assert {"robots", "discount", "red.ammo", "name"} <= set(fields)


def test_base_is_valid():
    assert adgt.Model.from_dict(BASE).num_nodes == 4


# ---------------------------------------------------------------------- warnings
def test_warning_zero_weight_below_gamma_1():
    s = spec(discount=0.9, wait_cost=0)
    with pytest.warns(adgt.ModelWarning, match="wait_cost: zero weight on edge.*the discount "
                                               "condition cannot hold"):
        adgt.Model.from_dict(s)


def test_warning_names_the_caller_of_from_dict():
    # the checks are functions of adgt.model now: the warning still points at the user's line
    with pytest.warns(adgt.ModelWarning) as record:
        adgt.Model.from_dict(spec(discount=0.9, wait_cost=0))
    assert record[0].filename == __file__


def test_warning_discount_condition():
    m = adgt.Model.from_dict(spec(discount=0.5))
    with pytest.warns(adgt.ModelWarning, match=r"discount: gamma = 0.5 < 1 - C_min/d_max = "
                                               r".*Theorems 2 and 3"):
        check_discount(m)


# ---------------------------------------------------------------------- model API
def test_with_errors():
    m = adgt.Model.from_dict(BASE)
    with pytest.raises(adgt.ModelError, match="weight_scale: must be a finite number > 0"):
        m.with_(weight_scale=0)
    with pytest.raises(adgt.ModelError, match="amo: unknown override \\(did you mean 'ammo'\\?\\)"):
        m.with_(amo=1)
    with pytest.raises(adgt.ModelError, match="red.ammo: must be an integer >= 0"):
        m.with_(ammo=-2)


def test_lookup_errors():
    m = adgt.Model.from_dict(BASE)
    with pytest.raises(adgt.ModelError, match="node 9: not a node of model 't'"):
        m.node_index(9)
    with pytest.raises(adgt.ModelError, match=r"graph 'g7': not a graph of model 't' "
                                              r"\(graphs: g1, g2\)"):
        m.graph_index("g7")


def test_state_errors():
    sol = adgt.solve(adgt.Model.from_dict(BASE))
    with pytest.raises(adgt.StateError, match=r"state: expected \(positions, graph, ammo\)"):
        sol.interval((1, "g1"))
    with pytest.raises(adgt.StateError, match=r"state.ammo: must be an integer in \[0, 1\]"):
        sol.interval((1, "g1", 5))


def test_solve_option_errors():
    m = adgt.Model.from_dict(BASE)
    for kw, msg in [({"method": "vi"}, "method: unknown method 'vi'; choose one of"),
                    ({"solver": "gurobi"}, "solver: unknown solver 'gurobi'"),
                    ({"tol": 0}, r"tol: must be a number in \(0, 1\), got 0"),
                    ({"max_iter": 0}, "max_iter: must be an integer >= 1, got 0")]:
        with pytest.raises(adgt.OptionError, match=msg):
            adgt.solve(m, **kw)


# ---------------------------------------------------------------------- loader
LOADER = {
    "not utf-8": (b"name: \xff\xfe", "file: not UTF-8 text (byte 6)"),
    "alias": ("a: &x 1\nb: *x\n", "yaml: line 2: aliases (*x) are not allowed in adgt models"),
    "deep": ("a: " + "[" * 100 + "]" * 100, "yaml: line 1: document nested deeper than 64 levels"),
    "syntax": ("a: [1, 2\n", "yaml: line 2, column 1: expected ',' or ']'"),
    "two documents": ("a: 1\n---\nb: 2\n", "yaml: expected exactly one YAML document, found 2"),
    "empty": ("", "yaml: expected exactly one YAML document, found 0"),
    "duplicate key": ("name: a\nname: b\n", "yaml: line 2: duplicate key 'name' (each key may "
                                             "appear once in a mapping)"),
    "python tag": ("name: !!python/object/apply:os.system [ls]\n",
                   "could not determine a constructor for the tag"),
}


@pytest.mark.parametrize("name", list(LOADER))
def test_loader_message(name):
    text, message = LOADER[name]
    with pytest.raises(adgt.ModelError) as exc:
        loads_model(text)
    assert message in str(exc.value)
    assert len(str(exc.value).splitlines()) == 1


def test_file_errors(tmp_path):
    with pytest.raises(adgt.ModelError, match="nofile.yaml: file: no such file"):
        adgt.load_model(tmp_path / "nofile.yaml")
    with pytest.raises(adgt.ModelError, match="file: is a directory, expected a YAML model file"):
        adgt.load_model(tmp_path)
    big = tmp_path / "big.yaml"
    with big.open("wb") as fh:
        fh.truncate(MAX_MODEL_BYTES + 1)
    with pytest.raises(adgt.ModelError, match=f"file: {MAX_MODEL_BYTES + 1} bytes is larger "
                                              f"than the {MAX_MODEL_BYTES}-byte limit"):
        adgt.load_model(big)


# ---------------------------------------------------------------------- CLI
def _run(capsys, argv):
    code = main(argv)
    out, err = capsys.readouterr()
    assert "Traceback" not in err
    return code, out, err


def test_cli_model_errors_exit_2(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: x\ngoal: 1\ngraphs: []\nedges: []\nred: {ammo: -1}\n"
                   "start: {positions: [1]}\nwat: 1\n")
    code, _, err = _run(capsys, ["validate", str(bad)])
    assert code == 2
    lines = err.splitlines()
    assert len(lines) >= 4
    assert all(line.startswith(f"adgt: error: {bad}: ") for line in lines)
    assert any("wat: unknown key" in line for line in lines)
    assert any("red.ammo: must be an integer >= 0, got -1" in line for line in lines)


@pytest.mark.parametrize(("argv", "message"), [
    (["validate", TWO, "--ammo", "-1"], "argument --ammo: expected an integer >= 0, got -1"),
    (["validate", TWO, "--ammo", "x"], "argument --ammo: expected an integer, got 'x'"),
    (["validate", TWO, "--discount", "high"], "expected 'auto' or a number in (0, 1], got 'high'"),
    (["validate", TWO, "--discount", "2"], "discount: must be 'auto' or a number in (0, 1], got 2"),
    (["validate", TWO, "--robots", "0"], "robots: must be an integer >= 1, got 0"),
    (["solve", TWO, "--method", "vi"], "argument --method: invalid choice: 'vi'"),
    (["solve", TWO, "--tol", "2"], "tol: must be a number in (0, 1), got 2.0"),
    (["frobnicate"], "argument COMMAND: invalid choice: 'frobnicate'"),
    (["validate", "/nonexistent.yaml"], "/nonexistent.yaml: file: no such file"),
    (["export", TWO], "the following arguments are required: --format"),
])
def test_cli_errors(capsys, argv, message):
    try:
        code, out, err = _run(capsys, argv)
    except SystemExit as exc:  # argparse usage errors
        code = exc.code
        err = capsys.readouterr().err
    assert code == 2
    assert message in err
    assert len(err.strip().splitlines()) == 1
    assert "Traceback" not in err


@pytest.mark.slow
def test_cli_broken_pipe_is_quiet():
    import subprocess
    import sys

    # the reader (`true`) is gone before adgt writes: the write fails with EPIPE
    code = ("import sys, time; time.sleep(0.5); from adgt.cli import main; "
            f"sys.exit(main(['export', {TWO!r}, '--format', 'prism']))")
    proc = subprocess.run(f"{sys.executable} -c \"{code}\" | true; exit ${{PIPESTATUS[0]}}",
                          shell=True, executable="/bin/bash", capture_output=True, text=True,
                          timeout=60)
    assert "Traceback" not in proc.stderr and "BrokenPipe" not in proc.stderr, proc.stderr
    assert proc.returncode == 0
