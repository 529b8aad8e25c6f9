"""The self-loop step of value iteration (``adgt.shapley._self_loop_step``).

Where red stays and blue waits, the plain update closes a state's error only by the factor
rho = P(stay) P(wait) per sweep; the self-loop step re-solves the stage game with a Newton
prediction of the state's own fixed point and keeps it only where red's (blue's) certificate
proves it. Checked here: the re-solve is the plain stage game when nothing is predicted,
it cuts sweeps, and overshooting predictions are rejected (exact oracle at every state).
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from test_exact_oracle import NUM_GAMES, family_case

import adgt
from adgt import shapley
from adgt.matrix_games import BlockSolver
from adgt.stage_games import value_rows
from adgt.state_space import JointStateGraph


def _solve(model, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return adgt.solve(model, **kw)


def _waiting_model() -> adgt.Model:
    return adgt.random_model(8, seed=3, robots=2, ammo=3)


def test_resolve_with_the_current_value_is_the_plain_solve():
    """With ``cand`` equal to the state's own value the re-solve gets bit for bit the
    payoffs, strategies and certificates of the plain stage games (own columns of V)."""
    model = _waiting_model()
    sol = _solve(model, tol=1e-3, polish=False)
    game = sol.game
    a, k = 2, 0
    rows = game.red_rows(k, a)
    rs = rows.index(k)
    V = value_rows(game, sol.v_upper, k, a)
    P = game.num_positions
    bs = BlockSolver("exact")
    plain = bs.solve_factored(V, game.act_next, game.act_cost[:, k], model.discount,
                              game.act_ptr)
    sel = np.arange(0, P, 3)
    sol2, sptr, cols = shapley._self_loop_step(
        bs, V, game.act_next, np.ascontiguousarray(game.act_cost[:, k]), model.discount,
        game.act_ptr, 0, rs, sel, V[rs, sel].copy(), plain.warm, lambda g: f"game {g}")
    assert np.array_equal(sol2.lower, plain.lower[sel])
    assert np.array_equal(sol2.upper, plain.upper[sel])
    assert np.array_equal(sol2.x, plain.x[sel])
    assert np.array_equal(sol2.y, plain.y[cols])
    # a higher own value raises the payoffs of the wait column only: the certificates rise
    sol3, _, _ = shapley._self_loop_step(
        bs, V, game.act_next, np.ascontiguousarray(game.act_cost[:, k]), model.discount,
        game.act_ptr, 0, rs, sel, V[rs, sel] + 50.0, plain.warm, lambda g: f"game {g}")
    assert np.all(sol3.upper >= plain.upper[sel])
    assert np.any(sol3.upper > plain.upper[sel])


def test_self_loop_steps_cut_sweeps(monkeypatch):
    """Fewer sweeps with the steps than without, both brackets verified and overlapping."""
    model = _waiting_model()
    game = JointStateGraph.from_model(model)
    with_steps = _solve(model, tol=1e-6, game=game, polish=False)
    monkeypatch.setattr(shapley, "SELF_LOOP_MIN", 2.0)  # never tried
    without = _solve(model, tol=1e-6, game=game, polish=False)
    assert with_steps.converged and without.converged
    assert with_steps.stage_stats["verified"] and without.stage_stats["verified"]
    assert with_steps.num_iter < 0.85 * without.num_iter, (with_steps.num_iter,
                                                          without.num_iter)
    assert np.all(with_steps.v_lower <= without.v_upper)
    assert np.all(without.v_lower <= with_steps.v_upper)


@pytest.mark.slow
@pytest.mark.parametrize("reach", [1.5, 4.0])
def test_overshooting_steps_are_rejected(monkeypatch, reach):
    """Predictions past the fixed point fail their certificate: with the step pushed beyond
    it the bracket still contains the exact value at every state of the oracle's family."""
    calls = []
    inner = shapley._self_loop_step

    def counted(*args):
        calls.append(args[8].size)
        return inner(*args)

    monkeypatch.setattr(shapley, "SELF_LOOP_REACH", reach)
    monkeypatch.setattr(shapley, "_self_loop_step", counted)
    for seed in range(0, NUM_GAMES, 6):
        case = family_case.__wrapped__(seed)
        assert case["verdict"] != "fails", case["detail"]
    assert sum(calls) > 20  # the steps were tried
