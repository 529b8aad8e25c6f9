"""The polish's rounds: stage strategies on the undominated columns, and the start after VI.

``polish._stage_strategies`` solves each stage game on the columns that the certified bracket
does not prove strictly dominated, and re-prunes only the kept columns from round to round.
The strategies it returns must be equilibria of the *full* stage games at V (a dropped column
may not beat them), and the re-pruned sets must be the masks a fresh pruning gives.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import adgt
from adgt import polish
from adgt.stage_games import stage_payoffs, undominated_columns
from conftest import tiny_random_model

MODELS = Path(__file__).resolve().parents[1] / "models"


def _games():
    yield "mixing-with-waiting", adgt.load_model(MODELS / "mixing-with-waiting.yaml")
    yield "random-6-4", tiny_random_model(6, 4, K=3, ammo=2, robots=2)
    yield "random-7-11", tiny_random_model(7, 11, K=2, ammo=2, robots=2)


@pytest.fixture(scope="module", params=list(_games()), ids=lambda g: g[0])
def raw(request):
    return adgt.solve(request.param[1], polish=False)


def _full_certificates(game, V, strat, k, a):
    """min_j (x^T Q)_j and max_i (Q y)_i of every stage game of block (k, a) on ALL columns."""
    Q = stage_payoffs(game, V, k, a)  # (m, A)
    x = strat["red_prob"][a, k][:, list(game.red_rows(k, a))]  # (P, m)
    P = game.num_positions
    b = a * game.num_graphs + k  # block b's states are the flat states b P .. (b + 1) P - 1
    sl = slice(strat["blue_ptr"][b * P], strat["blue_ptr"][(b + 1) * P])
    y = np.zeros(game.num_actions)
    y[strat["blue_act"][sl]] = strat["blue_prob"][sl]
    starts = game.act_ptr[:-1]
    pos = np.repeat(np.arange(game.num_positions), np.diff(game.act_ptr))
    lower = np.minimum.reduceat(np.sum(x[pos].T * Q, axis=0), starts)
    upper = np.max(np.add.reduceat(Q * y, starts, axis=1), axis=0)
    return lower, upper


def test_stage_strategies_on_kept_columns_solve_the_full_stage_games(raw):
    game = raw.game
    L, U = raw.v_lower, raw.v_upper
    V = 0.5 * (L + U)
    strat = polish._stage_strategies(raw, V, L, U, {})
    live = np.arange(game.num_positions) != game.terminal
    for a in range(game.num_ammo):
        for k in range(game.num_graphs):
            lower, upper = _full_certificates(game, V, strat, k, a)
            scale = np.maximum(1.0, np.abs(upper[live]))
            # an equilibrium of the full stage game: its certificate closes over all columns
            assert np.all((upper[live] - lower[live]) / scale <= 1e-9), (a, k)


def test_re_pruning_the_kept_columns_gives_the_fresh_mask(raw):
    game = raw.game
    L, U = 0.8 * raw.v_lower, 1.25 * raw.v_upper  # wider (values are >= 0)
    warm: dict = {}
    polish._stage_strategies(raw, 0.5 * (L + U), L, U, warm)
    first = {key: val[0].copy() for key, val in warm.items()}
    pol = adgt.solve(raw.model, polish="full")  # a narrower certified bracket, same game
    L2, U2 = np.maximum(L, pol.v_lower), np.minimum(U, pol.v_upper)
    polish._stage_strategies(raw, 0.5 * (L2 + U2), L2, U2, warm)
    assert len(warm) == game.num_ammo * game.num_graphs
    for (a, k), (idx, _ptr, _basis) in warm.items():
        fresh = np.flatnonzero(undominated_columns(game, L2, U2, k, a))
        assert np.array_equal(idx, fresh), (a, k)
        assert np.all(np.isin(idx, first[(a, k)]))
    # the narrower bracket did drop columns, so the test compares two different prunings
    assert sum(v[0].size for v in warm.values()) < sum(v.size for v in first.values())


@pytest.fixture
def br_calls(monkeypatch) -> list:
    """One entry per pair of best responses the polish computes: True for round 0 (the
    returned strategies), False for a later round."""
    calls: list = []
    real = polish._best_responses

    def counted(*args, **kw):
        calls.append(args[1] is None)
        return real(*args, **kw)

    monkeypatch.setattr(polish, "_best_responses", counted)
    return calls


def test_skipping_round_zero_saves_a_pair_of_best_responses(raw, br_calls):
    calls = br_calls
    out = polish.polish_bracket(raw, rounds=2, from_strategies=False)
    assert calls and not any(calls)  # round 0 never ran
    assert len(calls) <= 2
    calls.clear()
    polish.polish_bracket(raw, rounds=2)
    assert calls[0]  # the default starts with the returned strategies
    # still a proved bracket inside the value-iteration one
    ver = adgt.certify.verify_bracket(out.game, out.v_lower, out.v_upper, out.red_prob,
                                      out.blue_ptr, out.blue_act, out.blue_prob)
    assert ver.ok
    assert np.all(out.v_lower >= raw.v_lower) and np.all(out.v_upper <= raw.v_upper)


def test_the_stop_rule_counts_rounds_and_running_longer_only_narrows(raw, br_calls):
    calls = br_calls
    halving = polish.polish_bracket(raw, rounds=polish.POLISH_ROUNDS, progress=0.5,
                                    target=polish.POLISH_TARGET, from_strategies=False)
    n_halving, calls[:] = len(calls), []
    default = polish.polish_bracket(raw, rounds=polish.POLISH_ROUNDS,
                                    progress=polish.POLISH_PROGRESS,
                                    target=polish.POLISH_TARGET, from_strategies=False)
    n_default = len(calls)
    # every pair of best responses ran for a round; an accepted round is counted
    assert 1 <= halving.stage_stats["polish_rounds"] <= n_halving <= polish.POLISH_ROUNDS
    assert 1 <= default.stage_stats["polish_rounds"] <= n_default <= polish.POLISH_ROUNDS
    assert n_default >= n_halving
    # the rounds are deterministic, so the looser stop runs the same rounds and then more:
    # a bracket inside the other at every state, never a different one
    assert np.all(default.v_lower >= halving.v_lower)
    assert np.all(default.v_upper <= halving.v_upper)
    sol = adgt.solve(raw.model, polish="full")
    assert sol.stage_stats["polish_rounds"] == default.stage_stats["polish_rounds"]
    assert "polish_rounds" not in raw.stage_stats  # polish=False: no rounds
