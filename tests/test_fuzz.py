"""Property-based fuzzing of the model validator, the YAML loader and the CLI.

Every input must end in a valid model (which then round-trips, and solves when small) or a
:class:`adgt.ModelError` whose lines each name a field; through the CLI, exit status 0 or 2
with one ``adgt: error: ...`` line per problem and no traceback. The budget is fixed
(``derandomize=True``, a set number of examples per Hypothesis profile) so runs are
reproducible.

``tests/fuzz_corpus/`` keeps minimised inputs that once crashed the loader (huge YAML integers,
unhashable move targets, absurd robot counts, duplicate keys, ...); each file's first line
``# expect: TEXT`` is the message it must produce.
"""

from __future__ import annotations

import contextlib
import copy
import io
import math
import warnings
from pathlib import Path

import pytest
import yaml
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

import adgt
from adgt.cli import main
from adgt.export import to_prism
from adgt.resources import game_size
from adgt.scenario import dumps_model, loads_model
from conftest import examples

ROOT = Path(__file__).resolve().parents[1]
CORPUS = ROOT / "tests" / "fuzz_corpus"
BASE = yaml.safe_load((ROOT / "models" / "two-branches.yaml").read_text())

FUZZ = settings(max_examples=examples(150), deadline=None, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])

#: fuzzing: the slow tier
pytestmark = [pytest.mark.slow,
              pytest.mark.filterwarnings("ignore::adgt.ModelWarning",
                                         "ignore::adgt.ConvergenceWarning")]

# ---------------------------------------------------------------------- strategies
HOSTILE = st.sampled_from([
    None, "", " ", "x", "g1", "g2", "complete", "auto", "1e6", -1, 0, 1, 2, 4, 10**400, -(10**400),
    1.5, -0.0, 1e-300, 1e308, math.nan, math.inf, -math.inf, True, False, [], {}, [1], [[1]],
    ["g1"], ["g1", "g1"], {"a": 1}, {"g1": ["g1"]}, {"g1": "g2"}, [1, 4], [math.nan, 1],
    "\u00e9\u4e2d", "a\nb", "\x00",
])
LEAF = st.one_of(HOSTILE, st.integers(-5, 10**6), st.floats(allow_nan=True, allow_infinity=True),
                 st.text(max_size=8))
VALUE = st.recursive(LEAF, lambda inner: st.one_of(st.lists(inner, max_size=3),
                                                   st.dictionaries(st.text(max_size=5), inner,
                                                                   max_size=3)),
                     max_leaves=6)
KEYS = ["name", "description", "goal", "graphs", "edges", "wait_cost", "red", "robots", "start",
        "discount", "ammo", "moves", "positions", "graph", "from", "to", "weights", "extra",
        "nmae", "red_moves"]


def _paths(x, prefix=()):
    """Every path (tuple of keys/indices) into a nested spec."""
    yield prefix
    if isinstance(x, dict):
        for k, v in x.items():
            yield from _paths(v, (*prefix, k))
    elif isinstance(x, list):
        for i, v in enumerate(x):
            yield from _paths(v, (*prefix, i))


def _get(x, path):
    for p in path:
        x = x[p]
    return x


@st.composite
def mutated_specs(draw):
    """A valid model spec with 1-4 random mutations applied."""
    spec = copy.deepcopy(BASE)
    if draw(st.booleans()):
        spec["robots"] = draw(st.integers(1, 3))
    for _ in range(draw(st.integers(1, 4))):
        paths = [p for p in _paths(spec) if p]
        kind = draw(st.sampled_from(["set", "set", "delete", "add", "dup", "special"]))
        if kind == "special":
            choice = draw(st.sampled_from([
                "self-move", "empty-graphs", "empty-edges", "dup-graph", "str-labels",
                "neg-ammo", "nan-weight", "huge-weight", "zero-weight", "goal-loop", "leave-goal",
                "unknown-move", "many-robots"]))
            if choice == "self-move":
                spec["red"] = {"ammo": 1, "moves": {"g1": ["g1"], "g2": ["g2", "g1"]}}
            elif choice == "empty-graphs":
                spec["graphs"] = []
            elif choice == "empty-edges":
                spec["edges"] = []
            elif choice == "dup-graph":
                spec["graphs"] = ["g1", "g1"]
            elif choice == "str-labels":
                spec["edges"][0]["from"] = "1"
            elif choice == "neg-ammo":
                spec.setdefault("red", {})
                if isinstance(spec["red"], dict):
                    spec["red"]["ammo"] = -draw(st.integers(1, 10**20))
            elif choice in ("nan-weight", "huge-weight", "zero-weight"):
                w = {"nan-weight": math.nan, "huge-weight": draw(st.sampled_from(
                    [1e300, 1.7e308, 10**400, 1e6])), "zero-weight": 0}[choice]
                if isinstance(spec.get("edges"), list) and spec["edges"] and \
                        isinstance(spec["edges"][0], dict):
                    spec["edges"][0]["weights"] = [w, 1]
            elif choice == "goal-loop":
                spec["edges"] = [*spec.get("edges", []), {"from": 4, "to": 4, "weights": [1, 0]}]
            elif choice == "leave-goal":
                spec["edges"] = [*spec.get("edges", []), {"from": 4, "to": 1, "weights": [1, 1]}]
            elif choice == "unknown-move":
                spec["red"] = {"ammo": 1, "moves": {"g1": ["g9"], "zz": ["g1"]}}
            else:
                spec["robots"] = draw(st.sampled_from([50, 10**5, 10**30]))
            continue
        if not paths:
            break
        path = draw(st.sampled_from(paths))
        parent = _get(spec, path[:-1])
        key = path[-1]
        # (drawn values are copied: HOSTILE holds shared lists and dicts, which a later "dup"
        # mutation would otherwise append to, changing the strategy between runs)
        if kind == "set":
            parent[key] = copy.deepcopy(draw(VALUE))
        elif kind == "delete":
            del parent[key]
        elif kind == "add" and isinstance(parent, dict):
            parent[draw(st.sampled_from(KEYS))] = copy.deepcopy(draw(VALUE))
        elif kind == "dup" and isinstance(parent, list):
            parent.append(copy.deepcopy(parent[key]))
    return spec


def _check_problems(exc: adgt.ModelError) -> None:
    assert exc.problems, "a ModelError must list its problems"
    for line in exc.problems:
        assert isinstance(line, str) and line and "\n" not in line
        field, sep, _ = line.partition(": ")
        assert sep and field.strip(), line


def _outcome(build):
    """Run ``build``; return the Model, or None after checking the ModelError."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            return build()
        except adgt.ModelError as exc:
            _check_problems(exc)
            return None


def _valid_model_behaves(model: adgt.Model) -> None:
    again = loads_model(dumps_model(model))
    assert again.to_dict() == model.to_dict()
    size = game_size(model)
    if size.num_actions <= 200 and model.ammo <= 3:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            sol = adgt.solve(model, max_iter=200)
        lo, up = sol.interval()
        assert 0.0 <= lo <= up and math.isfinite(up)


# ---------------------------------------------------------------------- properties
@FUZZ
@given(mutated_specs())
def test_fuzz_from_dict(spec):
    model = _outcome(lambda: adgt.Model.from_dict(spec))
    if model is not None:
        _valid_model_behaves(model)


@st.composite
def valid_variants(draw):
    """Benign mutations that keep the model valid: weights, ammo, robots, moves, discount."""
    spec = copy.deepcopy(BASE)
    w = st.one_of(st.floats(1e-6, 1e6), st.sampled_from([1e-6, 1.0, 1e6]))
    for e in spec["edges"]:
        e["weights"] = [draw(w), draw(w)]
    spec["red"] = {"ammo": draw(st.integers(0, 3)),
                   "moves": draw(st.sampled_from(["complete", {"g1": ["g2"]}, {"g2": ["g1"]},
                                                  {"g1": ["g1"]}, {}]))}
    spec["robots"] = draw(st.integers(1, 2))
    spec["start"] = {"positions": [draw(st.sampled_from([1, 2, 3]))],
                     "graph": draw(st.sampled_from(["g1", "g2"]))}
    spec["discount"] = draw(st.sampled_from(["auto", 1, 0.5, 0.9]))
    wait = draw(st.sampled_from([None, 1e-3, 1.0, 1e3]))
    if wait is None:
        spec.pop("wait_cost")
    else:
        spec["wait_cost"] = wait
    return spec


@settings(max_examples=examples(30), deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(valid_variants())
def test_fuzz_valid_variants_solve(spec):
    model = adgt.Model.from_dict(spec)
    _valid_model_behaves(model)
    text, _ = to_prism(model)
    assert text.startswith("csg")


def _yaml_text(spec) -> str:
    try:
        return yaml.safe_dump(spec, sort_keys=False, allow_unicode=True)
    except (yaml.YAMLError, ValueError, OverflowError):
        return "name: x\n"


BYTE_EDITS = st.sampled_from([
    b"", b"\xff", b"\xc3\x28", b"\x00", b"&a ", b"*a", b"*a ", b"!!python/object:os.system ",
    b"!!binary ", b"!!set ", b"[", b"]", b"{", b"}", b": ", b"- ", b"\t", b"\n", b"---\n",
    b"...\n", b"? ", b"%YAML 1.2\n", b"'", b'"', b"#", b"|", b">", b"\r\n", b"\xef\xbb\xbf",
    b"1e999", b".nan", b".inf", b"-.inf", b"~", b"0x1F", b"0o17", b"1_000", b"yes", b"no",
])


@st.composite
def hostile_texts(draw):
    data = bytearray(_yaml_text(draw(mutated_specs())).encode("utf-8"))
    for _ in range(draw(st.integers(0, 4))):
        op = draw(st.sampled_from(["insert", "delete", "truncate", "wrap"]))
        pos = draw(st.integers(0, len(data)))
        if op == "insert":
            data[pos:pos] = draw(BYTE_EDITS) if draw(st.booleans()) else draw(st.binary(max_size=4))
        elif op == "delete":
            del data[pos:pos + draw(st.integers(1, 6))]
        elif op == "truncate":
            del data[pos:]
        else:
            depth = draw(st.integers(1, 200))
            data = bytearray(b"x: " + b"[" * depth) + data + b"]" * depth
    return bytes(data)


@FUZZ
@given(hostile_texts())
def test_fuzz_yaml_loader(data):
    model = _outcome(lambda: loads_model(data, source="fuzz.yaml"))
    if model is not None:
        _valid_model_behaves(model)


GENERATED = st.one_of(
    st.binary(max_size=64),
    st.text(max_size=64),
    st.integers(1, 3000).map(lambda d: "a: " + "[" * d + "]" * d),
    st.integers(1, 3000).map(lambda d: "a: " + "{b: " * d + "1" + "}" * d),
    st.integers(1, 300).map(lambda d: "".join(" " * i + "k:\n" for i in range(d)) + " " * d + "1"),
    st.integers(1, 12).map(lambda n: "a: &a [x]\n" + "".join(
        f"a{i}: &a{i} [{', '.join(['*a' if i == 0 else f'*a{i - 1}'] * 9)}]\n"
        for i in range(n))),
)


@settings(max_examples=examples(100), deadline=2000, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(GENERATED)
def test_fuzz_not_yaml_nesting_and_alias_bombs(data):
    """Deep nesting and alias bombs are refused quickly (deadline 2 s), never expanded."""
    _outcome(lambda: loads_model(data))


def _cli(argv) -> tuple[int, str]:
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            code = main(argv)
        except SystemExit as exc:  # argparse
            code = exc.code
    return code, err.getvalue()


@settings(max_examples=examples(40), deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(data=hostile_texts(), command=st.sampled_from(["validate", "info", "export", "solve"]))
def test_fuzz_cli(tmp_path, data, command):
    path = tmp_path / "model.yaml"
    path.write_bytes(data)
    extra = {"export": ["--format", "prism"], "solve": ["--max-iter", "100"]}
    code, err = _cli([command, str(path), *extra.get(command, [])])
    # 1 only for a solve whose certified bracket did not close (the message gives it)
    assert code in (0, 2) or (code == 1 and "value bracket did not close" in err), (code, err)
    assert "Traceback" not in err
    for line in err.splitlines():
        assert line.startswith(("adgt: error: ", "adgt: warning: ")), line
    if code == 2:
        assert any(line.startswith("adgt: error: ") for line in err.splitlines())


TWO = str(ROOT / "models" / "two-branches.yaml")


@settings(max_examples=examples(60), deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(command=st.sampled_from(["validate", "info", "info-json", "export", "solve"]),
       robots=st.sampled_from([None, "0", "1", "2", "3", "50", "10000", "1000000", "-2", "x"]),
       ammo=st.sampled_from([None, "0", "1", "2", "1000000000", "-1", "1.5"]),
       discount=st.sampled_from([None, "auto", "1", "0.5", "0", "nan", "inf", "1e-300", "x"]),
       distinguishable=st.booleans())
@example(command="info", robots="10000", ammo=None, discount=None, distinguishable=True)
@example(command="info-json", robots="10000", ammo="1000000000", discount=None,
         distinguishable=True)
@example(command="solve", robots="10000", ammo=None, discount=None, distinguishable=True)
def test_fuzz_cli_options(command, robots, ammo, discount, distinguishable):
    """Hostile option values: a result or a one-line refusal, never a crash or a hang."""
    if command in ("export", "solve") and robots in ("3", "50"):
        robots = "2"  # keep the games that are accepted small enough to run here
    argv = [command.replace("-json", ""), TWO]
    argv += ["--json"] if command == "info-json" else []
    argv += ["--format", "prism"] if command == "export" else []
    argv += ["--max-iter", "100"] if command == "solve" else []
    for flag, value in (("--robots", robots), ("--ammo", ammo), ("--discount", discount)):
        if value is not None:
            argv += [flag, value]
    if distinguishable and command != "validate":
        argv.append("--distinguishable")
    code, err = _cli(argv)
    assert code in (0, 2) or (code == 1 and "value bracket did not close" in err), (code, err)
    assert "Traceback" not in err
    lines = err.splitlines()
    assert all(line.startswith(("adgt: error: ", "adgt: warning: ")) for line in lines), err
    if code == 2:
        assert any(line.startswith("adgt: error: ") for line in lines)


# ---------------------------------------------------------------------- corpus
CORPUS_FILES = sorted(CORPUS.glob("*.yaml"))


def test_corpus_is_not_empty():
    assert len(CORPUS_FILES) >= 8


@pytest.mark.parametrize("path", CORPUS_FILES, ids=lambda p: p.name)
def test_corpus_regression(path):
    first = path.read_bytes().split(b"\n", 1)[0].decode("ascii")
    assert first.startswith("# expect: ")
    expected = first[len("# expect: "):]
    with pytest.raises(adgt.ModelError) as exc:
        adgt.load_model(path)
    _check_problems(exc.value)
    assert expected in str(exc.value)
    code, err = _cli(["validate", str(path)])
    assert code == 2 and "Traceback" not in err
    assert all(line.startswith("adgt: error: ") for line in err.splitlines())


def test_deeply_nested_python_values_are_reported():
    x: list = []
    for _ in range(100_000):
        x = [x]
    spec = copy.deepcopy(BASE)
    spec["name"] = x
    spec["red"] = {"ammo": 1, "moves": {"g1": x}}
    with pytest.raises(adgt.ModelError) as exc:
        adgt.Model.from_dict(spec)
    assert "name: must be a non-empty string, got a deeply nested list" in exc.value.problems
