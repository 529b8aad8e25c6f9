"""The polish's record of its own verification, and the final verification's use of it.

``adgt.solve`` does not repeat the check the polish made on exactly the arrays it returned
(:func:`adgt.polish.take_proof`). These tests change the arrays between the polish and the final
verification in every way the record must notice, and check that the bracket returned is then
proved again (an independent :func:`adgt.certify.verify_bracket` of the returned arrays).
"""

from __future__ import annotations

import dataclasses
import pickle
import warnings
from pathlib import Path

import numpy as np
import pytest

import adgt
from adgt import certify, polish, shapley

MODELS = Path(__file__).resolve().parents[1] / "models"
NAME = "mixing-with-waiting.yaml"


def _verify(sol) -> certify.Verification:
    return certify.verify_bracket(sol.game, sol.v_lower, sol.v_upper, sol.red_prob,
                                  sol.blue_ptr, sol.blue_act, sol.blue_prob)


def _same(a, b) -> bool:
    return a.dtype == b.dtype and np.array_equal(a.view(np.uint8), b.view(np.uint8))


@pytest.fixture
def checks(monkeypatch) -> list:
    """Counts the final verification's own calls of verify_bracket."""
    calls: list = []
    real = shapley.verify_bracket

    def counted(*args, **kw):
        calls.append(1)
        return real(*args, **kw)

    monkeypatch.setattr(shapley, "verify_bracket", counted)
    return calls


@pytest.fixture(scope="module")
def polished():
    """A fresh polished result each call (the record is used once)."""
    res0 = adgt.solve(adgt.load_model(MODELS / NAME), polish=False)

    def make():
        out = polish.polish_bracket(res0)
        assert out.polished
        return out

    return make


def test_solve_reuses_the_polish_check_and_returns_the_same_result(checks, monkeypatch):
    model = adgt.load_model(MODELS / NAME)
    sol = adgt.solve(model)
    assert sol.polished and sol.stage_stats["verified"] and sol.converged
    assert checks == []  # the polish's check of these very arrays was used
    assert _verify(sol).ok
    monkeypatch.setattr(shapley, "take_proof", lambda res: None)  # always check again
    ref = adgt.solve(model)
    assert len(checks) == 1
    for name in ("v_lower", "v_upper", "red_prob", "blue_ptr", "blue_act", "blue_prob"):
        assert _same(getattr(sol, name), getattr(ref, name)), name
    assert (sol.gap, sol.converged, sol.stage_stats["verified"]) == (
        ref.gap, ref.converged, ref.stage_stats["verified"])
    if ref.best_response_values is None:
        assert sol.best_response_values is None
    else:
        assert all(_same(a, b) for a, b in zip(sol.best_response_values,
                                               ref.best_response_values, strict=True))


def test_a_bracket_changed_in_place_after_the_polish_is_checked_again(checks, monkeypatch):
    model = adgt.load_model(MODELS / NAME)
    ref = adgt.solve(model)
    s = ref.game.start_state
    real = shapley.polish_bracket

    def tampered(res, **kw):
        out = real(res, **kw)
        out.v_lower[s] = 2.0 * out.v_upper[s] + 1.0  # above the value: not provable
        return out

    monkeypatch.setattr(shapley, "polish_bracket", tampered)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", adgt.ConvergenceWarning)
        sol = adgt.solve(model)
    assert len(checks) >= 1  # the record did not match: checked again
    assert sol.v_lower[s] <= ref.v_upper[s]  # the tampered bound was not returned
    assert _verify(sol).ok == sol.stage_stats["verified"]
    if sol.stage_stats["verified"]:
        assert _verify(sol).ok


def test_the_record_is_of_exactly_the_returned_arrays(polished):
    out = polished()
    assert polish.take_proof(out) is not None and polish.take_proof(out) is None  # once
    # another result object with equal arrays: no record
    out = polished()
    assert polish.take_proof(dataclasses.replace(out, v_lower=out.v_lower.copy())) is None
    assert polish.take_proof(out).ok
    # a result that went through pickling: no record
    out = polished()
    assert polish.take_proof(pickle.loads(pickle.dumps(out))) is None


@pytest.mark.parametrize("change", ["lower one ulp down", "upper", "goal -0.0", "red", "blue",
                                    "blue act"])
def test_any_in_place_change_voids_the_record(polished, change):
    out = polished()
    g = out.game
    s = g.start_state
    if change == "lower one ulp down":  # still a valid bracket, but not what was checked
        out.v_lower[s] = np.nextafter(out.v_lower[s], -np.inf)
    elif change == "upper":
        out.v_upper[s] = np.nextafter(out.v_upper[s], np.inf)
    elif change == "goal -0.0":  # equal as numbers, not bit for bit
        out.v_lower[0, 0, g.terminal] = -0.0
    else:
        arr = {"red": out.red_prob, "blue": out.blue_prob, "blue act": out.blue_act}[change]
        arr.setflags(write=True)  # (the policies freeze their arrays; force a change)
        if change == "blue act":
            arr[-1], arr[0] = arr[0], arr[-1]
        else:
            arr.reshape(-1)[0] = 0.5 * arr.reshape(-1)[0] + 0.25
    assert polish.take_proof(out) is None
