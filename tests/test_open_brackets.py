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


def test_gamma_one_near_zero_wait_closes():
    # (containment of the exact value: tests/test_exact_oracle.py)
    model = adgt.load_model(TWO).with_(wait_cost=1e-9, discount=1)
    sol, caught = _solve(model)
    lo, up = sol.interval()
    assert sol.converged and not caught and 6.0000 < lo <= up < 6.0001
    assert up - lo <= sol.tol * up


EXTREME = (1e-9, 1, 1e9, 3e-9, 2e9)


def test_extreme_weight_ratio_closes():
    # a step of 3e-9 next to values of 1e9: widening by the cost's share of the deficit
    # lost 1e10, and a stage game tied to the last bits mixed in a move red exploits
    model = random_model(4, seed=4, weights=EXTREME, num_graphs=3, ammo=2)
    sol, caught = _solve(model)
    assert sol.converged and not caught, sol.interval()
    assert sol.stage_stats["verified"] and np.all(sol.v_lower <= sol.v_upper)


@pytest.mark.slow
def test_extreme_weight_ratios_close_or_say_why():
    # (every bracket contains the exact value: tests/test_exact_oracle.py)
    closed = 0
    for n in (4, 5, 6):
        for seed in range(5):
            model = random_model(n, seed=seed, weights=EXTREME, num_graphs=3, ammo=2)
            sol, caught = _solve(model)
            assert sol.stage_stats["verified"] and np.all(sol.v_lower <= sol.v_upper)
            if sol.converged:
                closed += 1
                continue
            why = sol.stage_stats["open_reason"]
            assert "ill-conditioned" in why and "ratio" in why and why in str(caught[-1].message)
    assert closed >= 10


def test_well_conditioned_games_give_no_reason():
    sol, _ = _solve(adgt.load_model(TWO), max_iter=1, polish=False)
    assert not sol.converged and ill_conditioning(sol) is None
    assert "open_reason" not in sol.stage_stats


def test_cli_says_why_the_bracket_stayed_open(capsys, tmp_path):
    # blue cycles between two positions at 1e-9 a step (cheaper than waiting) for 1e9 steps:
    # a proved bound there needs ~u / (1 - gamma) = 1.1e-7 relative, above the default tol
    path = tmp_path / "extreme.yaml"
    adgt.dump_model(random_model(6, seed=1, weights=EXTREME, num_graphs=3, ammo=2), path)
    rc = main(["solve", str(path), "--no-check"])
    out, err = capsys.readouterr()
    assert rc == 1
    assert "adgt: error: the game is ill-conditioned for double precision" in err


@pytest.mark.parametrize("gamma", [1 - 1e-12, 0.999999999, 1.0])
def test_solve_prints_the_discount_exactly(gamma, capsys):
    main(["solve", str(TWO), "--discount", repr(gamma), "--no-check", "--tol", "1e-6"])
    out = capsys.readouterr().out
    assert f"discount:        {gamma!r}\n" in out
