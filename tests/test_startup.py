"""Start-up: small games run the kernels as Python (no numba to load), with the same bits."""

from __future__ import annotations

import hashlib
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

import adgt
from adgt import _jit
from adgt.cli import main
from adgt.generators import random_model

ROOT = Path(__file__).resolve().parents[1]
MODELS = ROOT / "models"
TWO = str(MODELS / "two-branches.yaml")


def _digest(sol: adgt.SolveResult) -> str:
    h = hashlib.sha256()
    for a in (sol.v_lower, sol.v_upper, sol.red_prob, sol.blue_ptr, sol.blue_act,
              sol.blue_prob, *(sol.best_response_values or ())):
        h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()


def _games() -> dict:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", adgt.ModelWarning)
        return {
            "two-branches": adgt.load_model(TWO),
            "coordination": adgt.load_model(MODELS / "coordination.yaml"),
            "bridge-and-road": adgt.load_model(MODELS / "bridge-and-road.yaml"),
            "random-2-robots": random_model(5, seed=2, robots=2, ammo=2),
            "free-wait": random_model(4, seed=1, robots=1, ammo=1).with_(
                wait_cost=0, discount=1 - 1e-12),
            "near-zero-wait": adgt.load_model(TWO).with_(wait_cost=1e-12),
        }


GAMES = _games()


@pytest.fixture(autouse=True)
def _compiled_loaded():
    # outside python_kernels() the kernels are then the compiled ones (numba is loaded)
    import numba  # noqa: F401

    assert not _jit.interpreting()


def _solve(model, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return adgt.solve(model, **kw)


def _check(sol):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", adgt.ModelWarning)  # the free-wait games' goal
        return adgt.check_equilibrium(sol)


@pytest.mark.parametrize("polish", [None, "full"])
@pytest.mark.parametrize("name", list(GAMES))
def test_python_kernels_give_the_compiled_bits(name, polish):
    model = GAMES[name]
    compiled = _solve(model, polish=polish)
    with _jit.python_kernels():
        assert _jit.interpreting()
        python = _solve(model, polish=polish)
        check_py = _check(python)
    assert _digest(python) == _digest(compiled)
    assert python.interval() == compiled.interval() and python.gap == compiled.gap
    assert python.converged == compiled.converged
    check = _check(compiled)
    assert (check_py.exploitability, check_py.goal_probability) == (
        check.exploitability, check.goal_probability)


def test_python_kernels_give_the_compiled_best_responses_and_build():
    model = GAMES["random-2-robots"]
    game = adgt.JointStateGraph.from_model(model)
    sol = _solve(model, game=game, polish=False)
    blue, red = adgt.equilibrium_policies(sol)
    with _jit.python_kernels():
        game_py = adgt.JointStateGraph.from_model(model)
        rbr_py = adgt.red_best_response(game, blue)
        bbr_py = adgt.blue_best_response(game, red)
    for field in ("act_ptr", "act_next", "act_cost", "positions"):
        assert np.array_equal(getattr(game_py, field), getattr(game, field)), field
    rbr, bbr = adgt.red_best_response(game, blue), adgt.blue_best_response(game, red)
    assert np.array_equal(rbr_py.values, rbr.values)
    assert np.array_equal(bbr_py.values, bbr.values)


def test_small_solve_region_is_python_only_before_numba(monkeypatch):
    # numba already loaded (this process): a small solve uses the compiled kernels
    with _jit.interpreted(10) as python:
        assert not python and not _jit.interpreting()
    monkeypatch.delitem(sys.modules, "numba")
    monkeypatch.setattr(_jit, "_spent", 0.0)
    with _jit.interpreted(10) as python:
        assert python and _jit.interpreting()
        with _jit.interpreted(10**12) as inner:  # nested: as the outer region
            assert inner
    assert not _jit.interpreting()
    with _jit.interpreted(_jit.PYTHON_WORK + 1) as python:
        assert not python
    monkeypatch.setattr(_jit, "_spent", _jit.PYTHON_BUDGET_S)  # the budget is spent
    with _jit.interpreted(10) as python:
        assert not python


def _fresh_without_numba_or_scipy(code: str) -> str:
    """Run ``code`` in a fresh interpreter, then check that it loaded neither numba nor
    scipy; returns its standard output."""
    code += ("\nimport sys\n"
             "assert 'numba' not in sys.modules, 'numba loaded'\n"
             "assert 'scipy' not in sys.modules, 'scipy loaded'\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          cwd=ROOT, timeout=300)
    assert proc.returncode == 0, proc.stderr
    return proc.stdout


def test_fresh_cli_solve_of_a_small_model_never_loads_numba_or_scipy():
    out = _fresh_without_numba_or_scipy("import adgt.cli\n"
                                        f"rc = adgt.cli.main(['solve', {TWO!r}])\n"
                                        "assert rc == 0, rc")
    assert "exploitability:" in out


def test_fresh_library_solve_and_check_of_a_small_model_never_load_numba_or_scipy():
    _fresh_without_numba_or_scipy(
        "import adgt\n"
        f"sol = adgt.solve(adgt.load_model({TWO!r}))\n"
        "check = adgt.check_equilibrium(sol)\n"
        "assert abs(adgt.exploitability(sol) - check.exploitability) < 1e-9\n"
        "assert adgt.evaluate(sol.game, *adgt.equilibrium_policies(sol)).value() > 0")


def test_ctrl_c_while_the_parser_loads_is_an_interruption(monkeypatch, capsys):
    import adgt.cli as cli

    def interrupted(*_a, **_k):
        raise KeyboardInterrupt

    monkeypatch.setattr(cli, "_build_parser", interrupted)
    assert main(["solve", TWO]) == 130
    err = capsys.readouterr().err
    assert err == "adgt: interrupted\n"


def test_ctrl_c_while_the_model_loads_is_an_interruption(monkeypatch, capsys):
    import adgt.scenario

    def interrupted(*_a, **_k):
        raise KeyboardInterrupt

    monkeypatch.setattr(adgt.scenario, "load_model", interrupted)
    assert main(["solve", TWO]) == 130
    assert capsys.readouterr().err == "adgt: interrupted\n"
