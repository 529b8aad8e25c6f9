"""The shortcuts that cut the fixed overhead of small solves give the reference results."""

import numpy as np
import pytest
import scipy.sparse as sp
from reference.blocks import avoid_sets_by_products

import adgt
from adgt import _markov, policy, stage_games
from adgt.errors import SolverError
from adgt.matrix_games import BlockSolver
from adgt.matrix_games.exact import _check_csr
from adgt.state_space import JointStateGraph


@pytest.fixture(scope="module")
def game():
    model = adgt.load_model("models/mixing-with-waiting.yaml")
    return JointStateGraph.from_model(model)


def _random_mdp(rng, n_states, zeros):
    cptr = np.concatenate([[0], np.cumsum(rng.integers(1, 4, n_states))])
    n_choices = int(cptr[-1])
    T = sp.random(n_choices, n_states, density=0.15, random_state=rng, format="csr")
    if zeros:  # explicit zero entries count as no transition
        T.data[rng.random(T.data.size) < 0.3] = 0.0
    target = rng.random(n_states) < 0.2
    return T, cptr, target


@pytest.mark.parametrize("zeros", [False, True])
def test_avoid_sets_counts_equal_products(zeros):
    rng = np.random.default_rng(1)
    for _ in range(200):
        T, cptr, target = _random_mdp(rng, int(rng.integers(2, 30)), zeros)
        ref = avoid_sets_by_products(T, cptr, target)
        for arg in (T, (T.indptr, T.indices, T.data)):
            got = _markov._avoid_sets(arg, cptr, target)
            for r, g in zip(ref, got, strict=True):
                assert r.dtype == g.dtype and np.array_equal(r, g)


def test_avoid_sets_take_round_off_negatives_for_no_transition():
    # -1e-7 (a probability BluePolicy accepts) is no transition, as an explicit zero would be
    T = sp.csr_matrix(np.array([[1.0, -1e-7], [0.0, 1.0], [0.0, 1.0]]))
    cptr, target = np.array([0, 1, 3]), np.array([False, True])
    ref = avoid_sets_by_products(T.maximum(0.0), cptr, target)
    for arg in (T, (T.indptr, T.indices, T.data)):
        got = _markov._avoid_sets(arg, cptr, target)
        for r, g in zip(ref, got, strict=True):
            assert np.array_equal(r, g)
    assert got[0][0] and not got[1][0]  # state 0 stays out of the target surely


def test_avoid_sets_reject_non_finite_entries():
    T = sp.csr_matrix(np.array([[np.nan, 1.0], [0.0, 1.0]]))
    with pytest.raises(SolverError, match="not finite"):
        _markov._avoid_sets(T, np.array([0, 1, 2]), np.array([False, True]))


def test_value_rows_is_the_stack_of_rows(game):
    V = np.random.default_rng(2).random((game.num_ammo, game.num_graphs, game.num_positions))
    for a in range(game.num_ammo):
        for k in range(game.num_graphs):
            rows = game.red_rows(k, a)
            ref = np.stack([V[a if r == k else a - 1, r] for r in rows])
            got = stage_games.value_rows(game, V, k, a)
            assert got.flags.c_contiguous and got.flags.writeable
            assert np.array_equal(got, ref)
            got[:] = -1.0  # a copy: V is untouched
    assert (V >= 0).all()


def test_red_allowed_cached_read_only(game):
    first = policy._red_allowed(game)
    assert policy._red_allowed(game) is first and not first.flags.writeable
    for a in range(game.num_ammo):
        for k in range(game.num_graphs):
            assert set(np.flatnonzero(first[a, k])) == set(game.red_rows(k, a))


@pytest.mark.parametrize("ptr", [[1, 2], [0, 0, 2], [0, 2, 1, 2], [0, 1], [0, 3],
                                 [0, -(2 ** 63), 2]])
def test_check_csr_rejects(ptr):
    with pytest.raises(ValueError, match="not a CSR pointer over 2 columns"):
        _check_csr(np.array(ptr, dtype=np.int64), 2)


def test_check_csr_accepts():
    _check_csr(np.array([0, 1, 2]), 2)
    _check_csr(np.array([0]), 0)


def test_block_solver_stats_on_the_fast_path():
    # games that all close take the shortcut: the max-gap statistic and pivots still count
    bs = BlockSolver("exact")
    Q = np.array([[9.0, 6.0, 1.0, 2.0], [3.0, 12.0, 2.0, 1.0]])
    sol = bs.solve(Q, np.array([0, 2, 4]))
    assert np.allclose(sol.lower, [7.5, 1.5]) and np.allclose(sol.upper, [7.5, 1.5])
    assert bs.stats.games == 2 and bs.stats.pivots > 0
    assert 0.0 <= bs.stats.max_gap <= 1e-10
