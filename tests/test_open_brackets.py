"""Brackets that stay open say why and what to do; the discount is printed exactly."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest

import adgt
from adgt.cli import main
from adgt.generators import random_model
from adgt.shapley import ill_conditioning

MODELS = Path(__file__).resolve().parents[1] / "models"
TWO = MODELS / "two-branches.yaml"


def _solve(model, **kw):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sol = adgt.solve(model, **kw)
    return sol, [w for w in caught if issubclass(w.category, adgt.ConvergenceWarning)]


def test_gamma_one_near_zero_wait_is_proved_and_says_why():
    model = adgt.load_model(TWO).with_(wait_cost=1e-9, discount=1)
    sol, caught = _solve(model)
    lo, up = sol.interval()  # (containment of the exact value: tests/test_numerics.py)
    assert sol.stage_stats["verified"] and 6.0000 < lo <= up < 6.0001
    if sol.converged:  # closing is what is asked; otherwise the message must say why
        return
    (w,) = caught
    text = str(w.message)
    assert "ill-conditioned for double precision" in text and "1e-09" in text
    assert "rescale or merge the smallest weights" in text and "tol of at least" in text
    assert sol.stage_stats["open_reason"] in text


def test_extreme_weight_ratio_is_proved_and_says_why():
    model = random_model(5, seed=4, weights=(1e-9, 1, 1e9, 3e-9, 2e9), num_graphs=3, ammo=2)
    sol, caught = _solve(model)
    assert sol.stage_stats["verified"]
    assert np.all(sol.v_lower <= sol.v_upper)
    if not sol.converged:
        assert "ratio" in sol.stage_stats["open_reason"]
        assert "ill-conditioned" in str(caught[-1].message)


def test_well_conditioned_games_give_no_reason():
    sol, _ = _solve(adgt.load_model(TWO), max_iter=1, polish=False)
    assert not sol.converged and ill_conditioning(sol) is None
    assert "open_reason" not in sol.stage_stats


def test_cli_says_why_the_bracket_stayed_open(capsys):
    rc = main(["solve", str(TWO), "--discount", "1", "--no-check"])
    out, err = capsys.readouterr()
    if rc == 0:  # it closed
        return
    assert rc == 1
    assert "adgt: error: the game is ill-conditioned for double precision" in err


@pytest.mark.parametrize("gamma", [1 - 1e-12, 0.999999999, 1.0])
def test_solve_prints_the_discount_exactly(gamma, capsys):
    main(["solve", str(TWO), "--discount", repr(gamma), "--no-check", "--tol", "1e-6"])
    out = capsys.readouterr().out
    assert f"discount:        {gamma!r}\n" in out
