"""Sampled trajectories and Monte Carlo estimates against the exact evaluation."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import adgt
from adgt.best_response import red_best_response
from adgt.cli import main
from adgt.errors import OptionError
from adgt.evaluation import evaluate
from adgt.policy import (
    blue_from_robot_table,
    equilibrium_policies,
    naive_policy,
    security_policy,
    stay_policy,
)
from adgt.simulation import monte_carlo, simulate
from adgt.state_space import JointStateGraph

ROOT = Path(__file__).resolve().parents[1]
TWO = str(ROOT / "models" / "two-branches.yaml")

# A small game where both players mix at several states (two robots, ammo 2).
MIXING = {
    "name": "mixing", "goal": 5, "graphs": ["g1", "g2", "g3"], "wait_cost": 1,
    "edges": [{"from": u, "to": v, "weights": w} for u, v, w in [
        (1, 2, [1, 4, 2]), (1, 3, [4, 1, 2]), (2, 4, [2, 8, 4]), (3, 4, [8, 2, 4]),
        (2, 5, [8, 2, 4]), (3, 5, [2, 8, 4]), (4, 5, [2, 4, 8]),
    ]],
    "red": {"ammo": 2, "moves": "complete"}, "robots": 2,
    "start": {"positions": [1], "graph": "g1"},
}


@pytest.fixture(scope="module")
def two():
    sol = adgt.solve(adgt.load_model(TWO))
    return sol.game, *equilibrium_policies(sol)


@pytest.fixture(scope="module")
def mixing():
    sol = adgt.solve(adgt.Model.from_dict(MIXING))
    return sol.game, *equilibrium_policies(sol)


def test_deterministic_trajectory_is_the_hand_path(two):
    game, _, _ = two
    run = simulate(game, security_policy(game), stay_policy(game), seed=0)
    assert run.positions == [(1,), (2,), (4,)]
    assert run.graphs == ["g1", "g1", "g1"]
    assert run.ammo == [1, 1, 1]
    assert run.cost == [0.0, 1.0, 9.0]
    assert run.discounted_cost[-1] == pytest.approx(1 + 8 * game.model.discount)
    assert run.reached_goal and run.num_steps == 2
    lines = run.table().splitlines()
    assert lines[0].split() == ["t", "positions", "graph", "ammo", "cost"]
    assert lines[-1].split() == ["2", "[4]", "g1", "1", "9"]


def test_trajectory_rows_are_legal_moves_with_their_costs(mixing):
    game, blue, red = mixing
    model = game.model
    W = model.W
    for seed in range(5):
        run = simulate(game, blue, red, seed=seed)
        assert run.reached_goal
        for t in range(run.num_steps):
            k = model.graph_index(run.graphs[t])
            a, a2 = run.ammo[t], run.ammo[t + 1]
            assert a2 == a - (run.graphs[t + 1] != run.graphs[t])
            assert a2 >= 0
            frm = [model.node_index(x) for x in run.positions[t]]
            to = [model.node_index(x) for x in run.positions[t + 1]]
            step = W[k, frm, to]
            assert np.all(np.isfinite(step))  # every robot follows an edge
            assert run.cost[t + 1] - run.cost[t] == pytest.approx(step.sum())


def test_seed_reproducibility(mixing):
    game, blue, red = mixing
    a = simulate(game, blue, red, seed=42)
    b = simulate(game, blue, red, seed=np.random.default_rng(42))
    assert a.rows() == b.rows()
    m1 = monte_carlo(game, blue, red, runs=200, seed=7)
    m2 = monte_carlo(game, blue, red, runs=200, seed=7)
    assert m1 == m2


@pytest.mark.parametrize("pair", ["equilibrium", "naive-vs-best-response", "security-vs-stay"])
def test_monte_carlo_agrees_with_exact_evaluation(mixing, pair):
    game, blue, red = mixing
    if pair == "naive-vs-best-response":
        blue = naive_policy(game, ties="uniform")
        red = red_best_response(game, blue).policy
    elif pair == "security-vs-stay":
        blue, red = security_policy(game), stay_policy(game)
    exact = evaluate(game, blue, red).value()
    mc = monte_carlo(game, blue, red, runs=4000, seed=2024)
    assert mc.goal_fraction == 1.0
    # fixed seed: deterministic; 4 standard errors (or round-off for a deterministic pair)
    assert abs(mc.mean - exact) <= 4 * mc.stderr + 1e-9
    if pair == "equilibrium":
        assert mc.stderr > 0.01  # the pair really mixes
        assert mc.ci[0] < exact < mc.ci[1]


def test_monte_carlo_geometric_waiting_undiscounted():
    game = JointStateGraph.from_model(adgt.load_model(TWO).with_(discount=1))
    pol = blue_from_robot_table(game, {1: {1: 0.5, 2: 0.5}, 2: 4, 3: 4})
    mc = monte_carlo(game, pol, stay_policy(game), runs=5000, seed=3)
    assert abs(mc.mean - 10.0) <= 4 * mc.stderr  # exact: 10
    assert mc.mean_steps == pytest.approx(3.0, abs=4 * 1.5 / np.sqrt(5000))  # 1 + 2 waits/2


def test_truncated_runs_are_reported():
    game = JointStateGraph.from_model(adgt.load_model(TWO))
    wait = blue_from_robot_table(game, {1: 1, 2: 4, 3: 4})
    run = simulate(game, wait, stay_policy(game), seed=0, max_steps=5)
    assert not run.reached_goal and run.num_steps == 5
    assert run.cost[-1] == 5.0
    assert "stopped after 5 steps" in run.table()
    mc = monte_carlo(game, wait, stay_policy(game), runs=10, seed=0, max_steps=7)
    assert mc.goal_fraction == 0.0 and mc.mean_steps == 7.0


def test_simulate_from_a_given_state(two):
    game, blue, red = two
    run = simulate(game, blue, red, seed=1, start=([3], "g2", 0))
    assert run.positions == [(3,), (4,)] and run.cost == [0.0, 8.0]


def test_option_errors(two):
    game, blue, red = two
    with pytest.raises(OptionError, match="runs"):
        monte_carlo(game, blue, red, runs=0, seed=0)
    with pytest.raises(OptionError, match="max_steps"):
        simulate(game, blue, red, seed=0, max_steps=0)
    with pytest.raises(OptionError, match="confidence"):
        monte_carlo(game, blue, red, runs=5, seed=0, confidence=1.5)


def test_cli_simulate_table_and_json(capsys):
    assert main(["simulate", TWO, "--seed", "1", "--blue", "security", "--red", "stay"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0].split() == ["t", "positions", "graph", "ammo", "cost"]
    assert out[-1].split() == ["2", "[4]", "g1", "1", "9"]
    assert main(["simulate", TWO, "--seed", "1", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["reached_goal"] and d["trajectory"][0]["positions"] == [1]
    assert main(["simulate", TWO, "--seed", "5", "--runs", "2000", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert set(d) >= {"expected_cost", "expected_cost_per_robot", "goal_probability", "blue",
                      "red", "ci", "stderr", "runs"}
    assert abs(d["expected_cost"] - 7.5) <= 4 * d["stderr"]
    assert main(["simulate", TWO, "--seed", "5", "--runs", "10", "--red", "best-response",
                 "--blue", "naive"]) == 0
    assert "mean cost:       8.99999999" in capsys.readouterr().out


def test_cli_simulate_errors(capsys):
    assert main(["simulate", TWO, "--seed", "1", "--runs", "0"]) == 2
    assert "--runs" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["simulate", TWO])  # --seed is required
