"""The compiled blocks of the best responses (adgt._evaluation_kernels) against the same
blocks in numpy and scipy (tests/legacy_best_response.py), bit for bit; the linear solves (by
strongly connected components, which round unlike SuperLU) against scipy to a tight
tolerance."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from legacy_best_response import blue_best_response as legacy_blue
from legacy_best_response import red_best_response as legacy_red
from legacy_best_response import solved_by
from reference.blocks import red_block_mdp

import adgt
from adgt import _evaluation_kernels as kern
from adgt._markov import _SCC_LIMIT, _csr_solve, _linear_solve
from adgt.best_response import _red_block, blue_best_response, red_best_response
from adgt.errors import ConvergenceWarning, SolverError
from adgt.evaluation import evaluate
from adgt.policy import (
    blue_from_robot_kernel,
    equilibrium_policies,
    naive_policy,
    red_security_policy,
    security_policy,
    stay_policy,
)
from adgt.state_space import JointStateGraph


def _bits(a, b) -> bool:
    a, b = np.asarray(a), np.asarray(b)
    return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


def _games():
    models = [adgt.load_model("models/two-branches.yaml"),
              adgt.load_model("models/mixing-with-waiting.yaml"),
              adgt.generators.grid_model(3, 3, seed=1, num_graphs=3, ammo=2, robots=2)]
    return [JointStateGraph.from_model(adgt.Model.from_dict({**m.to_dict(), "discount": d}))
            for m in models for d in (m.discount, 1.0, 0.9)]


@pytest.fixture(scope="module")
def games():
    return _games()


def _blues(game):
    """Blue and red strategies to respond to: fixed ones, a trapping one (waits wherever it
    can: improper at gamma = 1) and the equilibrium."""
    model = game.model
    N = model.num_nodes
    stuck = np.zeros((N, N))
    for i in range(N):
        j = i if (i == model.goal or np.isfinite(model.W[0, i, i])) else int(
            np.flatnonzero(np.isfinite(model.W[0, i]))[0])
        stuck[i, j] = 1.0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        blue_eq, red_eq = equilibrium_policies(adgt.solve(model, tol=1e-6, game=game))
    blues = [security_policy(game), naive_policy(game, ties="uniform"),
             blue_from_robot_kernel(game, stuck), blue_eq]
    return blues, [stay_policy(game), red_security_policy(game), red_eq]


def test_red_block_kernel_matches_numpy(games):
    for game in games:
        blues, _ = _blues(game)
        P = game.num_positions
        rng = np.random.default_rng(0)
        J = rng.random((game.num_ammo, game.num_graphs, P)) * 10
        J[rng.random(J.shape) < 0.1] = np.inf
        for blue in blues:
            nxt_all, cost_all = game.act_next[blue.act], blue.entry_cost
            for a in range(game.num_ammo):
                for k in range(game.num_graphs):
                    s0 = game.flat_index(a, k, 0)
                    lo, hi = blue.ptr[s0], blue.ptr[s0 + P]
                    seg = blue.ptr[s0:s0 + P + 1] - lo
                    p_e = np.repeat(np.arange(P), np.diff(seg))
                    args = (nxt_all[lo:hi], blue.prob[lo:hi], cost_all[lo:hi], J,
                            game.model.discount)
                    new = _red_block(game, a, k, seg, *args)
                    ref = red_block_mdp(game, a, k, p_e, *args)
                    for f in ("indptr", "indices", "data", "r", "cptr", "label"):
                        assert _bits(getattr(new, f), getattr(ref, f)), f
                    assert new.num_states == ref.num_states


def test_red_block_sums_repeated_next_positions():
    game = JointStateGraph.from_model(adgt.load_model("models/two-branches.yaml"))
    P = game.num_positions
    seg = np.concatenate([[0], np.cumsum(np.full(P, 3))])
    nxt = np.tile(np.array([1, 1, 0]) % P, P)  # a duplicate next position at every position
    y = np.tile([0.25, 0.5, 0.25], P)
    c = np.tile([1.0, 2.0, 3.0], P)
    J = np.ones((game.num_ammo, game.num_graphs, P))
    for a in range(game.num_ammo):
        for k in range(game.num_graphs):
            new = _red_block(game, a, k, seg, nxt, y, c, J, 0.5)
            ref = red_block_mdp(game, a, k, np.repeat(np.arange(P), 3), nxt, y, c, J, 0.5)
            for f in ("indptr", "indices", "data", "r", "cptr", "label"):
                assert _bits(getattr(new, f), getattr(ref, f)), f
            m = len(game.red_rows(k, a))
            for ch in np.flatnonzero(new.label[:P * m] == k):  # red stays: one row per p
                lo, hi = new.indptr[ch], new.indptr[ch + 1]
                assert list(new.indices[lo:hi]) == sorted({0, 1 % P})
                assert sorted(new.data[lo:hi]) == ([1.0] if P == 1 else [0.25, 0.75])


def _same_response(x, y, game=None, opponent=None):
    assert _bits(x.values, y.values)
    assert (x.num_iter, x.converged) == (y.num_iter, y.converged)
    assert _bits(np.float64(x.residual), np.float64(y.residual))
    if x.player == "red":
        assert _bits(x.policy.prob, y.policy.prob)
    else:
        assert _bits(x.policy.act, y.policy.act) and _bits(x.policy.ptr, y.policy.ptr)


def _compare_best_responses(games, same):
    for game in games:
        blues, reds = _blues(game)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ConvergenceWarning)
            for blue in blues:
                for tol in (1e-12, 1e-15):
                    new, ref = red_best_response(game, blue, tol=tol), legacy_red(game, blue,
                                                                                  tol=tol)
                    same(new, ref, game, blue)
                    same(red_best_response(game, blue, initial=new.policy),
                         legacy_red(game, blue, initial=new.policy), game, blue)
            for red in reds + [red_best_response(game, blues[0]).policy]:
                for tol in (1e-12, 1e-15):
                    same(blue_best_response(game, red, tol=tol),
                         legacy_blue(game, red, tol=tol), game, red)
                for warm in blues:  # improper warm starts included (gamma = 1)
                    same(blue_best_response(game, red, initial=warm),
                         legacy_blue(game, red, initial=warm), game, red)
                same(blue_best_response(game, red, max_iter=1),
                     legacy_blue(game, red, max_iter=1))


@pytest.mark.slow
def test_best_responses_match_the_numpy_blocks_bit_for_bit(games):
    # the numpy reference with adgt's linear solve: everything else to the bit
    with solved_by(_linear_solve):
        _compare_best_responses(games, _same_response)


def _close_response(x, y, game=None, opponent=None):
    """The numpy reference with SuperLU's solve: the solve by components rounds differently, so
    the values agree to a few ulps, not to the bit. The choices agree too, except at exact
    ties: against an equilibrium strategy the best responder is indifferent between several
    moves in theory, and which one policy iteration keeps may follow the last ulp of the
    values. Where the policies differ, both must then be best responses: their exact
    evaluations against the same opponent agree with each other and with the values."""
    assert np.array_equal(np.isinf(x.values), np.isinf(y.values))
    np.testing.assert_allclose(x.values, y.values, rtol=1e-13, atol=0)
    assert x.converged == y.converged
    assert x.residual <= y.residual + 1e-13 * max(1.0, np.abs(y.values[np.isfinite(
        y.values)]).max(initial=0.0))
    if x.player == "red":
        same = _bits(x.policy.prob, y.policy.prob)
    else:
        same = _bits(x.policy.act, y.policy.act) and _bits(x.policy.ptr, y.policy.ptr)
    if same:
        assert x.num_iter == y.num_iter
        return
    assert opponent is not None, "the policies differ where no tie is possible"
    pair = ((opponent, x.policy), (opponent, y.policy)) if x.player == "red" else \
        ((x.policy, opponent), (y.policy, opponent))
    ex, ey = (evaluate(game, b, r).values for b, r in pair)
    for e in (ex, ey):
        np.testing.assert_allclose(e, y.values, rtol=1e-10, atol=0)


def test_best_responses_match_the_superlu_reference_to_a_few_ulps(games):
    _compare_best_responses(games, _close_response)


def test_blue_iteration_refuses_a_foreign_start():
    game = JointStateGraph.from_model(adgt.load_model("models/two-branches.yaml"))
    P = game.num_positions
    x = stay_policy(game).prob[0, 0]
    free = np.ones(P, dtype=bool)
    free[game.terminal] = False
    policy = np.full(P, game.act_ptr[-1] - 1)  # an action of the last position everywhere
    policy[game.terminal] = game.act_ptr[game.terminal]
    J = np.zeros(P)
    keep = policy.copy()
    out = kern.blue_iteration(game.act_ptr, game.act_next, game.act_cost, x,
                              np.zeros((game.num_graphs, P)), 0, 0.5, False, free, policy, J,
                              1e-12, 100)
    if np.all((keep[free] >= game.act_ptr[:-1][free]) & (keep[free] < game.act_ptr[1:][free])):
        pytest.skip("every position's last action is its own")
    assert out[1] == 4 and _bits(policy, keep) and not J.any()


def _block_triangular(rng, sizes, density=0.5):
    """A random system whose strongly connected components have the given sizes (each a
    dense-ish irreducible block: a cycle through it plus random entries), every component
    depending on random earlier ones, rows and columns then permuted at random."""
    n = int(sum(sizes))
    M = np.zeros((n, n))
    start = 0
    for m in sizes:
        blk = slice(start, start + m)
        B = rng.uniform(-1, 1, (m, m)) * (rng.random((m, m)) < density)
        if m > 1:
            B[np.arange(m), np.roll(np.arange(m), -1)] = rng.uniform(0.1, 1, m)
        B[np.arange(m), np.arange(m)] = rng.uniform(1, 3, m) * rng.choice([-1, 1], m)
        M[blk, blk] = B
        if start:
            M[blk, :start] = rng.uniform(-1, 1, (m, start)) * (rng.random((m, start)) < 0.1)
        start += m
    perm = rng.permutation(n)
    M = M[perm][:, perm]
    A = sp.csr_matrix(M)
    A.sum_duplicates()
    return A


def _solve(A, b):
    return kern.scc_solve(A.indptr.astype(np.intc), A.indices.astype(np.intc), A.data, b,
                          _SCC_LIMIT)


def test_csr_solve_by_components_matches_spsolve():
    rng = np.random.default_rng(3)
    for _ in range(200):
        sizes = rng.choice([1, 2, 3, 4, 5], size=int(rng.integers(1, 40)),
                           p=[0.5, 0.2, 0.1, 0.1, 0.1])
        A = _block_triangular(rng, sizes)
        n = A.shape[0]
        b = rng.uniform(-1, 1, n)
        x, status = _solve(A, b)
        assert status == 0
        ref = spla.spsolve(A.tocsc(), b)
        scale = np.abs(ref).max() + np.abs(b).max()
        assert np.abs(x - ref).max() <= 1e-13 * scale
        free = rng.random(n) < 0.8
        known = rng.random(n)
        if n > 1:
            assert _bits(_csr_solve(A.data, A.indices, A.indptr, b, free, known),
                         np.where(free, x, known))
            assert _bits(_linear_solve(A.copy(), b, free, known), np.where(free, x, known))
    # the systems of policy iteration: explicit zeros (identity rows off ``free``)
    A = sp.csr_matrix((np.array([1.0, -0.0, -0.5, 1.0]), np.array([0, 1, 0, 1]),
                       np.array([0, 2, 4])), shape=(2, 2))
    x, status = _solve(A, np.array([2.0, 1.0]))
    assert status == 0 and _bits(x, np.array([2.0, 2.0]))


def test_csr_solve_falls_back_to_superlu_on_a_large_component():
    rng = np.random.default_rng(4)
    for extra in ([], [1, 2, 3]):
        A = _block_triangular(rng, [_SCC_LIMIT + 1, *extra], density=0.1)
        n = A.shape[0]
        b = rng.uniform(-1, 1, n)
        assert _solve(A, b)[1] == 1
        free = np.ones(n, dtype=bool)
        ref = spla.spsolve(A, b)  # SuperLU on the whole system: its bits
        assert _bits(_csr_solve(A.data, A.indices, A.indptr, b, free, np.zeros(n)), ref)
    A = _block_triangular(rng, [_SCC_LIMIT] + [2] * 5, density=0.1)  # the largest dense one
    b = rng.uniform(-1, 1, A.shape[0])
    x, status = _solve(A, b)
    ref = spla.spsolve(A.tocsc(), b)
    assert status == 0 and np.abs(x - ref).max() <= 1e-12 * np.abs(ref).max()


def test_csr_solve_matches_spsolve():
    rng = np.random.default_rng(3)
    for n in (2, 5, 40, 200):
        for _ in range(20):
            M = sp.random(n, n, density=0.2, random_state=rng, format="csr") + sp.identity(
                n, format="csr") * 2.0
            M.sum_duplicates()
            b = rng.random(n)
            free = rng.random(n) < 0.8
            known = rng.random(n)
            ref = np.where(free, spla.spsolve(M, b), known)
            got = _csr_solve(M.data, M.indices, M.indptr, b, free, known)
            assert np.abs(got - ref).max() <= 1e-13 * np.abs(ref).max()
            assert _bits(_linear_solve(M, b, free, known), got)


def test_csr_solve_singular_systems_raise():
    cases = [np.array([[1.0, 1.0], [1.0, 1.0]]),  # one component, singular
             np.array([[1.0, 0.0], [0.5, 0.0]]),  # a zero diagonal, triangular
             np.array([[2.0, 0.0, 0.0], [1.0, 1.0, 2.0], [1.0, 0.5, 1.0]])]  # after one solved
    big = _block_triangular(np.random.default_rng(5), [_SCC_LIMIT + 3], density=0.1).toarray()
    big[1] = 2.0 * big[0]  # singular, through SuperLU
    cases.append(big)
    for M in cases:
        A = sp.csr_matrix(M)
        n = A.shape[0]
        with pytest.raises(SolverError, match="singular"):
            _csr_solve(A.data, A.indices, A.indptr, np.ones(n), np.ones(n, bool), np.zeros(n))
        with pytest.raises(SolverError, match="singular"):
            _linear_solve(A, np.ones(n), np.ones(n, bool), np.zeros(n))
    A = sp.csr_matrix(np.array([[1e-300, 0.0], [0.0, 1.0]]))
    with pytest.raises(SolverError, match="non-finite"):
        _csr_solve(A.data, A.indices, A.indptr, np.array([1e300, 1.0]), np.ones(2, bool),
                   np.zeros(2))


def test_is_canonical_is_scipys_canonical_format():
    from adgt.best_response import _is_canonical

    rng = np.random.default_rng(5)
    seen = set()
    for _ in range(500):
        rows = int(rng.integers(1, 6))
        counts = rng.integers(0, 4, size=rows)
        indptr = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
        indices = rng.integers(0, 5, size=int(indptr[-1])).astype(np.int64)
        if rng.random() < 0.5:  # mostly sorted rows
            for i in range(rows):
                indices[indptr[i]:indptr[i + 1]].sort()
        A = sp.csr_matrix((np.ones(indices.size), indices, indptr), shape=(rows, 5))
        want = bool(A.has_canonical_format)
        seen.add(want)
        assert _is_canonical(indptr, indices) == want
    assert seen == {True, False}
