"""Nearly singular stage games: the refined second simplex (``_kernels.refine_block``) closes
their certificates without the LP fallback.

The games come from the discount 1 - 1e-9: rows that agree up to ~1e-9 on the support and
mirrored column pairs, so the optimal basis is nearly singular and the scaled simplex reads
x and y off it with certificate gaps of ~1e-8 (or stalls at its pivot limit). References:
scipy's HiGHS at its tightest tolerances (:func:`lp_value`) for the values,
``fractions.Fraction`` for the certificates of the paper's games and the double-double
arithmetic.
"""

from __future__ import annotations

from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import linprog

from adgt.matrix_games import BlockSolver
from adgt.matrix_games.exact import ExactBlockSolver, block_bounds, refine_strategies
from conftest import examples
from conftest import lp_value as conftest_lp_value

GATE = 1e-10  # the relative certificate gap above which BlockSolver falls back to the LP
REL = 1e-9  # agreement with HiGHS, relative to max(1, max |Q|)
GAMES = Path(__file__).with_name("near_singular_games.npz")


def lp_value(Q: np.ndarray) -> float | None:
    """The game's value by scipy's HiGHS on blue's LP at feasibility tolerances 1e-10, simplex
    then interior point; None where neither reports success. (At its default 1e-7 HiGHS is off
    by up to 1e-8 relative on these games, so ``conftest.lp_value`` is too loose here.)"""
    m, n = Q.shape
    for method in ("highs-ds", "highs-ipm"):
        res = linprog(np.r_[np.zeros(n), 1.0], A_ub=np.c_[Q, -np.ones(m)], b_ub=np.zeros(m),
                      A_eq=np.r_[np.ones(n), 0.0][None, :], b_eq=[1.0],
                      bounds=[(0, None)] * n + [(None, None)], method=method,
                      options={"primal_feasibility_tolerance": 1e-10,
                               "dual_feasibility_tolerance": 1e-10})
        if res.status == 0:
            return float(res.x[-1])
    return None


def exact_gap(Q: np.ndarray, x: np.ndarray, y: np.ndarray) -> Fraction:
    """``max(Q y) - min(x^T Q)`` of the normalised strategies, in exact rationals."""
    Qf = [[Fraction(v) for v in row] for row in Q]
    xf, yf = [Fraction(v) for v in x], [Fraction(v) for v in y]
    lower = min(sum(xi * row[j] for xi, row in zip(xf, Qf, strict=True))
                for j in range(len(yf))) / sum(xf)
    upper = max(sum(yj * q for yj, q in zip(yf, row, strict=True)) for row in Qf) / sum(yf)
    return upper - lower


def paper_games() -> tuple[np.ndarray, np.ndarray]:
    """The 17 stage games of ``paper_model(15, 4, 5, seed=0)`` that fell back to the LP."""
    with np.load(GAMES) as f:
        return f["Q"], f["ptr"]


def near_duplicate_game(rng: np.random.Generator, m: int, n: int) -> np.ndarray:
    """Integer payoffs shifted by multiples of 1e-9 (as the discount does), one or two pairs of
    rows equal up to delta in [1e-12, 1e-7] on a random subset of the columns, mirrored
    column pairs (those two rows swapped), exact duplicate columns, at a random scale."""
    levels = int(rng.choice([4, 12, 40]))
    Q = rng.integers(0, levels, size=(m, n)).astype(float) + float(rng.choice([0.0, 20.0, 30.0]))
    Q -= rng.integers(0, 80, size=(m, n)) * 1e-9
    if m >= 2:
        for _ in range(int(rng.integers(1, 3))):
            i1, i2 = rng.choice(m, size=2, replace=False)
            delta = 10.0 ** rng.uniform(-12, -7)
            J = rng.random(Q.shape[1]) < rng.uniform(0.2, 1.0)
            Q[i2, J] = Q[i1, J] + delta * rng.integers(-2, 3, size=int(J.sum()))
            mirror = Q[:, rng.random(Q.shape[1]) < rng.uniform(0.0, 0.5)]
            mirror[[i1, i2]] = mirror[[i2, i1]]
            Q = np.concatenate([Q, mirror], axis=1)
    dup = rng.integers(0, Q.shape[1], size=int(rng.integers(0, Q.shape[1] // 3 + 1)))
    Q = np.concatenate([Q, Q[:, dup]], axis=1)
    Q = Q[:, rng.permutation(Q.shape[1])[:2000]]
    return Q * float(rng.choice([1.0, 1.0, 0.01, 1e3]))


def as_block(games: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    return (np.concatenate(games, axis=1),
            np.r_[0, np.cumsum([q.shape[1] for q in games])].astype(np.int64))


def simplex_failures(Q, ptr) -> np.ndarray:
    """Games on which the scaled simplex alone would go to the LP (BlockSolver's test)."""
    res = ExactBlockSolver().solve(Q, ptr)
    lower, upper = block_bounds(Q, ptr, res.x, res.y)
    return ~res.ok | ((upper - lower) / np.maximum(1.0, res.scale) > GATE)


def check_block(Q, ptr) -> BlockSolver:
    """Solve by BlockSolver: no LP, certificates closed (in exact rationals for the games the
    scaled simplex alone fails), distributions, values = HiGHS where HiGHS solves the game."""
    hard = simplex_failures(Q, ptr)
    bs = BlockSolver("exact")
    sol = bs.solve(Q, ptr)
    assert bs.stats.lp_solves == 0
    unreferenced = 0
    for g in range(ptr.size - 1):
        Qg = Q[:, ptr[g]:ptr[g + 1]]
        x, y = sol.x[g], sol.y[ptr[g]:ptr[g + 1]]
        assert x.min() >= 0 and y.min() >= 0
        assert abs(x.sum() - 1) <= 1e-14 and abs(y.sum() - 1) <= 1e-14
        scale = max(1.0, float(np.abs(Qg).max()))
        lower, upper = float((x @ Qg).min()), float((Qg @ y).max())
        assert upper - lower <= GATE * scale, (g, (upper - lower) / scale)
        assert abs(sol.lower[g] - lower) <= 1e-14 * scale  # block_bounds: same sums
        assert abs(sol.upper[g] - upper) <= 1e-14 * scale
        if hard[g]:
            assert 0 <= exact_gap(Qg, x, y) <= Fraction(GATE) * Fraction(scale), g
        v = lp_value(Qg)
        if v is None:
            unreferenced += 1
        else:
            assert abs(0.5 * (lower + upper) - v) <= REL * scale, g
    assert unreferenced <= max(1, (ptr.size - 1) // 20)
    return bs


def test_paper_games_close_without_the_lp():
    Q, ptr = paper_games()
    assert simplex_failures(Q, ptr).all()  # each one fails the scaled simplex alone
    bs = BlockSolver("exact")
    sol = bs.solve(Q, ptr)
    assert bs.stats.max_gap <= 1e-15
    check_block(Q, ptr)
    for g in range(ptr.size - 1):
        Qg = Q[:, ptr[g]:ptr[g + 1]]
        assert exact_gap(Qg, sol.x[g], sol.y[ptr[g]:ptr[g + 1]]) <= Fraction(1, 10**14)
        assert abs(0.5 * (sol.lower[g] + sol.upper[g]) - conftest_lp_value(Qg)) <= 1e-10 * 60


def test_paper_games_refine_from_their_own_final_bases():
    """Their final bases are optimal: the refinement re-solves them without a pivot."""
    Q, ptr = paper_games()
    res = ExactBlockSolver().solve(Q, ptr)
    bases, pivots = res.basis.copy(), res.pivots
    fixed = refine_strategies(Q, ptr, res, np.arange(ptr.size - 1))
    assert fixed.all() and res.pivots == pivots
    np.testing.assert_array_equal(res.basis, bases)
    lower, upper = block_bounds(Q, ptr, res.x, res.y)
    assert np.all(upper - lower <= 1e-15 * np.maximum(1.0, res.scale))


@pytest.mark.slow
@pytest.mark.parametrize("m", [2, 3, 4, 5])
def test_near_duplicate_family_closes_without_the_lp(m):
    rng = np.random.default_rng([0, m])
    games = []
    for _ in range(90):
        n = int(rng.choice([rng.integers(1, 30), rng.integers(30, 300), rng.integers(300, 1400)],
                           p=[0.4, 0.45, 0.15]))
        games.append(near_duplicate_game(rng, m, n))
    games.append(near_duplicate_game(rng, m, 2000))
    Q, ptr = as_block(games)
    assert simplex_failures(Q, ptr).sum() >= 3  # the family is hard for the scaled simplex
    check_block(Q, ptr)


@settings(max_examples=examples(60), deadline=None)
@given(m=st.integers(2, 5), n=st.integers(1, 60), seed=st.integers(0, 2**32 - 1),
       exponent=st.floats(-12.0, -7.0))
def test_property_near_duplicate_rows(m, n, seed, exponent):
    """Two rows equal up to 10**exponent on every column, mirrored and duplicate columns."""
    rng = np.random.default_rng(seed)
    Q = rng.integers(0, 6, size=(m, n)).astype(float) + 30.0 - rng.integers(0, 80, (m, n)) * 1e-9
    Q[1] = Q[0] + 10.0**exponent * rng.integers(-2, 3, size=n)
    mirror = Q[:, rng.random(n) < 0.5]
    mirror[[0, 1]] = mirror[[1, 0]]
    Q = np.concatenate([Q, mirror, Q[:, rng.integers(0, n, size=n // 2)]], axis=1)
    check_block(Q, np.array([0, Q.shape[1]]))


def test_passing_games_are_left_bit_identical():
    """Only games that fail the scaled simplex are refined: the others keep its x and y."""
    rng = np.random.default_rng(5)
    Qp, ptrp = paper_games()
    easy = [rng.integers(0, 4, size=(3, int(s))).astype(float) for s in rng.integers(1, 50, 30)]
    hard = [Qp[:, ptrp[g]:ptrp[g + 1]] for g in range(ptrp.size - 1)]
    games = easy[:15] + hard + easy[15:]
    Q, ptr = as_block(games)
    bad = simplex_failures(Q, ptr)
    assert bad.sum() == len(hard)
    raw = ExactBlockSolver().solve(Q, ptr)
    sol = BlockSolver("exact").solve(Q, ptr)
    np.testing.assert_array_equal(sol.x[~bad], raw.x[~bad])
    cols = np.repeat(~bad, np.diff(ptr))
    np.testing.assert_array_equal(sol.y[cols], raw.y[cols])
    np.testing.assert_array_equal(sol.warm.bases[~bad], raw.basis[~bad])


def test_refinement_pivots_from_a_bad_basis():
    """From the slack basis of the pivot limit (max_pivots=0) it pivots to the optimum."""
    rng = np.random.default_rng(3)
    for m in range(2, 6):
        games = [near_duplicate_game(rng, m, int(n)) for n in rng.integers(2, 200, 10)]
        Q, ptr = as_block(games)
        res = ExactBlockSolver(max_pivots=0).solve(Q, ptr)
        assert not res.ok.any()
        fixed = refine_strategies(Q, ptr, res, np.arange(ptr.size - 1))
        assert fixed.all() and res.pivots > 0
        lower, upper = block_bounds(Q, ptr, res.x, res.y)
        for g in range(ptr.size - 1):
            Qg = Q[:, ptr[g]:ptr[g + 1]]
            scale = max(1.0, float(np.abs(Qg).max()))
            assert upper[g] - lower[g] <= 1e-11 * scale
            v = lp_value(Qg)
            assert v is None or abs(0.5 * (lower[g] + upper[g]) - v) <= REL * scale


def test_refinement_gives_up_within_the_pivot_limit():
    """No pivot allowed and a start basis that is not optimal: nothing is rewritten."""
    Q = np.array([[9.0, 6.0], [3.0, 12.0]])
    ptr = np.array([0, 2])
    res = ExactBlockSolver(max_pivots=0).solve(Q, ptr)
    x, y = res.x.copy(), res.y.copy()
    assert not refine_strategies(Q, ptr, res, np.array([0]), max_pivots=0).any()
    np.testing.assert_array_equal(res.x, x)
    np.testing.assert_array_equal(res.y, y)
    assert refine_strategies(Q, ptr, res, np.array([0]), max_pivots=5).all()
    np.testing.assert_allclose(res.x[0], [0.75, 0.25], rtol=1e-15)


def test_double_double_primitives_are_exact():
    from adgt.matrix_games import _kernels

    rng = np.random.default_rng(0)
    for a, b in rng.normal(size=(200, 2)) * 10.0 ** rng.integers(-20, 20, size=(200, 2)):
        s, e = _kernels._two_sum(a, b)
        assert Fraction(s) + Fraction(e) == Fraction(a) + Fraction(b) and s == a + b
        p, e = _kernels._two_prod(a, b)
        assert Fraction(p) + Fraction(e) == Fraction(a) * Fraction(b) and p == a * b


def test_refined_solve_is_accurate_on_a_nearly_singular_system():
    """cond ~ 1e12: plain LU loses ~4 digits, the refined solve is within a few ulps."""
    from adgt.matrix_games import _kernels

    rng = np.random.default_rng(1)
    plain_errors = []
    for _ in range(20):
        k = int(rng.integers(2, 7))
        K = rng.integers(20, 40, size=(k, k)).astype(float) - rng.integers(0, 80, (k, k)) * 1e-9
        K[1] = K[0] + 1e-9 * rng.integers(-2, 3, size=k)
        K[1, 0] = K[0, 0] + 1e-9
        b = rng.integers(-3, 4, size=k).astype(float)
        b[0] = 1.0
        z = np.empty(k)
        ok = _kernels._refined_solve(K, k, b, np.empty((k, k)), np.empty(k, dtype=np.int64), z,
                                     np.empty(k), np.empty(k))
        assert ok
        exact = _fraction_solve(K, b)
        ulp = Fraction(np.spacing(max(abs(float(e)) for e in exact)))
        assert max(abs(Fraction(zi) - e) for zi, e in zip(z, exact, strict=True)) <= 4 * ulp
        plain = np.linalg.solve(K, b)
        plain_errors.append(max(abs(Fraction(v) - e) for v, e in zip(plain, exact, strict=True))
                            / ulp)
    assert max(plain_errors) > 1000  # the systems are hard: plain LU is far off


def _fraction_solve(K: np.ndarray, b: np.ndarray) -> list[Fraction]:
    """Gauss-Jordan elimination in exact rationals."""
    k = K.shape[0]
    A = [[Fraction(v) for v in row] + [Fraction(bi)] for row, bi in zip(K, b, strict=True)]
    for c in range(k):
        p = next(i for i in range(c, k) if A[i][c] != 0)
        A[c], A[p] = A[p], A[c]
        for i in range(k):
            if i != c and A[i][c] != 0:
                f = A[i][c] / A[c][c]
                A[i] = [u - f * w for u, w in zip(A[i], A[c], strict=True)]
    return [A[i][k] / A[i][i] for i in range(k)]
