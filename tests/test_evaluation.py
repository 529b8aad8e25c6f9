"""Exact evaluation, best responses, exploitability, Theorem 3 and the evaluate CLI."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

import adgt
from adgt import generators
from adgt.best_response import blue_best_response, red_best_response
from adgt.bounds import ammo_zero_values, check_discount, lower_bound, upper_bound
from adgt.cli import main
from adgt.errors import ModelWarning, OptionError, PolicyError
from adgt.evaluation import check_equilibrium, evaluate, exploitability, named_policies
from adgt.policy import (
    blue_from_robot_kernel,
    blue_from_robot_table,
    equilibrium_policies,
    naive_policy,
    red_from_callable,
    red_security_policy,
    security_policy,
    stay_policy,
)
from adgt.state_space import JointStateGraph
from conftest import examples

ROOT = Path(__file__).resolve().parents[1]
TWO = str(ROOT / "models" / "two-branches.yaml")
SOLVE_TOL = 1e-7
ATOL = 1e-8


# ---------------------------------------------------------------------- random instances
def random_model(seed: int, n_max: int = 5, *, robots: int = 1, ammo: int = 1,
                 discount: float | str = "auto") -> adgt.Model:
    """The paper's generator (:func:`adgt.generators.random_model`), with small defaults."""
    return generators.random_model(n_max, seed=seed, robots=robots, ammo=ammo,
                                   discount=discount)


RANDOM_CASES = [(0, 4, 1, 1), (3, 5, 1, 2), (7, 5, 2, 1), (12, 6, 1, 1), (19, 5, 2, 2)]


@pytest.fixture(scope="module")
def two():
    sol = adgt.solve(adgt.load_model(TWO))
    return sol, sol.game


@pytest.fixture(scope="module", params=RANDOM_CASES, ids=lambda c: "seed{}-n{}-M{}-a{}".format(*c))
def random_solved(request):
    seed, n, robots, ammo = request.param
    sol = adgt.solve(random_model(seed, n, robots=robots, ammo=ammo), tol=SOLVE_TOL)
    assert sol.converged
    return sol


# ---------------------------------------------------------------------- two branches
def test_two_branches_acceptance(two):
    sol, game = two
    V = sol.value()
    J_lo, J_up = sol.bounds()
    assert (J_lo, J_up) == pytest.approx((6.0, 9.0), abs=1e-6)
    sec = red_best_response(game, security_policy(game))
    # security's worst case: red never switches and blue pays 1 + 8 = 9 = J_upper (gamma ~ 1)
    assert V <= sec.value() <= J_up + ATOL
    assert sec.value() == pytest.approx(1 + 8 * game.model.discount, abs=1e-12)
    naive = red_best_response(game, naive_policy(game))
    assert naive.value() > V + 1.0
    assert exploitability(sol) == pytest.approx(0.0, abs=SOLVE_TOL * V)
    blue, red = equilibrium_policies(sol)
    ev = evaluate(game, blue, red)
    assert ev.value() == pytest.approx(7.5, abs=1e-7)
    assert ev.probability() == 1.0


def test_two_branches_hand_values(two):
    _, game = two
    g = game.model.discount
    sec, stay, rsec = security_policy(game), stay_policy(game), red_security_policy(game)
    assert evaluate(game, sec, stay).value() == pytest.approx(1 + 8 * g)
    # blue's best response to "never switch" is the discounted shortest path on g1: 4 + 2 g
    assert blue_best_response(game, stay).value() == pytest.approx(4 + 2 * g)
    # red's security strategy guarantees J_lower = 6 (Theorem 2)
    assert blue_best_response(game, rsec).value() >= 6.0 - 1e-8
    # a red that always switches to the other graph: 1->3 (4 on g1) then 3->4 on g2 (8)
    flip = red_from_callable(game, lambda pos, k, a: "g2" if k == "g1" else "g1")
    br = blue_best_response(game, flip)
    # switching happens at time 0 (ammo 1): 1->2 costs 1, then 2->4 on g2 costs 2
    assert br.value() == pytest.approx(1 + 2 * g)
    assert br.policy.strategy()[0]["moves"] == [[1, 2]]


def test_red_best_response_at_every_state_is_consistent(two):
    _, game = two
    for blue in (security_policy(game), naive_policy(game, ties="uniform")):
        br = red_best_response(game, blue)
        assert br.residual < 1e-9
        again = evaluate(game, blue, br.policy)
        np.testing.assert_allclose(again.values, br.values, atol=1e-9)
        for red in (stay_policy(game), red_security_policy(game)):
            assert np.all(evaluate(game, blue, red).values <= br.values + 1e-9)


# ---------------------------------------------------------------------- gamma = 1, traps
@pytest.fixture(scope="module")
def undiscounted():
    return JointStateGraph.from_model(adgt.load_model(TWO).with_(discount=1))


def test_never_reaching_the_goal_costs_inf_not_a_crash(undiscounted):
    game = undiscounted
    wait = blue_from_robot_table(game, {1: 1, 2: 4, 3: 4})  # waits at 1 forever
    ev = evaluate(game, wait, stay_policy(game))
    assert ev.value() == np.inf
    assert ev.probability() == 0.0
    assert ev.value(([2], "g1", 1)) == pytest.approx(8.0)
    assert ev.to_dict()["expected_cost"] is None
    assert red_best_response(game, wait).value() == np.inf


def test_mixed_waiting_has_a_finite_geometric_cost(undiscounted):
    game = undiscounted
    # at 1 wait or go to 2 with 1/2 each: J = 1 + J/2 + 8/2 -> J = 10 (red stays)
    pol = blue_from_robot_table(game, {1: {1: 0.5, 2: 0.5}, 2: 4, 3: 4})
    ev = evaluate(game, pol, stay_policy(game))
    assert ev.value() == pytest.approx(10.0)
    assert ev.probability() == pytest.approx(1.0)


def test_red_can_trap_a_graph_dependent_blue(undiscounted):
    game = undiscounted
    # blue waits at 1 while the graph is g1 and leaves on g2
    pol = blue_from_robot_table(game, {"g1": {1: 1, 2: 4, 3: 4}, "g2": {1: 3, 2: 4, 3: 4}})
    br = red_best_response(game, pol)
    assert br.value() == np.inf  # red stays on g1
    assert br.value(([1], "g1", 0)) == np.inf
    # on g2 blue leaves at once (moves are simultaneous): 1->3 costs 1, then red stays on g2
    # (3->4 costs 8 there, 2 on g1)
    assert br.value(([1], "g2", 1)) == pytest.approx(1 + 8)
    assert br.policy.strategy(([3], "g2", 1)) == [{"graph": "g2", "probability": 1.0}]
    # red's trapping strategy really traps
    ev = evaluate(game, pol, br.policy)
    assert ev.value() == np.inf and ev.probability() == 0.0
    np.testing.assert_array_equal(np.isinf(ev.values), np.isinf(br.values))


def test_partial_goal_probability_with_discount():
    game = JointStateGraph.from_model(adgt.load_model(TWO).with_(discount=0.9))
    # from 1 go to 2 or 3 with 1/2 each; 3 waits forever
    pol = blue_from_robot_table(game, {1: {2: 0.5, 3: 0.5}, 2: 4, 3: 3})
    with pytest.warns(ModelWarning):
        check_discount(game.model)
    ev = evaluate(game, pol, stay_policy(game))
    assert ev.probability() == pytest.approx(0.5)
    assert ev.value(([3], "g1", 1)) == pytest.approx(10.0)  # 1 / (1 - 0.9)
    assert ev.value() == pytest.approx(0.5 * (1 + 0.9 * 8) + 0.5 * (4 + 0.9 * 10))


# ---------------------------------------------------------------------- random instances
def test_random_ne_security_upper_bound_and_exploitability(random_solved):
    sol = random_solved
    game = sol.game
    blue, red = equilibrium_policies(sol)
    J_up = upper_bound(game)  # (K, P), independent of ammo
    sec = red_best_response(game, security_policy(game))
    eq_worst = red_best_response(game, blue)
    eq_best = blue_best_response(game, red)
    # at every state: blue* costs at most U, red* guarantees at least L (solver certificate)
    assert np.all(eq_worst.values <= sol.v_upper + 1e-9 * np.maximum(1, sol.v_upper))
    assert np.all(eq_best.values >= sol.v_lower - 1e-9 * np.maximum(1, sol.v_lower))
    # NE <= security <= J_upper against best response (Theorem 1, joint graph)
    assert np.all(sol.v_lower <= sec.values + 1e-9)
    assert np.all(sec.values <= J_up[None] + 1e-9)
    V = sol.value()
    assert exploitability(sol) <= SOLVE_TOL * V + 1e-9
    assert exploitability(sol) >= -1e-9
    ev = evaluate(game, blue, red)
    assert sol.interval()[0] - 1e-9 <= ev.value() <= sol.interval()[1] + 1e-9
    assert ev.probability() == pytest.approx(1.0, abs=1e-9)  # Theorem 3


#: The bundled full-information models (typed ones, red.types, are checked by test_bayes.py).
BUNDLED = sorted(p for p in (ROOT / "models").glob("*.yaml") if ".study." not in p.name
                 and "types" not in (yaml.safe_load(p.read_text()).get("red") or {}))


@pytest.mark.parametrize("path", BUNDLED, ids=lambda p: p.stem)
def test_bundled_models_exploitability_within_the_certificate(path):
    model = adgt.load_model(path)
    game = JointStateGraph.from_model(model)
    if game.num_states > 2000:
        pytest.skip("large model: keep the test fast")
    sol = adgt.solve(model, game=game)
    lo, up = sol.interval()
    e = exploitability(sol)
    assert -1e-9 <= e <= (up - lo) + 1e-9 * max(1.0, up)
    assert e <= sol.tol * up + 1e-9
    chk = check_equilibrium(sol)
    assert chk.goal_probability >= 1 - 1e-9


def test_random_red_security_guarantees_the_lower_bound():
    # Theorem 2 (M = 1, gamma = 1 - 1e-9 satisfies the discount condition)
    for seed in (0, 3, 12):
        game = JointStateGraph.from_model(random_model(seed, 5, ammo=2))
        br = blue_best_response(game, red_security_policy(game))
        assert np.all(br.values >= lower_bound(game) - 1e-9)


def test_blue_best_response_to_stay_is_the_discounted_shortest_path():
    for seed, robots in ((1, 1), (5, 2)):
        game = JointStateGraph.from_model(random_model(seed, 5, robots=robots, ammo=1))
        br = blue_best_response(game, stay_policy(game))
        V0 = ammo_zero_values(game)
        for a in range(game.num_ammo):
            np.testing.assert_allclose(br.values[a], V0, rtol=1e-10, atol=1e-10)


def _red_value_iteration(game, blue, sweeps=3000):
    """Independent dense value iteration of red's MDP (needs gamma < 1)."""
    A1, K, P = game.num_ammo, game.num_graphs, game.num_positions
    gamma = game.model.discount
    J = np.zeros((A1, K, P))
    for _ in range(sweeps):
        new = np.zeros_like(J)
        for a in range(A1):
            for k in range(K):
                for p in range(P):
                    if p == game.terminal:
                        continue
                    acts, probs = blue.at(a, k, p)
                    s = (a * K + k) * P + p
                    costs = blue.cost[blue.ptr[s]:blue.ptr[s + 1]]
                    best = -np.inf
                    for kp in game.red_rows(k, a):
                        ap = a - (kp != k)
                        cont = sum(q * (c + gamma * J[ap, kp, game.act_next[j]])
                                   for j, q, c in zip(acts, probs, costs, strict=True))
                        best = max(best, cont)
                    new[a, k, p] = best
        J = new
    return J


def test_red_best_response_matches_independent_value_iteration():
    game = JointStateGraph.from_model(random_model(4, 4, ammo=2, discount=0.8))
    with pytest.warns(adgt.ModelWarning, match="discount"):
        sol = adgt.solve(game.model, game=game)
    blue, _ = equilibrium_policies(sol)
    for pol in (blue, naive_policy(game), security_policy(game, ties="uniform")):
        br = red_best_response(game, pol)
        np.testing.assert_allclose(br.values, _red_value_iteration(game, pol, 200),
                                   rtol=1e-9, atol=1e-9)


def test_reduced_and_distinguishable_games_agree():
    m = random_model(7, 5, robots=2, ammo=1)
    for make in (security_policy, naive_policy):
        vals = []
        for reduce in (True, False):
            g = JointStateGraph.from_model(m, reduce=reduce)
            vals.append(red_best_response(g, make(g)).value())
        assert vals[0] == pytest.approx(vals[1], rel=1e-12)


def test_two_robots_together_cost_twice_one_robot():
    # a deterministic per-robot rule keeps two robots started together on the same node
    m1 = random_model(19, 5, ammo=1)
    m2 = m1.with_(robots=2)
    for make in (security_policy, naive_policy):
        g1, g2 = JointStateGraph.from_model(m1), JointStateGraph.from_model(m2)
        v1 = red_best_response(g1, make(g1)).value()
        v2 = red_best_response(g2, make(g2)).value()
        assert v2 == pytest.approx(2 * v1, rel=1e-12)


def test_naive_can_exceed_the_upper_bound():
    # a case of the generator (seed 2, 4 nodes): naive pays 8 + 8 = 16 > J_upper = 10
    game = JointStateGraph.from_model(random_model(2, 4, ammo=1))
    J_up = upper_bound(game)[game.model.start_graph, game.start]
    naive = red_best_response(game, naive_policy(game))
    sec = red_best_response(game, security_policy(game))
    g = game.model.discount
    assert J_up == pytest.approx(10.0)
    assert naive.value() == pytest.approx(8 + 8 * g)
    assert sec.value() == pytest.approx(2 + 8 * g)
    assert naive.value() > J_up + 5


def test_check_equilibrium_and_theorem3_warning():
    sol = adgt.solve(adgt.load_model(TWO))
    chk = check_equilibrium(sol)
    assert chk.goal_probability == 1.0
    assert chk.red_best_response == pytest.approx(7.5, abs=1e-7)
    assert chk.exploitability == pytest.approx(0.0, abs=1e-7)
    assert set(chk.to_dict()) >= {"exploitability", "goal_probability"}
    # discount 0.5: waiting forever (1 / (1 - 0.5) = 2) beats every path: Theorem 3 fails
    with pytest.warns(ModelWarning, match="discount"):
        lazy = adgt.solve(adgt.load_model(TWO).with_(discount=0.5))
    with pytest.warns(ModelWarning, match="probability 0"):
        chk = check_equilibrium(lazy)
    assert chk.goal_probability == 0.0


def test_named_policies_errors(two):
    sol, game = two
    with pytest.raises(OptionError, match="blue: unknown strategy"):
        named_policies(game, "greedy", "stay")
    with pytest.raises(OptionError, match="red: unknown strategy"):
        named_policies(game, "security", "random")
    with pytest.raises(OptionError, match="SolveResult"):
        named_policies(game, "equilibrium", "stay")
    b, r = named_policies(game, "equilibrium", "best-response", solution=sol)
    assert (b.name, r.name) == ("equilibrium", "best-response")


def test_policies_of_another_game_are_refused(two):
    _, game = two
    other = JointStateGraph.from_model(adgt.load_model(TWO).with_(ammo=2))
    with pytest.raises(PolicyError, match="another game"):
        evaluate(game, security_policy(other), stay_policy(game))


# ---------------------------------------------------------------------- CLI
def test_cli_evaluate_json_contract(capsys):
    assert main(["evaluate", TWO, "--blue", "security", "--red", "best-response", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert set(d) >= {"expected_cost", "expected_cost_per_robot", "goal_probability", "blue",
                      "red", "red_strategy"}
    assert d["expected_cost"] == pytest.approx(9.0, abs=1e-7)
    assert (d["blue"], d["red"]) == ("security", "best-response")
    assert d["red_strategy"] == [{"graph": "g1", "probability": 1.0}]
    assert d["goal_probability"] == 1.0


def test_cli_evaluate_equilibrium_and_robots(capsys):
    assert main(["evaluate", TWO, "--blue", "naive", "--red", "stay", "--robots", "2",
                 "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["expected_cost"] == pytest.approx(18.0, abs=1e-7)
    assert d["expected_cost_per_robot"] == pytest.approx(9.0, abs=1e-7)
    assert main(["evaluate", TWO, "--blue", "equilibrium", "--red", "equilibrium"]) == 0
    out = capsys.readouterr().out
    assert "expected cost:    7.49999999" in out and "goal probability: 1" in out


def test_cli_evaluate_infinite_and_errors(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["evaluate", TWO, "--blue", "naive", "--red", "nobody"])
    assert exc.value.code == 2
    assert "invalid choice" in capsys.readouterr().err
    assert main(["evaluate", TWO, "--blue", "equilibrium", "--ammo", "3", "--method", "full",
                 "--max-iter", "1", "--no-polish"]) == 1
    assert "did not close" in capsys.readouterr().err


def test_cli_solve_reports_exploitability(capsys):
    assert main(["solve", TWO, "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert abs(d["exploitability"]) <= 1e-7 and d["goal_probability"] == 1.0
    assert main(["solve", TWO]) == 0
    out = capsys.readouterr().out
    assert "exploitability:" in out and "goal reached:    probability 1" in out


@settings(max_examples=examples(12), deadline=None)
@given(seed=st.integers(0, 10_000), n=st.integers(3, 5), robots=st.integers(1, 2),
       ammo=st.integers(0, 2))
def test_property_best_responses_bracket_fixed_strategies(seed, n, robots, ammo):
    game = JointStateGraph.from_model(random_model(seed, n, robots=robots, ammo=ammo))
    sec, naive = security_policy(game), naive_policy(game, ties="uniform")
    stay, rsec = stay_policy(game), red_security_policy(game)
    J_up = upper_bound(game)
    for blue in (sec, naive):
        worst = red_best_response(game, blue).values
        for red in (stay, rsec):
            assert np.all(evaluate(game, blue, red).values <= worst + 1e-9)
        best_vs_rsec = blue_best_response(game, rsec).values
        assert np.all(best_vs_rsec <= evaluate(game, blue, rsec).values + 1e-9)
    assert np.all(red_best_response(game, sec).values <= J_up[None] + 1e-9)
    np.testing.assert_allclose(blue_best_response(game, stay).values,
                               np.broadcast_to(ammo_zero_values(game), (ammo + 1,) + J_up.shape),
                               rtol=1e-10, atol=1e-10)


def test_vocabulary_values_and_to_dict(two):
    """One name for value arrays (``values``) and ``to_dict`` on every result."""
    _, game = two
    sec = security_policy(game)
    ev = evaluate(game, sec, stay_policy(game))
    assert not hasattr(ev, "cost")
    br = red_best_response(game, sec)
    d = br.to_dict()
    assert d["player"] == "red" and d["value"] == pytest.approx(br.value())
    assert d["strategy"] == br.policy.strategy()
    for name in ("SOLVERS", "EquilibriumCheck", "METHODS", "check_equilibrium", "StateError",
                 "PolicyError"):
        assert name in adgt.__all__ and hasattr(adgt, name)


# ---------------------------------------------------------------------- block-by-block MDPs
BLOCK_CASES = [(0, 5, 1, 1, 1.0), (3, 5, 2, 2, 1.0), (7, 5, 2, 0, "auto"), (12, 6, 1, 2, 0.9),
               (19, 5, 3, 1, 0.95), (5, 6, 2, 3, 1.0)]


def _close_with_infs(x, y):
    np.testing.assert_array_equal(np.isinf(x), np.isinf(y))
    f = np.isfinite(y)
    np.testing.assert_allclose(x[f], y[f], rtol=1e-9, atol=1e-9)


@pytest.mark.slow
@pytest.mark.parametrize("case", BLOCK_CASES, ids=lambda c: "seed{}-n{}-M{}-a{}-g{}".format(*c))
def test_block_best_responses_match_the_full_mdp(case):
    """The block-by-block best responses equal policy iteration on the whole MDP
    (tests/reference_best_response.py), also against trapping and mixed strategies."""
    from reference_best_response import blue_values, red_values

    seed, n, robots, ammo, discount = case
    model = random_model(seed, n, robots=robots, ammo=ammo, discount=discount)
    game = JointStateGraph.from_model(model)
    blue_eq, red_eq = equilibrium_policies(adgt.solve(model, tol=SOLVE_TOL))
    stuck = blue_from_robot_kernel(game, _waiting_kernel(model))
    for blue in (security_policy(game), naive_policy(game, ties="uniform"), blue_eq, stuck):
        br = red_best_response(game, blue)
        _close_with_infs(br.values, red_values(game, blue))
        assert br.converged and br.residual < 1e-8
    for red in (stay_policy(game), red_security_policy(game), red_eq,
                red_best_response(game, naive_policy(game)).policy):
        ref = blue_values(game, red)
        _close_with_infs(blue_best_response(game, red).values, ref)
        for warm in (naive_policy(game), stuck, blue_eq):  # improper warm starts included
            _close_with_infs(blue_best_response(game, red, initial=warm).values, ref)
        assert blue_best_response(game, red, initial=stuck).converged


def _waiting_kernel(model):
    """Every robot waits where it can (an improper strategy at gamma = 1), else moves on."""
    N = model.num_nodes
    kern = np.zeros((N, N))
    for i in range(N):
        if i == model.goal:
            kern[i, i] = 1.0
            continue
        j = i if np.isfinite(model.W[0, i, i]) else int(np.flatnonzero(np.isfinite(
            model.W[0, i]))[0])
        kern[i, j] = 1.0
    return kern


def test_an_improper_warm_start_is_repaired(undiscounted):
    game = undiscounted
    wait = blue_from_robot_table(game, {1: 1, 2: 4, 3: 4})  # waits at 1 forever
    for red in (stay_policy(game), red_security_policy(game)):
        cold = blue_best_response(game, red)
        warm = blue_best_response(game, red, initial=wait)
        np.testing.assert_allclose(warm.values, cold.values, rtol=1e-12)
        assert warm.converged
    rbr = red_best_response(game, security_policy(game))
    again = red_best_response(game, security_policy(game), initial=rbr.policy)
    np.testing.assert_allclose(again.values, rbr.values, rtol=1e-12)
    with pytest.raises(PolicyError, match="initial"):
        blue_best_response(game, stay_policy(game), initial=stay_policy(game))
