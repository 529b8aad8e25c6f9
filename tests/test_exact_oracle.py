"""adgt's certified bracket must contain the exact game value, compared exactly.

The reference is ``tests/oracle.py``: strategy iteration in 60-digit ``mpmath`` made rigorous
by exact rational best responses, built from the model's data only. Every comparison with
adgt is between ``Fraction``s, with no tolerance: ``L <= L_or <= V* <= U_or <= U``.

The oracle itself is checked first against hand-solved games and closed forms.
"""

from __future__ import annotations

import functools
import json
import math
import subprocess
import sys
import warnings
from fractions import Fraction
from pathlib import Path

import mpmath
import numpy as np
import pytest
from oracle import best_responses, joint_actions, solve_exact

import adgt
from adgt.generators import random_model

ROOT = Path(__file__).resolve().parents[1]
MODELS = ROOT / "models"
GAMMA_AUTO = Fraction(adgt.AUTO_DISCOUNT)

#: the oracle families take minutes: the slow tier
pytestmark = [pytest.mark.slow,
              pytest.mark.filterwarnings("ignore::adgt.ModelWarning",
                                         "ignore::adgt.ConvergenceWarning")]


# --------------------------------------------------------------------------- the examples
def _model(spec: dict) -> adgt.Model:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", adgt.ModelWarning)
        return adgt.Model.from_dict(spec)


def two_branches() -> adgt.Model:
    return adgt.load_model(MODELS / "two-branches.yaml")


def pi_tolerance() -> adgt.Model:
    return _model({
        "name": "pi-tolerance", "goal": 3, "graphs": ["g1"],
        "edges": [{"from": 1, "to": 3, "weights": [11.0000000000055]},
                  {"from": 1, "to": 2, "weights": [2]},
                  {"from": 2, "to": 3, "weights": [10]}],
        "red": {"ammo": 0, "moves": "complete"}, "robots": 1,
        "start": {"positions": [1], "graph": "g1"}, "discount": 0.9})


WAIT = 9.991e-10


def wait_forever() -> adgt.Model:
    return _model({
        "name": "wait-forever", "goal": 2, "graphs": ["g1", "g2"],
        "edges": [{"from": 1, "to": 2, "weights": [1.0, 2.0]},
                  {"from": 1, "to": 1, "weights": [WAIT, WAIT]}],
        "red": {"ammo": 1, "moves": "complete"}, "robots": 1,
        "start": {"positions": [1], "graph": "g1"}, "discount": "auto"})


def float_tie() -> adgt.Model:
    """gamma = 1, two robots, ammo 3: moving costs 2e9 on g1, 2e-9 on g2; waiting 1e-9 each.

    Red never switches (it would make the crossing cheap), so blue must cross on g1:
    V* = 2e9 exactly. Waiting first costs 2e-9 + 2e9, which is 2e9 in floating point, so a
    strategy that waits forever looks optimal to float arithmetic (its cost is infinite).
    """
    return _model({
        "name": "float-tie", "goal": 2, "graphs": ["g1", "g2"],
        "edges": [{"from": 1, "to": 2, "weights": [1e9, 1e-9]}], "wait_cost": 1e-9,
        "red": {"ammo": 3, "moves": "complete"}, "robots": 2,
        "start": {"positions": [1], "graph": "g1"}, "discount": 1})


def wait_free() -> adgt.Model:
    """``wait_cost: 0`` with gamma < 1 (a warning, not an error): waiting forever is free, V* = 0.

    The stopping rule needs an absolute floor for this to converge.
    """
    return _model({
        "name": "wait-free", "goal": 2, "graphs": ["g1", "g2"],
        "edges": [{"from": 1, "to": 2, "weights": [1.0, 2.0]}], "wait_cost": 0,
        "red": {"ammo": 1, "moves": "complete"}, "robots": 1,
        "start": {"positions": [1], "graph": "g1"}, "discount": "auto"})


TINY = 1e-300


def huge_weights() -> adgt.Model:
    """Weights 1e300 and 1e-300 (sums stay below 1e301): both robots wait forever at 1e-300
    each, V* = 2 * 1e-300 / (1 - 1/2)."""
    return _model({
        "name": "huge-weights", "goal": 3, "graphs": ["g1", "g2"],
        "edges": [{"from": 1, "to": 2, "weights": [1e300, TINY]},
                  {"from": 2, "to": 3, "weights": [TINY, 1e300]},
                  {"from": 1, "to": 3, "weights": [2e300, 2e300]}], "wait_cost": TINY,
        "red": {"ammo": 1, "moves": "complete"}, "robots": 2,
        "start": {"positions": [1], "graph": "g1"}, "discount": 0.5})


GAMMA_12 = 1 - 1e-12


def ammo_zero_wait() -> adgt.Model:
    """Ammo 0, gamma = fl(1 - 1e-12): waiting forever (2e-9 a step) beats the 3e9 edge, so the
    ammo-0 value is not the shortest path: V* = 2e-9 / (1 - gamma) ~ 2000 (found by the
    random family, seed 431 of a longer run)."""
    return _model({
        "name": "ammo0-wait", "goal": 2, "graphs": ["g1"],
        "edges": [{"from": 1, "to": 2, "weights": [3e9]}], "wait_cost": 2e-9,
        "red": {"ammo": 0}, "start": {"positions": [1]}, "discount": GAMMA_12})


#: name -> (model factory, exact value as a Fraction): four small examples, then
#: three more: a value of 0, a huge dynamic range, an ammo-0 layer that is not a shortest path.
EXAMPLES = {
    "two-branches": (two_branches, Fraction(5, 2) + 5 * GAMMA_AUTO),
    "pi-tolerance": (pi_tolerance, 2 + 10 * Fraction(0.9)),
    "wait-forever": (wait_forever, Fraction(WAIT) / (1 - GAMMA_AUTO)),
    "float-tie": (float_tie, Fraction(2 * 10**9)),
    "wait-free": (wait_free, Fraction(0)),
    "huge-weights": (huge_weights, 4 * Fraction(TINY)),
    "ammo0-wait": (ammo_zero_wait, Fraction(2e-9) / (1 - Fraction(GAMMA_12))),
}


# --------------------------------------------------------------------------- the oracle itself
@pytest.mark.parametrize("name", list(EXAMPLES))
def test_oracle_matches_closed_forms(name):
    factory, exact = EXAMPLES[name]
    lo, up = solve_exact(factory()).interval()
    assert lo <= exact <= up
    assert up - lo <= Fraction(1, 10**40) * exact


def test_oracle_two_branches_undiscounted_is_7_5():
    res = solve_exact(two_branches().with_(discount=1))
    assert res.interval() == (Fraction(15, 2), Fraction(15, 2))


def test_oracle_mixing_with_waiting():
    """The values derived in models/mixing-with-waiting.yaml (at gamma = 1, exact)."""
    model = adgt.load_model(MODELS / "mixing-with-waiting.yaml").with_(discount=1)
    res = solve_exact(model)
    g1, g2, g3 = range(3)
    assert res.interval((1, g1, (0,))) == (8, 8)
    assert res.interval((1, g2, (0,))) == (Fraction(15, 2), Fraction(15, 2))
    assert res.interval((0, g1, (0,))) == (7, 7)
    assert res.interval((0, g2, (0,))) == (6, 6)
    assert res.interval((0, g3, (0,))) == (6, 6)


def test_oracle_2x2_matrix_game():
    """One mixed stage, then the goal.

    From node 0 on g0 (ammo 1) blue goes to node 1 or 2 (cost 1); red picks the next graph.
    From 1 the goal costs 3 on g1 and 1 on g2 (1 on g0), from 2 the reverse. Stage game
    (rows: red stays on g0 / switches to g1 / g2; columns: blue to 1 / 2):
    1 + [[1, 1], [3, 1], [1, 3]]: both mix 1/2 over g1, g2 and the two nodes, value 3.
    """
    spec = {
        "name": "two-by-two", "goal": 9, "graphs": ["g0", "g1", "g2"],
        "edges": [{"from": 0, "to": 1, "weights": [1, 1, 1]},
                  {"from": 0, "to": 2, "weights": [1, 1, 1]},
                  {"from": 1, "to": 9, "weights": [1, 3, 1]},
                  {"from": 2, "to": 9, "weights": [1, 1, 3]}],
        "red": {"ammo": 1, "moves": {"g0": ["g1", "g2"]}}, "robots": 1,
        "start": {"positions": [0], "graph": "g0"}, "discount": 1}
    res = solve_exact(_model(spec))
    assert res.interval() == (3, 3)
    # unequal mixing: from 1 the goal costs 4 / 1 on g1 / g2, from 2 1 / 2: the g1, g2 rows
    # are 1 + [[4, 1], [1, 2]], blue mixes (1/4, 3/4), red (1/4, 3/4), value 1 + 7/4
    spec["edges"][2]["weights"] = [1, 4, 1]
    spec["edges"][3]["weights"] = [1, 1, 2]
    assert solve_exact(_model(spec)).interval() == (Fraction(11, 4), Fraction(11, 4))
    # discounted: matrix 1 + g [[4, 1], [1, 2]] -> value 1 + 7 g / 4
    g = Fraction(0.9)
    lo, up = solve_exact(_model({**spec, "discount": 0.9})).interval()
    assert lo <= 1 + Fraction(7, 4) * g <= up
    assert up - lo < Fraction(1, 10**40)


def test_oracle_best_responses_of_the_hand_equilibrium():
    """two-branches at gamma = 1 with the hand solution of its YAML comments: blue mixes the
    branches 1/2-1/2 at node 1 with ammo, red stays with 3/4 (on g1 and, mirrored, on g2):
    both best responses are exactly 7.5, the exploitability exactly 0; a pure blue
    strategy is exploitable."""
    model = two_branches().with_(discount=1)
    n1, n2, n3, n4 = (model.node_index(v) for v in (1, 2, 3, 4))
    actions = joint_actions(model)
    shortest = {0: (n3,), 1: (n2,)}  # ammo 0: 1->3->4 = 6 on g1, 1->2->4 = 6 on g2

    def blue(alpha, k, p, mix=Fraction(1, 2)):
        targets = {q: i for i, (q, _) in enumerate(actions[p])}
        out = [Fraction(0)] * len(actions[p])
        if p == (n1,) and alpha == 1:
            out[targets[(n2,)]], out[targets[(n3,)]] = mix, 1 - mix
        elif p == (n1,):
            out[targets[shortest[k]]] = Fraction(1)
        else:
            out[targets[(n4,)]] = Fraction(1)
        return out

    def red(alpha, k, p):
        if p == (n1,) and alpha == 1:
            return {k: Fraction(3, 4), 1 - k: Fraction(1, 4)}
        return {k: Fraction(1)}

    red_br, blue_br = best_responses(model, blue, red)
    for k in (0, 1):
        assert red_br[(1, k, (n1,))] == blue_br[(1, k, (n1,))] == Fraction(15, 2)
        assert red_br[(0, k, (n1,))] == blue_br[(0, k, (n1,))] == 6
    red_br, _ = best_responses(model, lambda a, k, p: blue(a, k, p, mix=Fraction(1)), red)
    assert red_br[(1, 0, (n1,))] == 9  # always 1->2: red stays on g1, 1 + 8


def _dijkstra_exact(model: adgt.Model, k: int, gamma: Fraction) -> dict[int, Fraction]:
    """Exact discounted shortest distances on graph k by value iteration in Fractions."""
    W = model.W[k]
    n = model.num_nodes
    d = {i: (Fraction(0) if i == model.goal else None) for i in range(n)}
    for _ in range(n):  # Bellman-Ford: simple paths have < n edges
        for i in range(n):
            if i == model.goal:
                continue
            for j in range(n):
                if math.isfinite(W[i, j]) and d[j] is not None:
                    c = Fraction(float(W[i, j])) + gamma * d[j]
                    if d[i] is None or c < d[i]:
                        d[i] = c
    return d


@pytest.mark.parametrize("seed", range(6))
def test_oracle_ammo_zero_is_shortest_path(seed):
    """Ammo 0, one robot: the exact shortest path (gamma 1 and 0.999: no cycle pays off)."""
    rng = np.random.default_rng(1000 + seed)
    n = 5
    edges = [{"from": i, "to": j, "weights": [float(rng.choice([0.1, 0.3, 2.675, 1.0, 7.0]))]}
             for i in range(n - 1) for j in range(n)
             if i != j and (j == i + 1 or rng.random() < .5)]
    for gamma in (1, 0.999):
        model = _model({"name": "sp", "goal": n - 1, "graphs": ["g"], "edges": edges,
                        "red": {"ammo": 0}, "start": {"positions": [0]}, "discount": gamma})
        res = solve_exact(model)
        d = _dijkstra_exact(model, 0, Fraction(model.discount))
        for i in range(n):
            if i != model.goal:
                assert res.interval((0, 0, (i,))) == (d[i], d[i])


def test_oracle_robots_distinguishable_or_not():
    """Two robots from different nodes: the value does not depend on their order."""
    base = adgt.load_model(MODELS / "two-branches.yaml")
    a = solve_exact(base.with_(robots=2, positions=[1, 2]))
    b = solve_exact(base.with_(robots=2, positions=[2, 1]))
    (la, ua), (lb, ub) = a.interval(), b.interval()
    assert max(la, lb) <= min(ua, ub)  # both contain V*
    assert max(ua - la, ub - lb) <= Fraction(1, 10**40) * ua


# --------------------------------------------------------------------------- the random family
GAMMAS = ("auto", 1, 0.9, 0.5, 1 - 1e-6, 1 - 1e-12)
NUM_GAMES = 126
MAX_ORACLE_STATES = 48


def _weight(rng: np.random.Generator, kind: str) -> float:
    if kind == "ties":
        return float(rng.choice([1.0, 2.0, 3.0])) + float(rng.choice([0.0, 1e-12, 2e-12, -1e-12]))
    if kind == "ratios":
        return float(rng.choice([1e-9, 1.0, 1e9])) * float(rng.choice([1.0, 2.0, 3.0]))
    if kind == "decimal":
        return float(rng.choice([0.1, 0.2, 0.3, 0.7, 1.1, 2.675, 1 / 3]))
    return float(rng.integers(1, 9))


def random_game(seed: int) -> adgt.Model:
    """A small random valid model of the tested family (K 1..5, ammo 0..4, 1-2 robots, ...)."""
    rng = np.random.default_rng(seed)
    while True:
        K = int(rng.integers(1, 6))
        ammo = int(rng.integers(0, 5))
        robots = int(rng.integers(1, 3))
        n = int(rng.integers(2, 5))
        if (n**robots - 1) * K * (ammo + 1) <= MAX_ORACLE_STATES:
            break
    kind = str(rng.choice(["ties", "ratios", "decimal", "int"]))
    gamma = GAMMAS[seed % len(GAMMAS)]
    goal = n - 1
    edges = []
    for i in range(n - 1):
        for j in range(n):
            if j == i + 1 or (j != i and rng.random() < 0.5):
                edges.append({"from": i, "to": j,
                              "weights": [_weight(rng, kind) for _ in range(K)]})
    spec = {"name": f"random-{seed}", "goal": goal, "graphs": [f"g{k}" for k in range(K)],
            "edges": edges, "robots": robots, "discount": gamma,
            "start": {"positions": [int(rng.integers(0, n - 1)) for _ in range(robots)],
                      "graph": f"g{int(rng.integers(0, K))}"}}
    if rng.random() < 0.6:
        spec["wait_cost"] = _weight(rng, kind)
    moves = str(rng.choice(["complete", "none", "chain"]))
    spec["red"] = {"ammo": ammo, "moves": "complete" if moves == "complete" else
                   {} if moves == "none" else {f"g{k}": [f"g{k + 1}"] for k in range(K - 1)}}
    return _model(spec)


def _solve(model: adgt.Model, **kw) -> adgt.SolveResult:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return adgt.solve(model, **kw)


#: Sweeps per sub-game for the family (keeps the file fast where value iteration stalls;
#: containment must hold whether or not the bracket closed).
FAMILY_MAX_ITER = 2000


def _normalised(probs: dict) -> dict:
    total = sum(probs.values())
    return {a: v / total for a, v in probs.items()}


def exact_exploitability(sol: adgt.SolveResult) -> Fraction:
    """Exploitability of adgt's returned strategies at the start state, in exact arithmetic
    (:func:`exact_best_responses`)."""
    red_br, blue_br = exact_best_responses(sol)
    model = sol.model
    start = (model.ammo, model.start_graph, tuple(int(v) for v in model.start_positions))
    return red_br[start] - blue_br[start]


def exact_best_responses(sol: adgt.SolveResult) -> tuple[dict, dict]:
    """The exact values of the best responses to adgt's returned strategies at every state:
    ``(red's to blue's, blue's to red's)``, keyed by the oracle's ``(alpha, k, p)``.

    adgt's strategies (read through ``SolveResult.blue_strategy`` / ``red_strategy`` and the
    joint positions ``sol.game.positions``) are mapped onto the oracle's ordered joint
    positions: a multiset move is realised by its cheapest robot assignment in the current
    graph; probabilities are the floats' exact values, normalised exactly.
    """
    model, game = sol.model, sol.game
    actions = joint_actions(model)

    def blue(alpha: int, k: int, p: tuple) -> list[Fraction]:
        acts, probs = sol.blue_strategy(alpha, k, game.position_index(list(p)))
        out = [Fraction(0)] * len(actions[p])
        for act, prob in zip(acts.tolist(), probs.tolist(), strict=True):
            target = tuple(sorted(int(v) for v in game.positions[game.act_next[act]]))
            best = min((i for i, (q, _) in enumerate(actions[p]) if tuple(sorted(q)) == target),
                       key=lambda i: actions[p][i][1][k])
            out[best] += Fraction(prob)
        total = sum(out)
        return [v / total for v in out]

    def red(alpha: int, k: int, p: tuple) -> dict:
        probs = sol.red_strategy(alpha, k, game.position_index(list(p)))
        return _normalised({r: Fraction(float(v)) for r, v in enumerate(probs) if v > 0})

    return best_responses(model, blue, red)


def _verdict(lo: Fraction, up: Fraction, lo_or, up_or) -> str:
    if up_or < lo or up < lo_or:
        return "fails"
    if lo <= lo_or and up_or <= up:
        return "contained"
    return "undecided"


@functools.cache
def family_case(seed: int) -> dict:
    """Oracle and adgt on one game of the family, compared exactly at every state.

    adgt's joint positions (``sol.game.positions``, sorted when robots are
    indistinguishable) are matched to the oracle's ordered ones up to a permutation.
    """
    model = random_game(seed)
    ref = solve_exact(model)
    sol = _solve(model, max_iter=FAMILY_MAX_ITER)
    by_multiset = {}
    for key in ref.lower:
        by_multiset.setdefault((key[0], key[1], tuple(sorted(key[2]))), key)
    terminal = tuple([model.goal] * model.robots)
    verdicts, worst = {}, None
    A, K, P = sol.v_lower.shape
    for a in range(A):
        for k in range(K):
            for p in range(P):
                nodes = tuple(sorted(int(v) for v in sol.game.positions[p]))
                if nodes == terminal:
                    bracket = (Fraction(0), Fraction(0))
                else:
                    bracket = ref.interval(by_multiset[(a, k, nodes)])
                lo = Fraction(float(sol.v_lower[a, k, p]))
                up = Fraction(float(sol.v_upper[a, k, p]))
                v = _verdict(lo, up, *bracket)
                verdicts[(a, k, nodes)] = v
                if v != "contained" and (worst is None or v == "fails"):
                    worst = (a, k, nodes, float(lo), float(up), *map(float, bracket))
    lo_or, up_or = ref.interval()
    lo, up = sol.interval()
    start = _verdict(Fraction(lo), Fraction(up), lo_or, up_or)
    values = set(verdicts.values())
    verdict = "fails" if "fails" in values else "undecided" if "undecided" in values \
        else "contained"
    return {
        "seed": seed, "L": Fraction(lo), "U": Fraction(up), "L_or": lo_or, "U_or": up_or,
        "verdict": verdict, "start_verdict": start, "converged": sol.converged,
        "exploitability": adgt.exploitability(sol) if sol.converged else None,
        "exact_exploitability": exact_exploitability(sol) if sol.converged else None,
        "detail": f"seed {seed}: start state {start}: adgt [{lo!r}, {up!r}] "
                  f"converged={sol.converged}, oracle [{float(lo_or)!r}, {float(up_or)!r}] "
                  f"V~{mpmath.nstr(ref.value(), 20)}; states {len(verdicts)}, failing "
                  f"{sum(v == 'fails' for v in verdicts.values())}, undecided "
                  f"{sum(v == 'undecided' for v in verdicts.values())}"
                  + ("" if worst is None else f"; e.g. (alpha, k, p) = {worst[:3]}: adgt "
                     f"[{worst[3]!r}, {worst[4]!r}], oracle [{worst[5]!r}, {worst[6]!r}]"),
    }


@pytest.mark.parametrize("seed", range(NUM_GAMES))
def test_random_bracket_contains_exact_value(seed):
    """L <= L_or and U_or <= U as Fractions (so L <= V* <= U) at every state, and a converged
    bracket's strategies have finite exploitability at most its width at the start state."""
    case = family_case(seed)
    assert case["verdict"] != "fails", case["detail"]
    if case["converged"]:
        width = case["U"] - case["L"]
        x = case["exploitability"]
        assert math.isfinite(x) and Fraction(x) <= width, (x, case["detail"])
        exact = case["exact_exploitability"]
        assert exact <= width, (float(exact), case["detail"])


def test_random_family_is_decided():
    """At most 2 % of the games may be too close to call for the oracle's bracket."""
    undecided = [family_case(s)["detail"] for s in range(NUM_GAMES)
                 if family_case(s)["verdict"] == "undecided"]
    assert len(undecided) <= 0.02 * NUM_GAMES, "\n".join(undecided)


def test_random_family_oracle_agrees_with_adgt():
    """Sanity of the oracle itself: it is within 1e-6 (relative) of adgt's bracket on every
    game, and its own bracket is tight (the exact test above is then about round-off and
    proofs, not about a different game)."""
    far = []
    for s in range(NUM_GAMES):
        c = family_case(s)
        v = c["L_or"]
        assert c["U_or"] - v <= Fraction(1, 10**30) * max(v, Fraction(1, 10**300)), c["detail"]
        miss = max(c["L"] - v, v - c["U"], 0)
        if miss > Fraction(1, 10**6) * v:
            far.append(c["detail"])
    assert not far, "\n".join(far)


def test_random_family_has_the_intended_variety():
    """The family has the intended variety (so the test above cannot pass vacuously)."""
    models = [random_game(s) for s in range(NUM_GAMES)]
    assert {m.num_graphs for m in models} == {1, 2, 3, 4, 5}
    assert {m.ammo for m in models} == {0, 1, 2, 3, 4}
    assert {m.robots for m in models} == {1, 2}
    assert {m.num_nodes for m in models} == {2, 3, 4}
    assert {m.spec["discount"] for m in models} == set(GAMMAS)
    assert {"wait_cost" in m.spec for m in models} == {True, False}
    kinds = {json.dumps(m.spec["red"]["moves"], sort_keys=True) == '"complete"' for m in models}
    assert kinds == {True, False}


# --------------------------------------------------------------------------- regressions
@pytest.mark.parametrize("name", list(EXAMPLES))
def test_example_bracket_contains_exact_value(name):
    factory, exact = EXAMPLES[name]
    sol = _solve(factory())
    lo, up = sol.interval()
    assert Fraction(lo) <= exact <= Fraction(up), (name, lo, up, float(exact))
    assert sol.converged, (name, lo, up)
    x = adgt.exploitability(sol)
    assert math.isfinite(x) and Fraction(x) <= Fraction(up) - Fraction(lo), (name, x, lo, up)
    exact = exact_exploitability(sol)
    assert exact <= Fraction(up) - Fraction(lo), (name, float(exact), lo, up)


def _strict_json(text: str):
    def refuse(name: str):
        raise ValueError(f"not JSON (RFC 8259): {name}")

    return json.loads(text, parse_constant=refuse)


@pytest.mark.parametrize("name", ["wait-forever", "float-tie", "huge-weights"])
def test_solve_json_is_strict(name, tmp_path):
    factory, _ = EXAMPLES[name]
    path = tmp_path / f"{name}.yaml"
    adgt.dump_model(factory(), path)
    out = subprocess.run([sys.executable, "-m", "adgt.cli", "solve", str(path), "--json"],
                         capture_output=True, text=True, timeout=300)
    assert out.returncode in (0, 1), out.stderr
    data = _strict_json(out.stdout)
    assert isinstance(data, dict)


# ------------------------------------------------------------- weight ratios of 1e+-9
#: Weights spanning 18 orders of magnitude at gamma = 1 - 1e-9 (the paper's): a step of 1e-9
#: next to values of 1e9, and cycles of such steps that cost about as much as waiting.
EXTREME_WEIGHTS = (1e-9, 1, 1e9, 3e-9, 2e9)
EXTREME_GAMES = [(n, seed) for n in (4, 5, 6) for seed in range(5)]


def extreme_game(n: int, seed: int) -> adgt.Model:
    return random_model(n, seed=seed, weights=EXTREME_WEIGHTS, num_graphs=3, ammo=2)


@pytest.mark.parametrize(("n", "seed"), EXTREME_GAMES)
def test_extreme_weight_ratio_bracket_contains_exact_value(n, seed):
    """At every state L <= J^min_x <= V* <= J^max_y <= U, with the exact best-response values
    of adgt's returned strategies x, y (Fractions): the bracket is proved whether or not it
    closed."""
    sol = _solve(extreme_game(n, seed))
    red_br, blue_br = exact_best_responses(sol)
    game = sol.game
    for (a, k, p), lo in blue_br.items():
        s = (a, k, game.position_index(list(p)))
        assert Fraction(float(sol.v_lower[s])) <= lo, (s, float(sol.v_lower[s]), float(lo))
        assert red_br[(a, k, p)] <= Fraction(float(sol.v_upper[s])), \
            (s, float(red_br[(a, k, p)]), float(sol.v_upper[s]))


def test_near_zero_wait_at_gamma_1_closes_around_the_exact_value():
    """gamma = 1 and waiting at 1e-9 on two-branches: red's equilibrium switches with a
    probability of about 1.7e-10, which makes blue indifferent between waiting and moving.
    The bracket closes at the default tol and contains the oracle's at every state."""
    model = two_branches().with_(wait_cost=1e-9, discount=1)
    ref = solve_exact(model)
    sol = _solve(model)
    assert sol.converged, sol.interval()
    game = sol.game
    for (a, k, p), lo_or in ref.lower.items():
        s = (a, k, game.position_index(list(p)))
        assert Fraction(float(sol.v_lower[s])) <= lo_or, (s, float(sol.v_lower[s]))
        assert ref.upper[(a, k, p)] <= Fraction(float(sol.v_upper[s])), (s, sol.v_upper[s])
    lo, up = sol.interval()
    assert exact_exploitability(sol) <= Fraction(up) - Fraction(lo)
