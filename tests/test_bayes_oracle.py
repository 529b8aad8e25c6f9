"""The sequence-form oracle of the incomplete-information game, on its own (no adgt solver).

The hand-solved game of ``models/unknown-ammo.yaml`` at several priors and discounts; the
one-type values against an independent full-information backward induction written here
(exact matrix games by support enumeration); and, on the seeded random family of
``tests/bayes_games.py``, exactness, speed, concavity in the prior, the bounds
sum_theta b(theta) V_theta <= V <= max_theta V_theta, and the value growing with ammo.
"""

from __future__ import annotations

import itertools
import time
from collections import defaultdict
from fractions import Fraction
from functools import cache
from pathlib import Path

import bayes_oracle
import pytest
from bayes_games import PRIORS, family, random_typed_spec, with_prior
from bayes_oracle import (
    full_information_values,
    load_spec,
    sequence_form_value,
    solve_sequence_form,
)

ROOT = Path(__file__).resolve().parents[1]
HAND = load_spec(ROOT / "models" / "unknown-ammo.yaml")
FAMILY = family()


@cache
def _family_value(name: str) -> Fraction:
    return sequence_form_value(next(s for s in FAMILY if s["name"] == name))


@cache
def _family_fi(name: str) -> dict[str, Fraction]:
    return full_information_values(next(s for s in FAMILY if s["name"] == name))


def _ids(specs: list[dict]) -> list[str]:
    return [s["name"] for s in specs]


def _one_type(spec: dict, i: int) -> dict:
    t = spec["red"]["types"][i]
    return with_prior({**spec, "red": {**spec["red"], "types": [t]}}, [1])


# --------------------------------------------------------------------------- the hand-solved game
@pytest.mark.parametrize("q", [Fraction(1, 10), 0.1, Fraction(1, 4), Fraction(3, 10),
                               Fraction(1, 3), Fraction(1, 2), Fraction(9, 10), 0.999])
def test_hand_solved_value(q) -> None:
    got = sequence_form_value(with_prior(HAND, [1 - Fraction(q), Fraction(q)]))
    assert got == 2 + min(10 * Fraction(q), Fraction(10, 3))


@pytest.mark.parametrize("q", [Fraction(1, 5), Fraction(2, 3)])
@pytest.mark.parametrize("gamma", [Fraction(9, 10), 0.5])
def test_hand_solved_value_discounted(q, gamma) -> None:
    # the costs of the play's second move are discounted once: V = 1 + gamma (1 + min(10q, 10/3))
    spec = {**with_prior(HAND, [1 - q, q]), "discount": gamma}
    assert sequence_form_value(spec) == 1 + Fraction(gamma) * (1 + min(10 * q, Fraction(10, 3)))


def test_hand_solved_corners_and_file() -> None:
    # q = 0 and q = 1: the one-type priors, i.e. the full-information values
    assert sequence_form_value(_one_type(HAND, 0)) == 2
    assert sequence_form_value(_one_type(HAND, 1)) == Fraction(16, 3)
    assert full_information_values(HAND) == {"unarmed": 2, "armed": Fraction(16, 3)}
    # the file's prior q = 0.25
    assert sequence_form_value(HAND) == Fraction(9, 2)
    # the same game with red.ammo instead of red.types
    plain = {**HAND, "red": {"ammo": 1, "moves": "complete"}}
    assert sequence_form_value(plain) == Fraction(16, 3)
    assert full_information_values(plain) == {"default": Fraction(16, 3)}


def test_type_moves_override_the_default() -> None:
    # a type whose moves forbid every switch plays like ammo 0, whatever its ammo
    types = [{"name": "stuck", "probability": 0.75, "ammo": 1, "moves": {}},
             {"name": "armed", "probability": 0.25, "ammo": 1}]
    spec = {**HAND, "red": {"moves": "complete", "types": types}}
    assert sequence_form_value(spec) == Fraction(9, 2)
    assert full_information_values(spec) == {"stuck": 2, "armed": Fraction(16, 3)}
    # and a type may switch where the default forbids it
    types = [{"name": "calm", "probability": 0.5, "ammo": 1},
             {"name": "storm", "probability": 0.5, "ammo": 1, "moves": {"calm": ["storm"]}}]
    spec = {**HAND, "red": {"moves": {}, "types": types}}
    assert sequence_form_value(spec) == Fraction(16, 3)  # q = 1/2 >= 1/3


# --------------------------------------------------------------------------- full information
def _matrix_value(Q: list[list[Fraction]]) -> Fraction:
    """Exact value of a matrix game (rows maximise) by enumerating square supports.

    Some optimal row strategy is a vertex of {(y, v): y >= 0, sum y = 1, y Q >= v}; it solves
    y_I Q[I, J] = v, sum y_I = 1 for some |I| = |J|, and every y >= 0 guarantees min_j (yQ)_j.
    """
    m, n = len(Q), len(Q[0])
    best = max(min(row) for row in Q)
    for k in range(2, min(m, n) + 1):
        for rows in itertools.combinations(range(m), k):
            for cols in itertools.combinations(range(n), k):
                # unknowns y_rows and v: k column equations and the normalisation
                A = [[Q[i][j] for i in rows] + [Fraction(-1)] for j in cols]
                A.append([Fraction(1)] * k + [Fraction(0)])
                b = [Fraction(0)] * k + [Fraction(1)]
                sol = _gauss(A, b)
                if sol is None or min(sol[:k]) < 0:
                    continue
                y = dict(zip(rows, sol[:k], strict=True))
                best = max(best, min(sum(y[i] * Q[i][j] for i in rows) for j in range(n)))
    return best


def _gauss(A: list[list[Fraction]], b: list[Fraction]) -> list[Fraction] | None:
    n = len(b)
    M = [row[:] + [rhs] for row, rhs in zip(A, b, strict=True)]
    for c in range(n):
        piv = next((r for r in range(c, n) if M[r][c] != 0), None)
        if piv is None:
            return None
        M[c], M[piv] = M[piv], M[c]
        for r in range(n):
            if r != c and M[r][c] != 0:
                f = M[r][c] / M[c][c]
                M[r] = [a - f * p for a, p in zip(M[r], M[c], strict=True)]
    return [M[i][n] / M[i][i] for i in range(n)]


def _full_information(spec: dict, ammo: int, moves) -> Fraction:
    """Backward induction on (positions, graph, ammo) of an acyclic model, exactly."""
    graphs = {g: k for k, g in enumerate(spec["graphs"])}
    goal = spec["goal"]
    succ, w = defaultdict(list), {}
    for e in spec["edges"]:
        if e["from"] != goal:
            succ[e["from"]].append(e["to"])
            w[(e["from"], e["to"])] = [Fraction(x) for x in e["weights"]]
    succ[goal], w[(goal, goal)] = [goal], [Fraction(0)] * len(graphs)
    if moves == "complete":
        allowed = {k: [j for j in graphs.values() if j != k] for k in graphs.values()}
    else:
        allowed = {k: [] for k in graphs.values()}
        for g, targets in moves.items():
            allowed[graphs[g]] = [graphs[t] for t in targets if t != g]
    gamma = Fraction(spec.get("discount", 1))

    @cache
    def value(pos: tuple, k: int, a: int) -> Fraction:
        if all(p == goal for p in pos):
            return Fraction(0)
        acts = list(itertools.product(*(succ[p] for p in pos)))
        reds = [k] + (allowed[k] if a > 0 else [])
        return _matrix_value([[sum(w[(p, q)][k] for p, q in zip(pos, act, strict=True))
                               + gamma * value(act, r, a - (r != k)) for act in acts]
                              for r in reds])

    start = spec["start"]["positions"]
    start = tuple(start * spec.get("robots", 1) if len(start) == 1 else start)
    return value(start, graphs[spec["start"]["graph"]], ammo)


def test_matrix_value_reference() -> None:
    # the two-branches stage game: value 7.5; matching pennies; a dominated row
    assert _matrix_value([[Fraction(9), Fraction(6)], [Fraction(3), Fraction(12)]]) == \
        Fraction(15, 2)
    assert _matrix_value([[Fraction(1), Fraction(0)], [Fraction(0), Fraction(1)]]) == \
        Fraction(1, 2)
    assert _matrix_value([[Fraction(1), Fraction(2)], [Fraction(0), Fraction(1)],
                          [Fraction(3), Fraction(0)]]) == Fraction(3, 2)


@pytest.mark.parametrize("spec", FAMILY, ids=_ids(FAMILY))
def test_one_type_equals_backward_induction(spec: dict) -> None:
    fi = _family_fi(spec["name"])
    for t in spec["red"]["types"]:
        moves = t.get("moves", spec["red"]["moves"])
        assert fi[t["name"]] == _full_information(spec, t["ammo"], moves), t["name"]


@pytest.mark.parametrize("discount", [0.9, 0.5])
def test_one_type_equals_backward_induction_discounted(discount: float) -> None:
    for spec in FAMILY[::5]:
        spec = {**spec, "discount": discount}
        for i, t in enumerate(spec["red"]["types"]):
            assert sequence_form_value(_one_type(spec, i)) == \
                _full_information(spec, t["ammo"], spec["red"]["moves"])


def test_hand_solved_backward_induction() -> None:
    assert _full_information(HAND, 0, "complete") == 2
    assert _full_information(HAND, 1, "complete") == Fraction(16, 3)


# --------------------------------------------------------------------------- the random family
@pytest.mark.parametrize("spec", FAMILY, ids=_ids(FAMILY))
def test_family_is_exact_and_fast(spec: dict) -> None:
    t0 = time.perf_counter()
    res = solve_sequence_form(spec)
    seconds = time.perf_counter() - t0
    assert res.exact and res.lower == res.upper == res.value
    # the exact best responses (on the tree) and the LP (on the sequence form) agree
    assert abs(float(res.value) - res.lp_value) <= 1e-9 * max(1.0, res.lp_value)
    assert seconds < 1.0, f"{spec['name']}: {seconds:.2f} s ({res.histories} histories)"


@pytest.mark.parametrize("spec", FAMILY, ids=_ids(FAMILY))
def test_value_between_corners_and_worst_type(spec: dict) -> None:
    V = _family_value(spec["name"])
    fi = _family_fi(spec["name"])
    prior = [Fraction(t["probability"]) for t in spec["red"]["types"]]
    assert sum(prior) == 1
    # concave in the prior: above the chord through the corners; blue can always plan for
    # the most ammo (the types share their moves), so never above the worst type's value
    assert sum(p * v for p, v in zip(prior, fi.values(), strict=True)) <= V <= max(fi.values())


@pytest.mark.parametrize("spec", FAMILY, ids=_ids(FAMILY))
def test_concave_along_a_segment_of_priors(spec: dict) -> None:
    n = len(spec["red"]["types"])
    a = [Fraction(1, 4), Fraction(3, 4)] if n == 2 else \
        [Fraction(1, 2), Fraction(1, 4), Fraction(1, 4)]
    b = a[::-1]
    mid = [(p + q) / 2 for p, q in zip(a, b, strict=True)]
    va, vb, vm = (sequence_form_value(with_prior(spec, p)) for p in (a, b, mid))
    assert vm >= (va + vb) / 2


@pytest.mark.parametrize("spec", FAMILY, ids=_ids(FAMILY))
def test_value_grows_with_ammo(spec: dict) -> None:
    prior = [t["probability"] for t in spec["red"]["types"]]
    ammo = [t["ammo"] for t in spec["red"]["types"]]
    V = _family_value(spec["name"])
    fi = list(_family_fi(spec["name"]).values())
    assert fi == sorted(fi)  # the types are listed by increasing ammo
    for i in range(len(ammo)):
        more = ammo[:i] + [ammo[i] + 1] + ammo[i + 1:]
        assert sequence_form_value(with_prior(spec, prior, more)) >= V


def test_family_is_not_trivial() -> None:
    """Enough games where the type matters, and some where not knowing it costs blue."""
    differ = informative = 0
    for spec in FAMILY:
        fi = _family_fi(spec["name"])
        prior = [Fraction(t["probability"]) for t in spec["red"]["types"]]
        V = _family_value(spec["name"])
        differ += max(fi.values()) > min(fi.values())
        informative += sum(p * v for p, v in zip(prior, fi.values(), strict=True)) < V
    assert differ >= len(FAMILY) // 3 and informative >= 3


def test_family_covers_the_issue() -> None:
    kinds = {(s["robots"], len(s["graphs"]), len(s["red"]["types"]),
              "chain" if isinstance(s["red"]["moves"], dict) else s["red"]["moves"])
             for s in FAMILY}
    assert kinds == set(itertools.product((1, 2), (2, 3), (2, 3), ("complete", "chain")))
    for s in FAMILY:
        assert s["discount"] == 1 and "wait_cost" not in s
        ammo = [t["ammo"] for t in s["red"]["types"]]
        assert len(set(ammo)) == len(ammo) and all(0 <= a <= 3 for a in ammo)
        assert 4 <= len(s["nodes"]) <= 7
    weights = {w for s in FAMILY for e in s["edges"] for w in e["weights"]}
    assert any(w == int(w) for w in weights)
    assert any(Fraction(w).denominator % 2 or Fraction(w).denominator > 2**20 for w in weights)
    assert all(sum(map(Fraction, p)) == 1 for ps in PRIORS.values() for p in ps)
    assert random_typed_spec(5, 2, 3, 3, "chain") == random_typed_spec(5, 2, 3, 3, "chain")


def test_near_tie_is_repaired_and_open_brackets_are_proved(monkeypatch) -> None:
    # on g0, the paths 0 -> 5 (5) and 0 -> 1 -> 4 -> 5 (1 + 1.2 + 2.8) of the robot that
    # starts at 0 tie in floating point only; HiGHS's support is the dearer one by 2**-52
    spec = _one_type(random_typed_spec(1, 2, 2, 2, "chain"), 0)
    weights = {(e["from"], e["to"]): e["weights"][0] for e in spec["edges"]}
    assert (weights[(0, 5)], weights[(0, 1)], weights[(1, 4)], weights[(4, 5)]) == \
        (5.0, 1.0, 1.2, 2.8) and spec["start"] == {"positions": [0, 1], "graph": "g0"}
    exact = sequence_form_value(spec)
    assert exact == _full_information(spec, 0, spec["red"]["moves"])
    monkeypatch.setattr(bayes_oracle, "REPAIR_ROUNDS", 0)
    res = solve_sequence_form(spec)
    assert not res.exact and res.lower <= exact <= res.upper
    assert res.upper - res.lower < Fraction(1, 2**40)
    with pytest.raises(ArithmeticError, match="did not close"):
        _ = res.value


def test_robots_are_distinguishable_or_not() -> None:
    """Swapping two robots' starts leaves the value unchanged."""
    spec = next(s for s in FAMILY if s["robots"] == 2 and len(set(s["start"]["positions"])) == 2)
    swapped = {**spec, "start": {**spec["start"],
                                 "positions": spec["start"]["positions"][::-1]}}
    assert sequence_form_value(swapped) == sequence_form_value(spec)


# --------------------------------------------------------------------------- bad input
@pytest.mark.parametrize(("change", "message"), [
    ({"wait_cost": 1}, "wait_cost: "),
    ({"edges": HAND["edges"] + [{"from": "a", "to": "s", "weights": [1, 1]}]}, "acyclic"),
    ({"edges": HAND["edges"] + [{"from": "a", "to": "a", "weights": [1, 1]}]}, "waiting"),
    ({"red": {"moves": "complete", "types": [{"name": "x", "probability": 0.5, "ammo": 0}]}},
     "red.types: the probabilities must sum to 1"),
    ({"red": {"moves": "complete", "types": [{"name": "x", "probability": -1, "ammo": 0}]}},
     "red.types[0].probability: must be > 0"),
    ({"red": {"moves": "complete", "types": [{"name": "x", "probability": 1, "ammo": -1}]}},
     "red.types[0].ammo: "),
    ({"red": {"ammo": 1, "types": [{"name": "x", "probability": 1, "ammo": 0}]}},
     "red.ammo: give either"),
    ({"red": {"types": [{"name": "x", "probability": 1, "ammo": 1, "moves": {"fog": []}}]}},
     "red.types[0].moves.fog: unknown graph"),
])
def test_bad_input_names_the_field(change: dict, message: str) -> None:
    with pytest.raises(ValueError) as err:
        sequence_form_value({**HAND, **change})
    assert message in str(err.value) and "\n" not in str(err.value)
