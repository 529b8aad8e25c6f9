"""Numerical edge cases: degenerate matrix games, extreme weights, near-zero waits, gamma.

Independent checks: ``scipy.optimize.linprog`` for stage games, and for whole games a plain
Shapley iteration from the super-solution (worst-case distances) written from the paper, with
linprog stage games. Strategies must be probability vectors (non-negative, summing to 1) at
every state.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import adgt
from adgt.bounds import worst_case_distances
from adgt.matrix_games import SOLVERS, solve_matrix_game
from conftest import examples, lp_value

pytestmark = pytest.mark.filterwarnings("ignore::adgt.ModelWarning")

TOL = 1e-9  # relative, for stage games
GAME_TOL = 1e-6  # relative, for whole games (the solver certifies 1e-7)


def check_stage(Q: np.ndarray, solver: str) -> None:
    sol = solve_matrix_game(Q, solver=solver)
    x, y = np.asarray(sol.row_strategy), np.asarray(sol.col_strategy)
    scale = max(1.0, float(np.abs(Q).max()))
    for p in (x, y):
        assert p.min() >= 0.0
        assert abs(p.sum() - 1.0) <= 1e-12
    assert x.shape == (Q.shape[0],) and y.shape == (Q.shape[1],)
    # certificate: red guarantees min(x^T Q), blue concedes at most max(Q y)
    lo, up = float((x @ Q).min()), float((Q @ y).max())
    assert up - lo <= TOL * scale
    assert lo - TOL * scale <= lp_value(Q) <= up + TOL * scale
    assert sol.value == pytest.approx(lp_value(Q), rel=TOL, abs=TOL * scale)


DEGENERATE = {
    "1x1": np.array([[3.0]]),
    "single row": np.array([[4.0, 2.0, 2.0, 7.0]]),
    "single column": np.array([[4.0], [2.0], [9.0]]),
    "all equal": np.full((3, 4), 5.0),
    "all zero": np.zeros((2, 2)),
    "duplicate columns": np.array([[9.0, 6.0, 6.0, 9.0], [3.0, 12.0, 12.0, 3.0]]),
    "duplicate rows": np.array([[9.0, 6.0], [9.0, 6.0], [3.0, 12.0]]),
    "ties, saddle": np.array([[1.0, 1.0], [1.0, 1.0], [0.0, 2.0]]),
    "dominated": np.array([[1.0, 5.0], [2.0, 6.0]]),
    "rps shifted": np.array([[1.0, 2.0, 0.0], [0.0, 1.0, 2.0], [2.0, 0.0, 1.0]]),
    "tiny scale": 1e-6 * np.array([[9.0, 6.0], [3.0, 12.0]]),
    "huge scale": 1e6 * np.array([[9.0, 6.0], [3.0, 12.0]]),
    "spread": np.array([[1e-6, 1e6], [1e6, 1e-6]]),
    "near singular": np.array([[1.0, 1.0 + 1e-12], [1.0 + 1e-12, 1.0]]),
    "two-branches stage": np.array([[9.0, 6.0], [3.0, 12.0]]),
}


@pytest.mark.parametrize("solver", SOLVERS)
@pytest.mark.parametrize("name", list(DEGENERATE))
def test_degenerate_stage_games(name, solver):
    check_stage(DEGENERATE[name], solver)


def test_two_branches_stage_strategy():
    sol = solve_matrix_game(DEGENERATE["two-branches stage"])
    assert np.allclose(sol.row_strategy, [0.75, 0.25], atol=1e-12)
    assert np.allclose(sol.col_strategy, [0.5, 0.5], atol=1e-12)


@pytest.mark.slow
@settings(max_examples=examples(40), deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(m=st.integers(1, 4), n=st.integers(1, 5), data=st.data())
def test_random_tied_stage_games(m, n, data):
    # small integer payoffs force ties; repeated columns force degenerate supports
    vals = data.draw(st.lists(st.integers(0, 3), min_size=m * n, max_size=m * n))
    Q = np.array(vals, dtype=float).reshape(m, n)
    if n > 1 and data.draw(st.booleans()):
        Q[:, -1] = Q[:, 0]
    scale = data.draw(st.sampled_from([1e-6, 1.0, 1e6]))
    check_stage(Q * scale, "exact")


# ---------------------------------------------------------------------- whole games
def reference_value(model: adgt.Model, sweeps: int = 300) -> tuple[float, bool]:
    """Shapley iteration for one robot, from the super-solution U0 = d_Wbar (decreasing).

    Returns ``(value, converged)``; when not converged the value is still an upper bound of
    the game value (every iterate is a super-solution).
    """
    assert model.robots == 1
    W, K, N, goal, gamma = model.W, model.num_graphs, model.num_nodes, model.goal, model.discount
    succ = [np.flatnonzero(np.isfinite(W[0, i])) if i != goal else np.array([goal])
            for i in range(N)]
    A1 = model.ammo + 1
    V = np.broadcast_to(worst_case_distances(model), (A1, K, N)).copy()
    V[:, :, goal] = 0.0
    for _ in range(sweeps):
        new = V.copy()
        for a in range(A1):
            for k in range(K):
                rows = model.red_moves[k] if a > 0 else (k,)
                for i in range(N):
                    if i == goal:
                        continue
                    cols = succ[i]
                    Q = np.array([[W[k, i, j] + gamma * V[a if r == k else a - 1, r, j]
                                   for j in cols] for r in rows])
                    val = Q.min() if Q.shape[0] == 1 else lp_value(Q)
                    new[a, k, i] = min(val, V[a, k, i])  # stay a super-solution
        done = np.max(np.abs(new - V)) <= 1e-13 * max(1.0, np.abs(V).max())
        V = new
        if done:
            break
    return float(V[model.ammo, model.start_graph, model.start_positions[0]]), bool(done)


def _two(**over) -> adgt.Model:
    from pathlib import Path

    m = adgt.load_model(Path(__file__).resolve().parents[1] / "models" / "two-branches.yaml")
    return m.with_(**over) if over else m


def _spread_model(discount: float | str = "auto", wait: float = 1e-3) -> adgt.Model:
    return adgt.Model.from_dict({
        "name": "spread", "goal": "g", "graphs": ["lo", "hi"],
        "edges": [
            {"from": "s", "to": "a", "weights": [1e-6, 1e6]},
            {"from": "s", "to": "b", "weights": [1e6, 1e-6]},
            {"from": "a", "to": "g", "weights": [1e-6, 1e3]},
            {"from": "b", "to": "g", "weights": [1e3, 1e-6]},
            {"from": "s", "to": "g", "weights": [2e5, 2e5]},
        ],
        "wait_cost": wait, "red": {"ammo": 2}, "start": {"positions": ["s"]},
        "discount": discount,
    })


GAMES = {
    "two-branches": lambda: _two(),
    "two-branches gamma=1": lambda: _two(discount=1),
    "two-branches gamma=0.5": lambda: _two(discount=0.5),
    "two-branches gamma=0.05": lambda: _two(discount=0.05),
    "weights x 1e-6": lambda: _two(weight_scale=1e-6),
    "weights x 1e6": lambda: _two(weight_scale=1e6),
    "spread 1e-6..1e6": lambda: _spread_model(),
    "spread gamma=1": lambda: _spread_model(discount=1),
    "spread gamma=0.5": lambda: _spread_model(discount=0.5),
    "near-zero wait": lambda: _two(discount=1).with_(wait_cost=1e-9),
    "near-zero wait auto": lambda: _two().with_(wait_cost=1e-12),
    "ammo 3, gamma 0.9": lambda: _two(ammo=3, discount=0.9),
}


def _probability_vectors(sol: adgt.SolveResult) -> None:
    red = sol.red_prob
    assert red.min() >= 0.0
    assert np.all(np.abs(red.sum(axis=-1) - 1.0) <= 1e-12)
    probs = sol.blue_prob
    assert probs.min() >= 0.0
    sums = np.add.reduceat(probs, sol.blue_ptr[:-1]) if probs.size else probs
    assert np.all(np.diff(sol.blue_ptr) >= 1)
    assert np.all(np.abs(sums - 1.0) <= 1e-12)


@pytest.mark.slow
@pytest.mark.parametrize("name", list(GAMES))
def test_whole_game_bracket_contains_reference(name):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", adgt.ModelWarning)
        warnings.simplefilter("ignore", adgt.ConvergenceWarning)
        model = GAMES[name]()
        sol = adgt.solve(model, max_iter=300)
    # the bracket is certified whether or not it closed
    lo, up = sol.interval()
    ref, exact = reference_value(model)
    slack = GAME_TOL * max(abs(ref), 1e-300)
    assert lo - slack <= ref, (lo, ref, up)  # ref >= V* always
    if exact:
        assert ref <= up + slack, (lo, ref, up)
    assert np.all(sol.v_lower <= sol.v_upper)
    assert np.all(np.isfinite(sol.v_upper))
    _probability_vectors(sol)
    assert sol.converged, (name, lo, up)


@pytest.mark.parametrize("c", [1e-6, 1e6])
def test_scaling_weights_scales_the_value(c):
    base = adgt.solve(_two()).value()
    assert adgt.solve(_two(weight_scale=c)).value() == pytest.approx(c * base, rel=1e-9)


def test_two_branches_value_at_gamma_1():
    assert adgt.solve(_two(discount=1)).value() == pytest.approx(7.5, abs=1e-9)
