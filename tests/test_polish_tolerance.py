"""The polish does the work the tolerance asks; ``polish="full"`` (``--tight``) the rest."""

from __future__ import annotations

import hashlib
import json
import warnings
from pathlib import Path

import numpy as np
import pytest

import adgt
from adgt._brackets import relative_gap, value_floor
from adgt.cli import main
from adgt.generators import random_model

MODELS = Path(__file__).resolve().parents[1] / "models"

#: sha256 (first 16 hex digits) of the tight bracket and the strategies (clipped and
#: renormalised, as the certificate checks them) that ``polish="full"`` returns: a regression
#: pin, bit for bit (the arrays hashed: v_lower, v_upper, red_prob, blue_ptr, blue_act,
#: blue_prob).
FULL_DIGESTS = {
    "two-branches": "10301802a570f799",
    "coordination": "3dcae52da7f9faa7",
    "mixing-with-waiting": "46abe397d4cac58d",
    "bridge-and-road": "6a77afa05a068acc",
}


def _digest(sol: adgt.SolveResult) -> str:
    h = hashlib.sha256()
    for a in (sol.v_lower, sol.v_upper, sol.red_prob, sol.blue_ptr, sol.blue_act,
              sol.blue_prob):
        h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()[:16]


def _model(name: str) -> adgt.Model:
    return adgt.load_model(MODELS / f"{name}.yaml")


@pytest.mark.parametrize("name", list(FULL_DIGESTS))
def test_full_polish_is_the_tight_bracket_bit_for_bit(name):
    assert _digest(adgt.solve(_model(name), polish="full")) == FULL_DIGESTS[name]


def test_full_polish_of_a_random_game_bit_for_bit():
    sol = adgt.solve(random_model(6, seed=3, robots=2, ammo=2), polish="full")
    assert _digest(sol) == "4be762e62d6951dc"


@pytest.mark.parametrize("name", ["mixing-with-waiting", "bridge-and-road", "random"])
def test_default_meets_tol_and_overlaps_the_tight_bracket(name):
    model = (random_model(6, seed=3, robots=2, ammo=2) if name == "random" else _model(name))
    sol = adgt.solve(model)
    tight = adgt.solve(model, polish="full")
    assert sol.converged and sol.stage_stats["verified"]
    gaps = relative_gap(sol.v_lower, sol.v_upper, value_floor(model))
    assert gaps.max() <= sol.tol
    # both contain V*, so they intersect at every state; the tight one is narrower
    assert np.all(sol.v_lower <= tight.v_upper) and np.all(tight.v_lower <= sol.v_upper)
    assert (np.max(tight.v_upper - tight.v_lower) <= np.max(sol.v_upper - sol.v_lower))
    # the returned strategies' own best responses were computed (their exploitability)
    assert sol.best_response_values is not None
    assert sol.stage_stats.get("polish_rounds", 0) <= 1
    x = adgt.exploitability(sol)
    lo, up = sol.interval()
    assert 0.0 <= x <= up - lo


def test_default_polish_does_less_work_than_full():
    model = random_model(6, seed=3, robots=2, ammo=2)
    calls = {"tol": 0, "full": 0}
    import adgt.polish as polish

    real = polish._best_responses
    for mode in calls:
        def spy(*a, _mode=mode, **kw):
            calls[_mode] += 1
            return real(*a, **kw)

        polish._best_responses = spy
        try:
            adgt.solve(model, polish=None if mode == "tol" else mode)
        finally:
            polish._best_responses = real
    assert calls["tol"] == 1 < calls["full"]


@pytest.mark.parametrize("bad", ["fast", "FULL", 1, 0.5])
def test_bad_polish_mode_is_an_option_error(bad):
    with pytest.raises(adgt.OptionError, match="polish: expected"):
        adgt.solve(_model("coordination"), polish=bad)


def test_cli_tight_is_the_full_polish(capsys):
    path = str(MODELS / "bridge-and-road.yaml")
    assert main(["solve", path, "--json", "--no-check"]) == 0
    default = capsys.readouterr().out
    assert main(["solve", path, "--json", "--no-check", "--tight"]) == 0
    tight = capsys.readouterr().out
    lo, up = json.loads(tight)["value_interval"]
    ref = adgt.solve(_model("bridge-and-road"), polish="full").interval()
    assert (lo, up) == ref
    dlo, dup = json.loads(default)["value_interval"]
    # both contain the value; the default stopped at --tol (its own best responses can be
    # tighter than the full polish's at some states, so only the overlap is certain)
    assert dlo <= up and lo <= dup and (dlo, dup) != (lo, up)


def test_cli_tight_and_no_polish_exclude_each_other(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["solve", str(MODELS / "coordination.yaml"), "--tight", "--no-polish"])
    assert exc.value.code == 2
    assert "not allowed with argument" in capsys.readouterr().err


def test_stalled_value_iteration_stops_strategy_iteration_at_tol():
    # gamma ~ 1 with near-zero wait: value iteration hands over to strategy iteration
    model = _model("two-branches").with_(wait_cost=1e-12)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", adgt.ModelWarning)
        sol = adgt.solve(model, tol=1e-6)
        tight = adgt.solve(model, tol=1e-6, polish="full")
    assert sol.converged and tight.converged
    assert sol.gap <= 1e-6
    assert np.all(sol.v_lower <= tight.v_upper) and np.all(tight.v_lower <= sol.v_upper)
