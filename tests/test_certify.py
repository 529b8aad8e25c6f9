"""The rigorous checks of adgt.certify, against exact rational arithmetic and hand cases."""

from __future__ import annotations

from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import adgt
from adgt import certify

MODELS = Path(__file__).resolve().parents[1] / "models"


def _verify(sol, L=None, U=None):
    return certify.verify_bracket(sol.game, sol.v_lower if L is None else L,
                                  sol.v_upper if U is None else U, sol.red_prob, sol.blue_ptr,
                                  sol.blue_act, sol.blue_prob)


@settings(max_examples=200, deadline=None, derandomize=True)
@given(st.lists(st.floats(1e-300, 1e300), min_size=1, max_size=6),
       st.lists(st.floats(0, 1), min_size=6, max_size=6))
def test_outward_rounding_brackets_the_exact_sum_of_products(values, weights):
    # fl(sum_i w_i v_i): 2n roundings at most (n products, n - 1 additions)
    w = np.array(weights[:len(values)])
    v = np.array(values)
    computed = float(np.sum(w * v))
    exact = sum((Fraction(a) * Fraction(b) for a, b in zip(w.tolist(), v.tolist(),
                                                            strict=True)), Fraction(0))
    n = 2 * len(values)
    assert Fraction(float(certify.round_down(computed, n))) <= exact
    assert exact <= Fraction(float(certify.round_up(computed, n)))


@pytest.mark.parametrize("name", ["two-branches", "mixing-with-waiting", "coordination"])
def test_returned_brackets_are_proved(name):
    sol = adgt.solve(adgt.load_model(MODELS / f"{name}.yaml"))
    assert sol.stage_stats["verified"]
    assert _verify(sol).ok


def test_a_lower_bound_above_the_value_is_refused():
    sol = adgt.solve(adgt.load_model(MODELS / "two-branches.yaml"))
    a, k, p = sol.game.start_state
    L = sol.v_lower.copy()
    L[a, k, p] = sol.v_upper[a, k, p] + 1e-9  # above V*: no red strategy can prove it
    ver = _verify(sol, L=L)
    assert not ver.ok and not ver.lower_ok[a, k, p]
    U = sol.v_upper.copy()
    U[a, k, p] = sol.v_lower[a, k, p] - 1e-9
    ver = _verify(sol, U=U)
    assert not ver.ok and not ver.upper_ok[a, k, p]


def test_non_finite_bounds_are_refused():
    sol = adgt.solve(adgt.load_model(MODELS / "two-branches.yaml"))
    U = sol.v_upper.copy()
    U[sol.game.start_state] = np.nan
    assert "the upper bound is not finite" in _verify(sol, U=U).structure


def test_inflation_repairs_a_rounded_candidate():
    # the exact best-response values of the returned strategies are a candidate that misses by
    # round-off; the lowered/raised values pass and stay on their side of the candidate
    model = adgt.load_model(MODELS / "two-branches.yaml")
    sol = adgt.solve(model, polish=False)
    blue, red = adgt.equilibrium_policies(sol)
    lo = adgt.blue_best_response(sol.game, red).values
    up = adgt.red_best_response(sol.game, blue).values
    L, lok = certify.inflate_lower(sol.game, lo, sol.red_prob)
    U, uok = certify.inflate_upper(sol.game, up, sol.blue_ptr, sol.blue_act, sol.blue_prob)
    assert lok.all() and uok.all()
    assert np.all(lo >= L) and np.all(up <= U)
    assert _verify(sol, L=L, U=U).ok


def test_steps_to_goal_of_the_security_strategy():
    model = adgt.load_model(MODELS / "two-branches.yaml")
    game = adgt.JointStateGraph.from_model(model)
    sec = adgt.security_policy(game)
    H = certify.steps_to_goal(game, sec.ptr, sec.act, sec.prob)
    assert H[game.start_state] == 2.0  # 1 -> 2 or 3 -> 4
    assert np.all(H[:, :, game.terminal] == 0)
