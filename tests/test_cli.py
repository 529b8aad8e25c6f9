"""The CLI as a new user meets it: exit codes, one-line errors, the JSON contract."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from adgt.cli import main
from conftest import MODELS

TWO = str(MODELS / "two-branches.yaml")


def test_solve_json_contract(capsys):
    assert main(["solve", TWO, "--json"]) == 0
    out = capsys.readouterr().out
    data = json.loads(out)  # exactly one JSON object
    for key in ("model", "discount", "robots", "start", "value", "value_per_robot",
                "value_interval", "bounds", "policy", "solver"):
        assert key in data
    assert data["model"] == "two-branches"
    assert data["start"] == {"positions": [1], "graph": "g1", "ammo": 1}
    lo, up = data["value_interval"]
    assert lo <= data["value"] <= up
    assert data["value"] == pytest.approx(7.5, abs=1e-7)
    assert data["bounds"]["upper"] == pytest.approx(9.0)
    assert data["bounds"]["lower"] == pytest.approx(6.0, abs=1e-7)
    blue = {tuple(map(tuple, e["moves"])): e["probability"] for e in data["policy"]["blue"]}
    assert blue == pytest.approx({((1, 2),): 0.5, ((1, 3),): 0.5}, abs=1e-7)
    assert {e["graph"] for e in data["policy"]["red"]} == {"g1", "g2"}
    assert set(data["solver"]) >= {"method", "backend", "iterations", "seconds"}


def test_solve_overrides(capsys):
    assert main(["solve", TWO, "--json", "--robots", "2", "--discount", "1", "--ammo", "0",
                 "--method", "full", "--solver", "highs"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["robots"] == 2 and data["discount"] == 1.0
    assert data["start"]["ammo"] == 0
    # no ammo: both robots take the cheapest path on g1 (1->3->4 = 6 each)
    assert data["value"] == pytest.approx(12.0)
    assert data["value_per_robot"] == pytest.approx(6.0)
    assert all(len(e["moves"]) == 2 for e in data["policy"]["blue"])


def test_solve_text_summary(capsys):
    assert main(["solve", TWO]) == 0
    out = capsys.readouterr().out
    assert "value:" in out and "certified:" in out and "blue strategy" in out


def test_unconverged_exits_1(capsys):
    assert main(["solve", TWO, "--max-iter", "1", "--method", "full", "--ammo", "3",
                 "--no-polish"]) == 1
    err = capsys.readouterr().err
    assert "did not close" in err and "[" in err


@pytest.mark.parametrize(("argv", "match"), [
    (["solve", "missing.yaml"], "missing.yaml: file: no such file"),
    (["solve", TWO, "--discount", "1.5"], "discount: must be 'auto' or a number in (0, 1]"),
    (["solve", TWO, "--robots", "0"], "robots: must be an integer >= 1"),
    (["solve", TWO, "--solver", "nope"], "invalid choice"),
    (["validate", str(MODELS)], "is a directory"),
])
def test_errors_are_one_line_exit_2(capsys, argv, match):
    with pytest.raises(SystemExit) if "invalid choice" in match else _nullctx() as exc:
        code = main(argv)
    if exc is not None and getattr(exc, "value", None) is not None:
        code = exc.value.code
    err = capsys.readouterr().err
    assert code == 2
    assert match in err
    assert "Traceback" not in err


class _nullctx:
    def __enter__(self):
        return None

    def __exit__(self, *a):
        return False


def test_validate_bad_model_lists_every_problem(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: x\ngoal: 3\ngraphs: [a]\nedges:\n"
                   "  - {from: 1, to: 2, weights: [1, 2]}\n"
                   "  - {from: 2, to: 3, weights: [-1]}\n"
                   "red: {ammo: -1, mvoes: complete}\nstart: {positions: [9]}\n")
    assert main(["validate", str(bad)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert any("edges[0].weights: expected 1 weights" in line for line in err)
    assert any("edges[1].weights[0]: negative weight" in line for line in err)
    assert any("red.mvoes: unknown key (did you mean 'moves'?)" in line for line in err)
    assert any("red.ammo: must be an integer >= 0" in line for line in err)
    assert any("start.positions[0]: unknown node 9" in line for line in err)
    assert all(line.startswith("adgt: error: ") for line in err)


def test_console_script_runs():
    proc = subprocess.run([sys.executable, "-m", "adgt.cli", "validate", TWO],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert "valid model 'two-branches'" in proc.stdout


def test_solver_option_defaults_come_from_the_library():
    """The CLI reads --method/--solver/--tol/--max-iter defaults from adgt.solve."""
    import inspect

    import adgt
    from adgt.cli import build_parser
    from adgt.explorer import page_data
    from adgt.generators import random_model
    from adgt.simulation import DEFAULT_MAX_STEPS

    sig = inspect.signature(adgt.solve).parameters
    parser = build_parser()
    for cmd in ("solve", "evaluate", "simulate", "draw", "report", "sensitivity"):
        args = parser.parse_args([cmd, TWO] + (["--seed", "0"] if cmd == "simulate" else [])
                                 + (["--out", "x.png"] if cmd in ("draw",) else [])
                                 + (["--out", "x.html"] if cmd == "report" else []))
        assert args.method == sig["method"].default
        assert args.solver == sig["solver"].default
        assert args.tol == sig["tol"].default
        assert args.max_iter == sig["max_iter"].default
    assert parser.parse_args(["simulate", TWO, "--seed", "0"]).max_steps == DEFAULT_MAX_STEPS
    rep = parser.parse_args(["report", TWO, "--out", "x.html"])
    page = inspect.signature(page_data).parameters
    assert rep.seeds == list(page["seeds"].default)
    assert rep.max_steps == page["max_steps"].default
    rnd = parser.parse_args(["random", "--nodes", "5"])
    gen = inspect.signature(random_model).parameters
    assert rnd.edge_probability == gen["edge_probability"].default
    assert rnd.weights == list(gen["weights"].default)


def test_solve_json_keys_are_to_dict(capsys):
    """``adgt solve --json`` prints SolveResult.to_dict() plus the check's two keys."""
    import adgt

    assert main(["solve", TWO, "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    want = adgt.solve(adgt.load_model(TWO)).to_dict()
    assert set(data) == set(want) | {"exploitability", "goal_probability"}
    assert main(["solve", TWO, "--json", "--no-check"]) == 0
    assert set(json.loads(capsys.readouterr().out)) == set(want)


@pytest.mark.slow
@pytest.mark.parametrize(("solver", "pool"), [("exact", None),
                                              ("highs", "ProcessPoolExecutor")])
def test_workers_use_threads_for_the_exact_backend_and_processes_for_cvxpy(
        solver, pool, capsys, monkeypatch):
    # exact: solve's own threads (workers=N, no executor); cvxpy: a process pool for the
    # sub-games (they hold the GIL) and threads for the build
    import functools

    import adgt.shapley as shapley_mod

    calls = []
    real = shapley_mod.solve

    @functools.wraps(real)  # (the CLI reads the library's defaults from the signature)
    def spy(*args, **kw):
        calls.append((type(kw.get("executor")).__name__ if kw.get("executor") else None,
                      kw.get("workers")))
        return real(*args, **kw)

    monkeypatch.setattr(shapley_mod, "solve", spy)
    args = ["solve", TWO, "--json", "--robots", "2", "--ammo", "2", "--solver", solver]
    assert main(args) == 0
    serial = json.loads(capsys.readouterr().out)
    assert main(args + ["--workers", "2"]) == 0
    par = json.loads(capsys.readouterr().out)
    assert calls == [(None, 1), (pool, 2)]
    assert par["value_interval"] == serial["value_interval"]  # the same doubles
    assert par["policy"] == serial["policy"]

