"""The certified solver against truth: hand-solved games, independent methods, theorems."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import adgt
from adgt.bounds import discounted_distances, shortest_distances
from adgt.stage_games import stage_payoffs
from conftest import examples, tiny_random_model

TOL = 1e-7


def test_two_branches_hand_solution(two_branches):
    sol = adgt.solve(two_branches.with_(discount=1))
    assert sol.converged
    lo, up = sol.interval()
    assert lo <= 7.5 <= up and up - lo <= 1e-9
    assert sol.value() == pytest.approx(7.5, abs=1e-9)
    assert sol.bounds() == pytest.approx((6.0, 9.0))
    strat = sol.strategies()
    blue = {tuple(map(tuple, e["moves"])): e["probability"] for e in strat["blue"]}
    assert blue == pytest.approx({((1, 2),): 0.5, ((1, 3),): 0.5}, abs=1e-9)
    red = {e["graph"]: e["probability"] for e in strat["red"]}
    assert red == pytest.approx({"g1": 0.75, "g2": 0.25}, abs=1e-9)


def test_two_branches_paper_discount(two_branches):
    sol = adgt.solve(two_branches)  # discount: auto = 1 - 1e-9
    lo, up = sol.interval()
    assert lo <= up and (up - lo) <= TOL * up
    assert sol.value() == pytest.approx(7.5, abs=1e-7)
    assert sol.to_dict()["value_interval"][0] <= sol.to_dict()["value"] <= \
        sol.to_dict()["value_interval"][1]


@pytest.mark.slow
@pytest.mark.parametrize("solver", ["clarabel", "highs"])
@pytest.mark.parametrize("method", ["layered", "full"])
def test_methods_and_backends_agree(method, solver):
    for seed in range(3):
        model = tiny_random_model(5, seed, K=3, ammo=2)
        ref = adgt.solve(model, method="layered", solver="clarabel")
        sol = adgt.solve(model, method=method, solver=solver)
        # both brackets contain V*, hence they must overlap, and both are narrow
        assert sol.converged and ref.converged
        assert np.all(sol.v_lower <= ref.v_upper + 1e-9)
        assert np.all(ref.v_lower <= sol.v_upper + 1e-9)
        assert sol.value() == pytest.approx(ref.value(), rel=2 * TOL)


@pytest.mark.parametrize("seed", range(3))
def test_reduced_equals_distinguishable(seed):
    model = tiny_random_model(4, seed, K=2, ammo=1, robots=2)
    model = model.with_(positions=[0, 1])
    red = adgt.solve(model, reduce=True)
    dis = adgt.solve(model, reduce=False)
    assert red.game.num_positions < dis.game.num_positions
    assert red.value() == pytest.approx(dis.value(), rel=2 * TOL)
    # every distinguishable state has the value of its multiset
    for p, nodes in enumerate(dis.game.positions):
        q = red.game.position_index(nodes)
        assert np.allclose(dis.v[:, :, p], red.v[:, :, q], rtol=2 * TOL, atol=1e-9)


@pytest.mark.parametrize("gamma", [1.0, 0.9, 0.3])
def test_ammo_zero_is_discounted_shortest_path(gamma):
    model = tiny_random_model(6, 7, K=3, ammo=0, robots=2, discount=gamma)
    sol = adgt.solve(model)
    for k in range(3):
        d = discounted_distances(model, k)
        expected = d[sol.game.positions].sum(axis=1)
        assert np.allclose(sol.v[0, k], expected, rtol=1e-12, atol=1e-12)
    if gamma == 1.0:
        assert np.allclose(discounted_distances(model, 0), shortest_distances(model, model.W[0]))


def test_discounted_distance_prefers_waiting_forever_when_cheap():
    # a single expensive edge: at gamma = 0.5 waiting forever costs 1/(1-0.5) = 2 < 10
    spec = {"name": "w", "goal": 2, "graphs": ["a"], "wait_cost": 1, "red": {"ammo": 0},
            "edges": [{"from": 1, "to": 2, "weights": [10]}], "start": {"positions": [1]},
            "discount": 0.5}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", adgt.ModelWarning)
        model = adgt.Model.from_dict(spec)
        sol = adgt.solve(model)
    assert sol.value() == pytest.approx(2.0, abs=1e-12)


@pytest.mark.parametrize("seed", range(4))
def test_bounds_and_monotone_in_ammo(seed):
    model = tiny_random_model(5, seed, K=3, ammo=3, discount="auto")
    sol = adgt.solve(model)
    assert sol.converged
    v = sol.v
    assert np.all(sol.bound_lower <= sol.v_upper + 1e-9)
    assert np.all(sol.v_lower <= sol.bound_upper + 1e-9)
    assert np.all(np.diff(v, axis=0) >= -2 * TOL * np.abs(v[1:]) - 1e-12)


def test_start_state_strategies_are_stage_equilibrium():
    model = tiny_random_model(6, 3, K=3, ammo=2)
    sol = adgt.solve(model)
    a, k, p = sol.game.start_state
    Q = stage_payoffs(sol.game, sol.v, k, a)
    lo, hi = sol.game.act_ptr[p], sol.game.act_ptr[p + 1]
    Qp = Q[:, lo:hi]
    rows = list(sol.game.red_rows(k, a))
    x = sol.red_prob[a, k, p][rows]
    acts, probs = sol.blue_strategy(a, k, p)
    y = np.zeros(hi - lo)
    y[acts - lo] = probs
    assert x.sum() == pytest.approx(1) and y.sum() == pytest.approx(1)
    assert np.all(x >= 0) and np.all(y >= 0)
    value = sol.value()
    assert (Qp @ y).max() - value <= 1e-7 * value
    assert value - (x @ Qp).min() <= 1e-7 * value


@settings(max_examples=examples(8), deadline=None)
@given(seed=st.integers(0, 10_000), scale=st.sampled_from([0.5, 3.0, 10.0]))
def test_value_scales_with_weights(seed, scale):
    model = tiny_random_model(4, seed, K=2, ammo=1)
    v1 = adgt.solve(model).value()
    v2 = adgt.solve(model.with_(weight_scale=scale)).value()
    assert v2 == pytest.approx(scale * v1, rel=3 * TOL)


def test_strategies_are_probability_vectors():
    model = tiny_random_model(5, 11, K=3, ammo=2, robots=2)
    sol = adgt.solve(model)
    assert np.all(sol.red_prob >= 0)
    assert np.allclose(sol.red_prob.sum(axis=-1), 1.0)
    sums = np.add.reduceat(sol.blue_prob, sol.blue_ptr[:-1])
    assert np.allclose(sums, 1.0) and np.all(sol.blue_prob >= 0)


def test_not_converged_reports_bracket_and_warns(two_branches):
    model = two_branches.with_(discount=1, ammo=3)
    with pytest.warns(adgt.ConvergenceWarning, match="bracket"):
        sol = adgt.solve(model, method="full", max_iter=1, polish=False)
    assert not sol.converged
    lo, up = sol.interval()
    assert lo <= 7.5 <= up
    with pytest.raises(adgt.AdgtError, match="did not close"):
        sol.value()
    assert sol.to_dict()["value"] is None


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"method": "vi"}, "method: unknown method 'vi'"),
    ({"solver": "gurobi"}, "solver: unknown solver 'gurobi'"),
    ({"tol": 0.0}, "tol: must be a number in"),
    ({"max_iter": 0}, "max_iter: must be an integer"),
])
def test_bad_options(two_branches, kwargs, match):
    with pytest.raises(adgt.OptionError, match=match):
        adgt.solve(two_branches, **kwargs)


def test_polished_bracket_is_the_best_response_bracket():
    from adgt.evaluation import exploitability

    model = tiny_random_model(6, 4, K=3, ammo=2, robots=2)
    raw = adgt.solve(model, polish=False)
    sol = adgt.solve(model)
    assert sol.polished and not raw.polished
    # never wider than the value-iteration bracket, and both contain V*
    assert np.all(sol.v_lower >= raw.v_lower - 1e-12) and np.all(sol.v_upper <= raw.v_upper + 1e-12)
    lo, up = sol.interval()
    assert up - lo == pytest.approx(exploitability(sol), abs=1e-10 * up)
    assert lo <= raw.value() + 1e-9 and raw.value() <= up + TOL * up


def test_parallel_subgames_match_serial_bit_for_bit():
    from concurrent.futures import ProcessPoolExecutor

    model = tiny_random_model(5, 8, K=3, ammo=2, robots=2)
    serial = adgt.solve(model, polish=False)
    with ProcessPoolExecutor(2) as pool:
        par = adgt.solve(model, polish=False, executor=pool)
    assert np.array_equal(serial.v_lower, par.v_lower)
    assert np.array_equal(serial.v_upper, par.v_upper)
    assert np.array_equal(serial.red_prob, par.red_prob)
    assert np.array_equal(serial.blue_act, par.blue_act)
    assert np.array_equal(serial.blue_prob, par.blue_prob)
    assert serial.num_iter == par.num_iter and serial.history == par.history
    def counts(stats):  # timings differ between runs
        return {k: v for k, v in stats.items() if not k.endswith("seconds")}

    assert counts(serial.stage_stats) == counts(par.stage_stats)


@pytest.mark.parametrize("polish", [False, True])
def test_thread_parallel_subgames_match_serial_bit_for_bit(polish):
    # threads share L, U and the game: each sub-game writes only its own (alpha, k) rows
    from concurrent.futures import ThreadPoolExecutor

    model = tiny_random_model(6, 9, K=3, ammo=2, robots=2)
    serial = adgt.solve(model, polish=polish)
    with ThreadPoolExecutor(3) as pool:
        par = adgt.solve(model, polish=polish, executor=pool)
    for name in ("v_lower", "v_upper", "red_prob", "blue_ptr", "blue_act", "blue_prob"):
        a, b = getattr(serial, name), getattr(par, name)
        assert a.dtype == b.dtype and np.array_equal(a.view(np.uint8), b.view(np.uint8)), name
    assert serial.num_iter == par.num_iter and serial.history == par.history


@pytest.mark.parametrize("polish", [False, True])
def test_workers_threads_match_serial_bit_for_bit(polish, monkeypatch):
    # solve(workers=N): the count, the build and the sub-games on threads; the serial bits
    import adgt.shapley as shapley_mod
    import adgt.state_space as state_space_mod

    model = tiny_random_model(6, 9, K=3, ammo=2, robots=2)
    serial = adgt.solve(model, polish=polish)
    pools = []
    real = shapley_mod.ThreadPoolExecutor

    def spy(n, **kw):
        pools.append(n)
        return real(n, **kw)

    monkeypatch.setattr(shapley_mod, "ThreadPoolExecutor", spy)
    monkeypatch.setattr(state_space_mod, "THREAD_MIN_CANDIDATES", 0)  # threads for any batch
    par = adgt.solve(model, polish=polish, workers=3)
    assert pools == [3]  # the sub-games' pool
    for name in ("v_lower", "v_upper", "red_prob", "blue_ptr", "blue_act", "blue_prob"):
        a, b = getattr(serial, name), getattr(par, name)
        assert a.dtype == b.dtype and np.array_equal(a.view(np.uint8), b.view(np.uint8)), name
    assert serial.num_iter == par.num_iter and serial.history == par.history
    for name in ("act_ptr", "act_next", "act_cost", "positions"):
        a, b = getattr(serial.game, name), getattr(par.game, name)
        assert a.flags.f_contiguous == b.flags.f_contiguous, name
        assert np.array_equal(np.ascontiguousarray(a).view(np.uint8),
                              np.ascontiguousarray(b).view(np.uint8)), name


@pytest.mark.parametrize("bad", [0, -1, 1.5, True, "2", None])
def test_workers_must_be_a_positive_integer(bad):
    with pytest.raises(adgt.OptionError, match=r"^workers: must be an integer >= 1, got "):
        adgt.solve(tiny_random_model(4, 5, K=2, ammo=1, robots=1), workers=bad)


@pytest.mark.slow
def test_many_indistinguishable_robots_use_count_keys():
    # 3**40 joint positions do not fit an int64 key; the 861 multisets do (counts in base 41)
    spec = {"name": "many", "goal": 3, "graphs": ["a", "b"], "wait_cost": 1,
            "edges": [{"from": 1, "to": 2, "weights": [1, 3]},
                      {"from": 2, "to": 3, "weights": [2, 1]},
                      {"from": 1, "to": 3, "weights": [4, 4]}],
            "red": {"ammo": 0}, "robots": 40, "start": {"positions": [1]}, "discount": 1}
    model = adgt.Model.from_dict(spec)
    sol = adgt.solve(model)
    assert sol.game.num_positions == 861
    assert sol.value() == pytest.approx(40 * adgt.solve(model.with_(robots=1)).value())
    assert sol.game.position_index([0] * 20 + [1] * 20) >= 0


@pytest.mark.parametrize("seed", [0, 3])
def test_bellman_operator_is_the_value_of_every_stage_game(seed):
    """bellman_operator (stage games in factored form, solved and certified in one compiled
    loop) against scipy's LP on the materialised stage games, at a random V."""
    from adgt.shapley import bellman_operator
    from conftest import lp_value

    model = tiny_random_model(5, seed, K=3, ammo=2, robots=2)
    game = adgt.JointStateGraph.from_model(model)
    rng = np.random.default_rng(seed)
    V = rng.random((game.num_ammo, game.num_graphs, game.num_positions)) * 10.0
    TV, lo, up = bellman_operator(game, V)
    # floating-point certificate sums (outward rounding comes later, in the iteration): the
    # same value up to round-off
    assert np.all(lo <= up + 1e-12 * np.maximum(1.0, np.abs(up)))
    for a in range(game.num_ammo):
        for k in range(game.num_graphs):
            Q = stage_payoffs(game, V, k, a)
            for p in range(game.num_positions):
                want = lp_value(Q[:, game.act_ptr[p]:game.act_ptr[p + 1]])
                assert lo[a, k, p] - 1e-9 * max(1.0, abs(want)) <= want
                assert want <= up[a, k, p] + 1e-9 * max(1.0, abs(want))
                assert TV[a, k, p] == pytest.approx(want, rel=1e-9, abs=1e-9)


def test_closed_states_are_left_out_of_the_sweeps(monkeypatch):
    """The default sweeps (goal-distance order, states closed to a tenth of the target left
    out) solve fewer stage games than sweeps of every state, and their bracket is still
    proved, meets tol and contains the value; ``polish="full"`` sweeps every state, so its
    bracket does not depend on the threshold."""
    from adgt import shapley as shapley_mod
    from adgt.generators import random_model

    model = random_model(7, seed=1, robots=2, ammo=3, num_graphs=3, weights=(2, 4, 8))
    tight = adgt.solve(model, polish="full")
    default, runs = shapley_mod.SKIP_CLOSED, {}
    for skip in (0.0, default):
        monkeypatch.setattr(shapley_mod, "SKIP_CLOSED", skip)
        res = runs[skip] = adgt.solve(model)
        assert res.converged and res.stage_stats["verified"] and res.gap <= res.tol
        assert np.all(res.v_lower <= tight.v_upper) and np.all(res.v_upper >= tight.v_lower)
        again = adgt.solve(model, polish="full")
        np.testing.assert_array_equal(again.v_lower, tight.v_lower)
        np.testing.assert_array_equal(again.v_upper, tight.v_upper)
    assert runs[default].stage_stats["games"] < runs[0.0].stage_stats["games"]
