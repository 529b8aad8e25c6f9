"""The game in which blue does not know red's ammo (adgt.bayes): proved, closed brackets.

Against the exact sequence-form oracle (tests/bayes_oracle.py, built from the model dict
alone), the hand-solved game V(q) = 2 + min(10q, 10/3), and the theorems: the value lies
between the prior-weighted full-information values and the most capable red's, it is concave
in the prior and grows with ammo, a single type is the full-information game, and the
mis-specification table's diagonal is the full-information values.
"""

from __future__ import annotations

import json
import subprocess
import sys
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest

import adgt
from adgt.bayes import BayesResult
from adgt.bayes.misspecification import misspecification_table

sys.path.insert(0, str(Path(__file__).parent))
import bayes_games  # noqa: E402
import bayes_oracle  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
HAND = ROOT / "models" / "unknown-ammo.yaml"


def closed(r: BayesResult) -> bool:
    lo, up = r.interval()
    return r.converged and up - lo <= r.tol * max(up, 1.0)


def contains(r: BayesResult, value: Fraction) -> bool:
    lo, up = r.interval()
    return Fraction(lo) <= value <= Fraction(up)


def hand(q: float) -> adgt.Model:
    spec = bayes_oracle.load_spec(HAND)
    return adgt.Model.from_dict(bayes_games.with_prior(spec, [1 - q, q]))


@pytest.mark.parametrize("q", [0.1, 0.25, 1 / 3, 0.5, 0.9])
def test_hand_solved_game(q):
    r = adgt.solve(hand(q))
    assert isinstance(r, BayesResult)
    exact = 2 + min(10 * Fraction(q), Fraction(10, 3))
    assert contains(r, exact) and closed(r)
    fi = r.full_information()
    assert Fraction(fi[0]["value_interval"][0]) <= 2 <= Fraction(fi[0]["value_interval"][1])
    lo, up = fi[1]["value_interval"]
    assert Fraction(lo) <= Fraction(16, 3) <= Fraction(up)


def test_hand_solved_quantities():
    r = adgt.solve(adgt.load_model(HAND))  # q = 1/4: V = 9/2
    voi, prem = r.value_of_information(), r.worst_type_premium()
    assert Fraction(voi[0]) <= Fraction(5, 3) <= Fraction(voi[1])
    assert Fraction(prem[0]) <= Fraction(5, 6) <= Fraction(prem[1])
    check = r.check()
    assert check["exact"]
    # blue's returned strategy costs the value against red's best replies, over the prior
    assert check["expected"] == pytest.approx(4.5, abs=1e-12)


@pytest.mark.parametrize("spec", bayes_games.family()[:8], ids=lambda s: s["name"])
def test_oracle_family_fast(spec):
    _check_against_oracle(spec)


@pytest.mark.slow
@pytest.mark.parametrize("spec", bayes_games.family()[8:], ids=lambda s: s["name"])
def test_oracle_family(spec):
    _check_against_oracle(spec)


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(6))
def test_oracle_more_seeds(seed):
    for robots, graphs, types, moves in [(1, 3, 3, "chain"), (2, 2, 3, "complete")]:
        _check_against_oracle(bayes_games.random_typed_spec(
            100 + seed, robots=robots, graphs=graphs, types=types, moves=moves))


def _check_against_oracle(spec):
    r = adgt.solve(adgt.Model.from_dict(spec))
    assert contains(r, bayes_oracle.sequence_form_value(spec)) and closed(r)
    exact = bayes_oracle.full_information_values(spec)
    for f in r.full_information():
        lo, up = f["value_interval"]
        assert Fraction(lo) <= exact[f["type"]] <= Fraction(up)


def typed_random(seed: int, ammo: tuple[int, ...], probs: tuple[float, ...], *,
                 robots: int = 1, discount="auto") -> adgt.Model:
    """A random cyclic model (waiting included) with red's ammo made private."""
    m = adgt.random_model(6, seed=seed, num_graphs=2, ammo=max(ammo), robots=robots,
                          discount=discount)
    spec = dict(m.spec)
    spec["red"] = {"moves": spec["red"]["moves"],
                   "types": [{"name": f"ammo{a}", "probability": p, "ammo": a}
                             for a, p in zip(ammo, probs, strict=False)]}
    return adgt.Model.from_dict(spec)


@pytest.mark.parametrize("seed", [0, 3, 4, 9])
def test_invariants_on_cyclic_models(seed):
    m = typed_random(seed, (0, 2), (0.5, 0.5))
    assert m.spec.get("wait_cost") is not None
    r = adgt.solve(m)
    lo, up = r.interval()
    assert closed(r)
    fi = r.full_information()
    weighted_lo = sum(f["probability"] * f["value_interval"][0] for f in fi)
    top = max(fi, key=lambda f: f["value_interval"][1])["value_interval"]
    # sum_b V_theta <= V <= V_theta_max: the brackets must allow it
    assert weighted_lo <= up * (1 + 1e-12) and lo <= top[1] * (1 + 1e-12)
    voi, prem = r.value_of_information(), r.worst_type_premium()
    assert 0 <= voi[0] <= voi[1] and 0 <= prem[0] <= prem[1]


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 4, 12])
def test_concave_in_the_prior(seed):
    qs = [0.0, 0.25, 0.5, 0.75, 1.0]
    brackets = [adgt.solve(typed_random(seed, (0, 2), (1 - q, q)) if 0 < q < 1 else
                           typed_random(seed, (2,) if q == 1 else (0,), (1.0,))).interval()
                for q in qs]
    for i in range(1, len(qs) - 1):  # V(mid) >= the average of its neighbours
        avg_lo = 0.5 * (brackets[i - 1][0] + brackets[i + 1][0])
        assert brackets[i][1] >= avg_lo * (1 - 1e-12)


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 9])
def test_value_grows_with_ammo(seed):
    low = adgt.solve(typed_random(seed, (0, 1), (0.5, 0.5))).interval()
    high = adgt.solve(typed_random(seed, (0, 2), (0.5, 0.5))).interval()
    assert high[1] >= low[0] * (1 - 1e-12)


@pytest.mark.parametrize("seed", [0, 4])
def test_single_type_is_the_full_information_game(seed):
    m = typed_random(seed, (2,), (1.0,))
    r = adgt.solve(m)
    full = adgt.solve(m.type_model(0))
    assert r.interval() == full.interval()
    pg, b = r.public, np.ones(1)
    for c in range(3):  # every public state: the bracket of the full game at ammo 2 - c
        for k in range(pg.num_graphs):
            for p in range(pg.num_positions):
                up, _ = r.bounds.upper(c, k, p, b)
                lo = r.bounds.lower(c, k, p, b)
                assert (lo, up) == (full.v_lower[2 - c, k, p], full.v_upper[2 - c, k, p])


def test_misspecification_diagonal_is_the_full_information_value():
    m = typed_random(4, (0, 1, 2), (0.2, 0.3, 0.5))
    table = misspecification_table(m)
    assert len(table) == 9
    for e in table:
        lo, up = e["equilibrium_value"]
        if e["assumed"] == e["true"]:
            assert lo - 1e-9 * up <= e["cost"] <= up + 1e-9 * up
        else:  # no assumption beats the equilibrium of the true type
            assert e["cost"] >= lo * (1 - 1e-12)


def test_misspecification_for_plain_models():
    m = adgt.load_model(ROOT / "models" / "two-branches.yaml")
    table = misspecification_table(m, assumed=[0, m.ammo], true=[m.ammo])
    assert [e["assumed"] for e in table] == [0, m.ammo]
    assert table[0]["cost"] >= table[1]["cost"] - 1e-9


@pytest.mark.parametrize("backend", ["clarabel", "highs"])
def test_cvxpy_backends_agree(backend):
    spec = bayes_games.family()[0]
    r = adgt.solve(hand(0.25), solver=backend)
    assert contains(r, Fraction(9, 2)) and closed(r)
    r = adgt.solve(adgt.Model.from_dict(spec), solver=backend)
    assert contains(r, bayes_oracle.sequence_form_value(spec))


@pytest.mark.parametrize(("red", "message"), [
    ({"types": [{"name": "a", "probability": 0.5, "ammo": 0}]},
     "red.types: the probabilities must sum to 1"),
    ({"ammo": 1, "types": [{"name": "a", "probability": 1.0, "ammo": 0}]},
     "red.ammo: give either red.ammo or red.types"),
    ({"types": [{"name": "a", "probability": 0, "ammo": 0}]},
     "red.types[0].probability: must be a number > 0"),
    ({"types": [{"name": "a", "probability": 1.0, "ammo": -1}]},
     "red.types[0].ammo: must be an integer >= 0"),
    ({"types": [{"name": "a", "probability": 1.0}]}, "red.types[0].ammo: required key"),
    ({"types": [{"name": "a", "probability": 1.0, "ammo": 0, "moves": {"x": ["calm"]}}]},
     "red.types[0].moves.x: unknown graph"),
    ({"types": []}, "red.types: expected a non-empty list"),
])
def test_bad_types_are_one_line_errors(red, message):
    spec = bayes_oracle.load_spec(HAND)
    spec["red"] = red
    with pytest.raises(adgt.ModelError) as err:
        adgt.Model.from_dict(spec)
    assert message in str(err.value)


def test_sum_within_tolerance_is_accepted():
    spec = bayes_games.with_prior(bayes_oracle.load_spec(HAND), [0.75, 0.25 + 5e-10])
    assert adgt.Model.from_dict(spec).is_typed


def test_cli_json(tmp_path):
    out = subprocess.run([sys.executable, "-m", "adgt.cli", "solve", str(HAND), "--json"],
                         capture_output=True, text=True, cwd=ROOT, check=True)
    d = json.loads(out.stdout)
    lo, up = d["value_interval"]
    assert Fraction(lo) <= Fraction(9, 2) <= Fraction(up) and d["converged"]
    assert [f["type"] for f in d["full_information"]] == ["unarmed", "armed"]
    assert d["value_of_information"]["lower"] <= 5 / 3 <= d["value_of_information"]["upper"]
    assert {"lower", "upper"} <= set(d["worst_type_premium"])
    assert d["red_best_reply"]["exact"] is True


def test_cli_assume_ammo(tmp_path):
    out = subprocess.run([sys.executable, "-m", "adgt.cli", "evaluate", str(HAND),
                          "--assume-ammo", "all", "--json"],
                         capture_output=True, text=True, cwd=ROOT, check=True)
    d = json.loads(out.stdout)
    cost = {(e["assumed"], e["true"]): e["cost"] for e in d["table"]}
    assert cost[("unarmed", "armed")] == pytest.approx(12) and \
        cost[("armed", "unarmed")] == pytest.approx(16 / 3)
    assert d["best_assumption"] == {"assumed": "unarmed", "expected": pytest.approx(4.5)}
    bad = subprocess.run([sys.executable, "-m", "adgt.cli", "evaluate", str(HAND),
                          "--assume-ammo", "7"], capture_output=True, text=True, cwd=ROOT)
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1
    assert "--assume-ammo: no type has ammo 7" in bad.stderr


@pytest.mark.parametrize("argv", [
    ["sensitivity", str(HAND)],
    ["evaluate", str(HAND)],
    ["export", str(HAND), "--format", "prism"],
    ["export", str(HAND), "--format", "json"],
    ["draw", str(HAND), "--what", "policy", "--out", "x.png"],
])
def test_full_information_commands_refuse_typed_models(argv, tmp_path):
    out = subprocess.run([sys.executable, "-m", "adgt.cli", *argv], capture_output=True,
                         text=True, cwd=tmp_path)
    assert out.returncode == 2 and out.stderr.count("\n") == 1, out.stderr
    assert f"adgt: error: {argv[0]}: the model has red.types" in out.stderr


def test_validate_names_the_types():
    out = subprocess.run([sys.executable, "-m", "adgt.cli", "validate", str(HAND)],
                         capture_output=True, text=True, cwd=ROOT, check=True)
    assert "red's types unarmed (ammo 0, p 0.75), armed (ammo 1, p 0.25)" in out.stdout


def test_library_sensitivity_refuses_typed_results():
    with pytest.raises(adgt.OptionError, match="sensitivity: the model has red.types"):
        adgt.sensitivity(adgt.solve(adgt.load_model(HAND)))
