"""Strategies: constructors, validation, tie-breaking and the per-robot joint strategies."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import adgt
from adgt._brackets import strategy_policies
from adgt.best_response import red_best_response
from adgt.errors import OptionError, PolicyError, StateError
from adgt.evaluation import evaluate
from adgt.policy import (
    BluePolicy,
    RedPolicy,
    blue_from_callable,
    blue_from_robot_table,
    blue_from_table,
    equilibrium_policies,
    naive_policy,
    red_from_callable,
    red_from_table,
    red_security_policy,
    security_policy,
    state_index,
    stay_policy,
)
from adgt.state_space import JointStateGraph

TWO = Path(__file__).resolve().parents[1] / "models" / "two-branches.yaml"
TOL = 1e-9

# A 4-node instance of the paper's random generator (seed 11 of tests/test_evaluation.py):
# on the best-case graph both 1->2->3 and 1->4->3 cost 4, the naive tie goes to 2.
NAIVE_TRAP = {
    "name": "naive-trap", "goal": 3, "graphs": ["g1", "g2", "g3"], "wait_cost": 1,
    "edges": [{"from": u, "to": v, "weights": w} for u, v, w in [
        (1, 2, [8, 2, 4]), (1, 4, [2, 4, 8]), (2, 1, [4, 2, 8]), (2, 3, [8, 4, 2]),
        (2, 4, [4, 8, 2]), (4, 2, [8, 4, 2]), (4, 3, [4, 8, 2]),
    ]],
    "red": {"ammo": 1, "moves": "complete"}, "start": {"positions": [1], "graph": "g1"},
}


@pytest.fixture(scope="module")
def game() -> JointStateGraph:
    return JointStateGraph.from_model(adgt.load_model(TWO))


@pytest.fixture(scope="module")
def game2() -> JointStateGraph:
    return JointStateGraph.from_model(adgt.load_model(TWO).with_(robots=2))


def _sums(pol: BluePolicy) -> np.ndarray:
    return np.add.reduceat(pol.prob, pol.ptr[:-1])


@pytest.mark.parametrize("make", [security_policy, naive_policy,
                                  lambda g: security_policy(g, ties="uniform"),
                                  lambda g: naive_policy(g, ties="uniform")])
@pytest.mark.parametrize("robots", [1, 2])
def test_blue_baselines_are_on_the_simplex(make, robots):
    g = JointStateGraph.from_model(adgt.load_model(TWO).with_(robots=robots, ammo=2))
    pol = make(g)
    assert pol.ptr.size == g.num_states + 1
    assert np.all(pol.prob >= 0)
    np.testing.assert_allclose(_sums(pol), 1.0, atol=TOL)
    # every entry's action belongs to its state's joint position
    s = np.repeat(np.arange(g.num_states), np.diff(pol.ptr))
    p = s % g.num_positions
    assert np.all((pol.act >= g.act_ptr[p]) & (pol.act < g.act_ptr[p + 1]))


def test_security_is_the_papers_argmin(game):
    # node 1 on g1: 1->2 scores 1 + d_bar(2) = 9, 1->3 scores 4 + 8 = 12;
    # on g2: 1->2 scores 4 + 8 = 12, 1->3 scores 1 + 8 = 9
    pol = security_policy(game)
    assert pol.strategy(([1], "g1", 1)) == [{"moves": [[1, 2]], "probability": 1.0}]
    assert pol.strategy(([1], "g2", 0)) == [{"moves": [[1, 3]], "probability": 1.0}]
    assert pol.is_deterministic()


def test_naive_ties_progress_then_lowest_index_or_uniform(game):
    # best-case graph: 1->2 and 1->3 both weigh 1, then 2 to the goal: a tie
    assert naive_policy(game).strategy()[0]["moves"] == [[1, 2]]
    mixed = naive_policy(game, ties="uniform").strategy()
    assert sorted(e["moves"][0][1] for e in mixed) == [2, 3]
    assert [e["probability"] for e in mixed] == pytest.approx([0.5, 0.5])
    with pytest.raises(OptionError, match="ties"):
        naive_policy(game, ties="random")


def test_naive_follows_best_case_graph_whatever_the_current_graph():
    g = JointStateGraph.from_model(adgt.Model.from_dict(NAIVE_TRAP))
    pol = naive_policy(g)
    for graph in ("g1", "g2", "g3"):
        assert pol.strategy(([1], graph, 1))[0]["moves"] == [[1, 2]]
        assert pol.strategy(([2], graph, 0))[0]["moves"] == [[2, 3]]
    # and it pays the current graph's weight
    s = state_index(g, ([1], "g1", 1))
    acts, _ = pol.at(*s)
    assert pol.cost[pol.ptr[(s[0] * 3 + s[1]) * g.num_positions + s[2]]] == 8.0
    assert acts.size == 1


def test_two_robots_move_together_under_a_deterministic_rule(game2):
    pol = security_policy(game2)
    assert pol.strategy() == [{"moves": [[1, 2], [1, 2]], "probability": 1.0}]
    unif = security_policy(game2, ties="uniform")
    assert unif.is_deterministic()  # no ties in the security scores here


def test_per_robot_uniform_ties_multiply(game2):
    # each robot mixes 1/2-1/2 over 2 and 3: joint {2,2}: 1/4, {2,3}: 1/2, {3,3}: 1/4
    pol = naive_policy(game2, ties="uniform")
    got = {tuple(v for _, v in e["moves"]): e["probability"] for e in pol.strategy()}
    assert got == pytest.approx({(2, 2): 0.25, (2, 3): 0.5, (3, 3): 0.25})


def test_per_robot_cost_is_the_robots_own_moves():
    # two robots at 2 and 3 on g1; each goes to the goal: 8 + 2 = 10 whatever the assignment
    m = adgt.load_model(TWO).with_(robots=2, positions=[2, 3])
    g = JointStateGraph.from_model(m)
    pol = security_policy(g)
    a, k, p = g.start_state
    acts, _ = pol.at(a, k, p)
    e = pol.ptr[(a * 2 + k) * g.num_positions + p]
    assert pol.cost[e] == pytest.approx(10.0)
    assert g.act_next[acts[0]] == g.terminal


def test_equilibrium_policies_match_the_solution():
    sol = adgt.solve(adgt.load_model(TWO))
    blue, red = equilibrium_policies(sol)
    assert blue.name == "equilibrium" and red.name == "equilibrium"
    probs = {e["moves"][0][1]: e["probability"] for e in blue.strategy()}
    assert probs == pytest.approx({2: 0.5, 3: 0.5}, abs=1e-7)
    assert red.strategy()[0] == {"graph": "g1", "probability": pytest.approx(0.75, abs=1e-7)}
    np.testing.assert_allclose(red.prob.sum(axis=3), 1.0, atol=TOL)


def test_red_policies(game):
    stay = stay_policy(game)
    assert stay.is_deterministic()
    assert stay.strategy(([1], "g2", 1)) == [{"graph": "g2", "probability": 1.0}]
    sec = red_security_policy(game)
    # at the start: staying on g1 guarantees min(1 + 8, 4 + 2) = 6 > switching's min(3, 12)
    assert sec.strategy() == [{"graph": "g1", "probability": 1.0}]
    # blue at 2 on g1 with ammo: staying keeps 8 > switching to g2's 2
    assert sec.strategy(([2], "g1", 1)) == [{"graph": "g1", "probability": 1.0}]
    # blue at 2 on g2: the stage uses the current graph, 2->4 costs 2 whatever red picks;
    # the tie goes to staying (keeps ammo)
    assert sec.strategy(([2], "g2", 1)) == [{"graph": "g2", "probability": 1.0}]
    # no ammo: must stay
    assert sec.strategy(([2], "g2", 0)) == [{"graph": "g2", "probability": 1.0}]


def test_red_policy_validation(game):
    prob = stay_policy(game).prob.copy()
    a, k, p = state_index(game, ([1], "g1", 0))
    bad = prob.copy()
    bad[a, k, p] = [0.0, 1.0]  # switching without ammo
    with pytest.raises(PolicyError, match="not a move of red"):
        RedPolicy(game, bad)
    bad = prob.copy()
    bad[1, 0, p] = [0.5, 0.4]
    with pytest.raises(PolicyError, match="sum to 0.9"):
        RedPolicy(game, bad)
    with pytest.raises(PolicyError, match="expected shape"):
        RedPolicy(game, prob[:, :, :1])
    bad = prob.copy()
    bad[1, 0, p] = [1.5, -0.5]
    with pytest.raises(PolicyError, match=">= 0"):
        RedPolicy(game, bad)


def test_blue_policy_validation(game):
    pol = security_policy(game)
    with pytest.raises(PolicyError, match="sum to 0.5"):
        BluePolicy(game, pol.ptr, pol.act, pol.prob * 0.5)
    wrong = pol.act.copy()
    wrong[0] = game.act_ptr[game.terminal]  # an action of another position
    with pytest.raises(PolicyError, match="is not an action of state"):
        BluePolicy(game, pol.ptr, wrong, pol.prob)
    with pytest.raises(PolicyError, match="ptr"):
        BluePolicy(game, pol.ptr[:-1], pol.act, pol.prob)


def test_from_callable_and_tables_reproduce_security(game):
    sec = security_policy(game)

    def f(positions, graph, ammo):
        return sec_moves[(positions, graph)]

    sec_moves = {}
    for k, graph in enumerate(game.model.graphs):
        for p in range(game.num_positions):
            labels = tuple(game.model.nodes[v] for v in game.positions[p])
            if p != game.terminal:
                j = sec.at(0, k, p)[0][0]
                sec_moves[(labels, graph)] = tuple(game.model.nodes[v]
                                                   for _, v in game.moves(p, j, k))
    call = blue_from_callable(game, f)
    np.testing.assert_array_equal(call.act, sec.act)
    np.testing.assert_allclose(call.cost, sec.cost)
    robot = blue_from_robot_table(game, {"g1": {1: 2, 2: 4, 3: 4},
                                               "g2": {1: 3, 2: 4, 3: 4}})
    np.testing.assert_array_equal(robot.act, sec.act)
    table = blue_from_table(game, {((1,), "g1", 1): {(3,): 1.0}}, default=sec)
    assert table.strategy()[0]["moves"] == [[1, 3]]
    assert table.strategy(([1], "g1", 0))[0]["moves"] == [[1, 2]]
    with pytest.raises(PolicyError, match="missing from the table"):
        blue_from_table(game, {(1, "g1", 1): [3]})


def test_user_policy_errors_name_the_state(game):
    with pytest.raises(PolicyError, match="not edges"):
        blue_from_callable(game, lambda pos, g, a: [4])  # 1 -> 4 is no edge
    with pytest.raises(PolicyError, match="sum to"):
        blue_from_callable(game, lambda pos, g, a: {(pos[0],): 0.5})
    with pytest.raises(PolicyError, match="not an edge"):
        blue_from_robot_table(game, {1: 4})
    with pytest.raises(PolicyError, match="not a node"):
        blue_from_robot_table(game, {9: 4})


def test_red_from_callable_and_table(game):
    switch = red_from_callable(game, lambda pos, g, a: "g2" if g == "g1" else "g1")
    assert switch.strategy() == [{"graph": "g2", "probability": 1.0}]
    assert switch.strategy(([1], "g1", 0)) == [{"graph": "g1", "probability": 1.0}]
    tab = red_from_table(game, {((2,), "g1", 1): {"g1": 0.25, "g2": 0.75}})
    assert [e["probability"] for e in tab.strategy(([2], "g1", 1))] == [0.25, 0.75]
    assert tab.strategy() == [{"graph": "g1", "probability": 1.0}]


def test_user_policy_is_evaluated_like_the_same_builtin(game):
    # a red table equal to "never switch" gives the same worst case as stay_policy
    tab = red_from_table(game, {})
    sec = security_policy(game)
    assert evaluate(game, sec, tab).value() == pytest.approx(evaluate(game, sec,
                                                                      stay_policy(game)).value())
    assert red_best_response(game, sec).value() == pytest.approx(9.0, abs=1e-7)


def test_state_index_labels(game):
    assert state_index(game) == game.start_state
    assert state_index(game, (1, "g2", 0)) == (0, 1, game.start)
    with pytest.raises(StateError, match="state.ammo"):
        state_index(game, ([1], "g1", 5))
    with pytest.raises(StateError, match="graph"):
        state_index(game, ([1], "g9", 0))


def test_one_state_index_rule_everywhere(game):
    """SolveResult.interval and Evaluation.value read a state with numpy ints the same way."""
    sol = adgt.solve(game.model)
    ev = evaluate(game, *equilibrium_policies(sol))
    state = ([1], "g1", np.int64(1))
    want = game.state_index(([1], "g1", 1))
    assert sol.state_index(state) == state_index(game, state) == want
    assert sol.interval(state) == sol.interval(([1], "g1", 1))
    assert ev.value(state) == pytest.approx(ev.value(([1], "g1", 1)))
    assert sol.state_index((1, "g1", 1)) == sol.state_index(([1], "g1", 1)) == want
    for bad in (([1], "g1", 9), ([1], "g9", 0), ([99], "g1", 0), "start"):
        with pytest.raises(StateError):
            sol.interval(bad)
        with pytest.raises(StateError):
            ev.value(bad)
    assert issubclass(StateError, ValueError) and not issubclass(StateError, adgt.ModelError)
    assert issubclass(PolicyError, ValueError) and not issubclass(PolicyError, OptionError)


def test_flat_index_round_trip(game):
    s = np.arange(game.num_states)
    a, k, p = game.split_index(s)
    assert np.array_equal(game.flat_index(a, k, p), s)
    assert game.flat_index(*game.split_index(7)) == 7
    assert game.state_index(game.state_labels(*game.split_index(5))) == game.split_index(5)


def test_labelled_strategies_share_one_cutoff(game):
    from adgt.state_space import STRATEGY_CUTOFF

    sol = adgt.solve(game.model)
    blue, red = equilibrium_policies(sol)
    a, k, p = game.start_state
    assert sol.strategies()["blue"] == blue.strategy() == sol.blue.strategy()
    assert sol.strategies()["red"] == red.strategy() == game.label_red(sol.red.at(a, k, p))
    tiny = np.array([0.5 * STRATEGY_CUTOFF, 1 - 0.5 * STRATEGY_CUTOFF])
    assert [e["graph"] for e in game.label_red(tiny)] == ["g2"]
    assert len(game.label_red(tiny, cutoff=0.1 * STRATEGY_CUTOFF)) == 2


def test_result_holds_policies(game):
    import dataclasses

    sol = adgt.solve(game.model)
    assert isinstance(sol.blue, BluePolicy) and isinstance(sol.red, RedPolicy)
    assert sol.blue_ptr is sol.blue.ptr and sol.blue_act is sol.blue.act
    assert sol.blue_prob is sol.blue.prob and sol.red_prob is sol.red.prob
    red = RedPolicy(sol.game, sol.red_prob.copy(), name="equilibrium")
    again = dataclasses.replace(sol, red=red)
    assert again.red is red and again.red_prob is red.prob and again.blue_ptr is sol.blue_ptr
    assert dataclasses.replace(sol, gap=0.0).blue_prob is sol.blue_prob
    with pytest.raises(PolicyError, match="SolveResult.blue: expected a BluePolicy"):
        dataclasses.replace(sol, blue=sol.red)
    other = JointStateGraph.from_model(game.model)
    with pytest.raises(PolicyError, match="another game"):
        dataclasses.replace(sol, red=RedPolicy(other, sol.red_prob, name="equilibrium"))
    with pytest.raises(PolicyError, match="sum to"):
        strategy_policies(sol.game, red_prob=sol.red_prob, blue_ptr=sol.blue_ptr,
                          blue_act=sol.blue_act, blue_prob=0.5 * sol.blue_prob)
