"""The exact backend (adgt.matrix_games.exact) and its NumPy reference against scipy LP and the
cvxpy LPs."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from reference.numpy_simplex import NumpyBlockSolver

from adgt.matrix_games import solve_matrix_game
from adgt.matrix_games.exact import ExactBlockSolver, solve_game_exact
from conftest import examples, lp_value

TOL = 1e-9  # agreement with the LP references
CERT = 1e-12  # certificate of the exact backend, relative to max |Q|


@pytest.fixture(params=[ExactBlockSolver, NumpyBlockSolver], ids=["numba", "numpy"])
def kernel(request) -> type:
    """Every block test runs on the compiled kernel and on the numpy reference."""
    return request.param


def check_block(Q: np.ndarray, ptr: np.ndarray, res) -> list[float]:
    """Strategies are distributions and certified; returns the certified values."""
    values = []
    for g in range(ptr.size - 1):
        Qg = Q[:, ptr[g]:ptr[g + 1]]
        x, y = res.x[g], res.y[ptr[g]:ptr[g + 1]]
        assert x.min() >= 0 and y.min() >= 0
        assert abs(x.sum() - 1) < 1e-12 and abs(y.sum() - 1) < 1e-12
        lower, upper = float((x @ Qg).min()), float((Qg @ y).max())
        assert upper - lower <= CERT * max(1.0, np.abs(Qg).max())
        values.append(0.5 * (lower + upper))
    return values


@dataclass(frozen=True)
class Case:
    name: str
    Q: tuple
    value: float


CASES = [
    Case("two-branches start state", ((9, 6), (3, 12)), 7.5),
    Case("matching pennies", ((1, 0), (0, 1)), 0.5),
    Case("saddle point", ((1, 2), (3, 4)), 3.0),
    Case("all equal (fully degenerate)", ((5, 5, 5), (5, 5, 5)), 5.0),
    Case("duplicate rows and columns", ((1, 1, 0, 0), (1, 1, 0, 0), (0, 0, 1, 1)), 0.5),
    Case("rock-paper-scissors", ((0, 1, -1), (-1, 0, 1), (1, -1, 0)), 0.0),
    Case("dominated columns", ((1, 3, 2, 9), (4, 2, 9, 9)), 2.5),
    Case("single row", ((3, 1, 2),), 1.0),
    Case("single column", ((3,), (7,)), 7.0),
]


@pytest.mark.parametrize("case", CASES, ids=lambda c: c.name)
def test_closed_form_values(case):
    Q = np.array(case.Q, dtype=float)
    x, y, ok = solve_game_exact(Q)
    assert ok
    assert (x @ Q).min() == pytest.approx(case.value, abs=1e-12)
    assert (Q @ y).max() == pytest.approx(case.value, abs=1e-12)


def random_block(rng, m, G, integer, max_n=60):
    sizes = rng.integers(1, max_n, size=G)
    ptr = np.r_[0, np.cumsum(sizes)]
    if integer:  # integer weights: ties everywhere
        Q = rng.integers(0, 4, size=(m, ptr[-1])).astype(float)
    else:
        Q = rng.normal(size=(m, ptr[-1])) * 10.0
    return Q, ptr


@pytest.mark.parametrize("integer", [False, True], ids=["continuous", "degenerate"])
@pytest.mark.parametrize("m", [2, 3, 4, 6])
def test_block_agrees_with_scipy(m, integer, kernel):
    rng = np.random.default_rng(100 * m + integer)
    Q, ptr = random_block(rng, m, 25, integer)
    res = kernel().solve(Q, ptr)
    assert res.ok.all()
    values = check_block(Q, ptr, res)
    for g, v in enumerate(values):
        assert v == pytest.approx(lp_value(Q[:, ptr[g]:ptr[g + 1]]), abs=TOL)


def test_warm_start_same_payoffs_needs_no_pivot(kernel):
    rng = np.random.default_rng(7)
    Q, ptr = random_block(rng, 3, 40, integer=True)
    solver = kernel()
    cold = solver.solve(Q, ptr)
    warm = solver.solve(Q, ptr, cold.basis)
    assert warm.pivots == 0 and warm.warm_hits == ptr.size - 1
    np.testing.assert_allclose(check_block(Q, ptr, warm), check_block(Q, ptr, cold), atol=1e-12)


def test_warm_start_after_perturbation_and_from_garbage_bases(kernel):
    rng = np.random.default_rng(8)
    Q, ptr = random_block(rng, 3, 40, integer=False)
    solver = kernel()
    cold = solver.solve(Q, ptr)
    Q2 = Q + rng.normal(size=Q.shape) * 0.5
    warm = solver.solve(Q2, ptr, cold.basis)
    assert warm.ok.all() and 0 < warm.warm_hits < ptr.size - 1
    ref = solver.solve(Q2, ptr)
    np.testing.assert_allclose(check_block(Q2, ptr, warm), check_block(Q2, ptr, ref), atol=1e-10)
    # out-of-range and repeated (singular) bases must fall back to a cold start
    garbage = np.tile(np.array([[0, 0, 10_000]]), (ptr.size - 1, 1))
    again = solver.solve(Q2, ptr, garbage)
    assert again.ok.all()
    np.testing.assert_allclose(check_block(Q2, ptr, again), check_block(Q2, ptr, ref), atol=1e-10)


def test_single_row_block_is_the_column_minimum(kernel):
    Q = np.array([[3.0, 1.0, 2.0, 5.0, 4.0]])
    ptr = np.array([0, 3, 5])
    res = kernel().solve(Q, ptr)
    assert res.y.tolist() == [0, 1, 0, 0, 1]
    assert res.x.tolist() == [[1.0], [1.0]]


def test_large_degenerate_games_mixed_sizes(kernel):
    """Sizes up to ~1000 columns in one block (padding, several chunks)."""
    rng = np.random.default_rng(11)
    sizes = np.array([1, 2, 5, 40, 300, 1024, 700, 3])
    ptr = np.r_[0, np.cumsum(sizes)]
    Q = rng.integers(10, 14, size=(3, ptr[-1])).astype(float)
    res = (kernel(chunk_columns=2048) if kernel is NumpyBlockSolver else kernel()).solve(Q, ptr)
    assert res.ok.all()
    for g, v in enumerate(check_block(Q, ptr, res)):
        assert v == pytest.approx(lp_value(Q[:, ptr[g]:ptr[g + 1]]), abs=TOL)


@pytest.mark.parametrize("solver", ["clarabel", "highs"])
def test_exact_agrees_with_cvxpy_backends(solver):
    rng = np.random.default_rng(3)
    for integer in (False, True):
        for _ in range(6):
            m, n = int(rng.integers(2, 4)), int(rng.integers(2, 40))
            Q = rng.integers(0, 5, size=(m, n)).astype(float) if integer \
                else rng.normal(size=(m, n))
            exact = solve_matrix_game(Q, solver="exact")
            other = solve_matrix_game(Q, solver=solver)
            assert exact.gap <= CERT * max(1.0, np.abs(Q).max())
            assert exact.value == pytest.approx(other.value, abs=TOL)


@settings(max_examples=examples(60), deadline=None)
@given(m=st.integers(2, 4), n=st.integers(1, 12), seed=st.integers(0, 2**31 - 1),
       levels=st.integers(1, 4))
def test_property_certificate_and_value(m, n, seed, levels):
    rng = np.random.default_rng(seed)
    Q = rng.integers(0, levels + 1, size=(m, n)).astype(float)
    x, y, ok = solve_game_exact(Q)
    assert ok
    lower, upper = (x @ Q).min(), (Q @ y).max()
    assert upper - lower <= CERT * max(1.0, np.abs(Q).max())
    assert 0.5 * (lower + upper) == pytest.approx(lp_value(Q), abs=TOL)


def test_near_ties_from_the_discount(kernel):
    """Payoffs C + gamma V with integer C, V and gamma = 1 - 1e-9 differ by ~1e-9: the
    certificate must still close at round-off level (no drift of the basis inverse)."""
    rng = np.random.default_rng(12)
    gamma = 1.0 - 1e-9
    sizes = rng.integers(20, 60, size=30)
    ptr = np.r_[0, np.cumsum(sizes)]
    C = rng.integers(1, 9, size=(1, ptr[-1])).astype(float)
    V = rng.integers(15, 30, size=(3, ptr[-1])).astype(float)
    Q = C + gamma * V
    res = kernel().solve(Q, ptr)
    assert res.ok.all()
    check_block(Q, ptr, res)


def test_bases_carried_to_other_columns_name_the_same_actions():
    """``WarmStart.moved`` (= ``localised`` of ``globalised``): each basic blue column of a
    game keeps its global action where the new column set still has it, a game that lost
    one restarts from the slack basis, slack entries stay, and the round trip to the same
    columns is the identity."""
    from adgt.matrix_games import WarmStart

    rng = np.random.default_rng(3)
    for _ in range(30):
        G, m = int(rng.integers(1, 8)), int(rng.integers(1, 4))
        sizes = rng.integers(1, 10, size=G)
        ptr = np.r_[0, np.cumsum(sizes)]
        keep_old = rng.random(int(ptr[-1])) < 0.8
        keep_new = rng.random(int(ptr[-1])) < 0.6
        game_of = np.repeat(np.arange(G), sizes)
        for g in range(G):  # every game keeps a column
            keep_old[ptr[g]] = keep_new[ptr[g]] = True
        old_cols, new_cols = np.flatnonzero(keep_old), np.flatnonzero(keep_new)
        old_ptr = np.searchsorted(old_cols, ptr)
        new_ptr = np.searchsorted(new_cols, ptr)
        basis = np.empty((G, m), dtype=np.int64)
        for g in range(G):
            n = old_ptr[g + 1] - old_ptr[g]
            cand = np.r_[np.arange(n), -np.arange(1, m + 1)]
            basis[g] = rng.choice(cand, size=m, replace=False)
        warm = WarmStart(bases=basis)
        glob = warm.globalised(old_cols, old_ptr)
        back = WarmStart.localised(glob, old_cols, old_ptr).bases
        np.testing.assert_array_equal(back, basis)
        moved = warm.moved(old_cols, old_ptr, new_cols, new_ptr).bases
        for g in range(G):
            blue = basis[g] >= 0
            acts = old_cols[old_ptr[g] + basis[g][blue]]
            assert np.all(game_of[acts] == g)
            if np.isin(acts, new_cols).all():
                np.testing.assert_array_equal(moved[g][~blue], basis[g][~blue])
                np.testing.assert_array_equal(new_cols[new_ptr[g] + moved[g][blue]], acts)
            else:
                np.testing.assert_array_equal(moved[g], -np.arange(1, m + 1))
    assert WarmStart(supports=[None]).moved(old_cols, old_ptr, new_cols, new_ptr) is None
