"""The compiled kernels (adgt.matrix_games._kernels) against scipy LP and the numpy reference."""

from __future__ import annotations

import doctest

import numpy as np
import pytest
from reference.numpy_simplex import NumpyBlockSolver

from adgt.errors import OptionError
from adgt.matrix_games import exact
from adgt.matrix_games.exact import ExactBlockSolver, block_bounds, undominated_mask
from conftest import lp_value

REL = 1e-9  # values and certificates, relative to max(1, max |Q|) of the game


def block(rng, m: int, sizes, kind: str) -> tuple[np.ndarray, np.ndarray]:
    """A CSR block of games with m rows and the given column counts.

    ``kind``: "continuous" (Gaussian), "integer" (levels 0..3: ties and degenerate vertices
    everywhere), "ties" (integer payoffs with duplicated rows and columns, some constant games).
    """
    sizes = np.asarray(sizes)
    ptr = np.r_[0, np.cumsum(sizes)]
    A = int(ptr[-1])
    if kind == "continuous":
        Q = rng.normal(size=(m, A)) * 10.0
    else:
        Q = rng.integers(0, 4, size=(m, A)).astype(float)
    if kind == "ties":
        Q[:, 1::2] = Q[:, 0:-1:2]  # every odd column repeats its left neighbour
        if m > 1:
            Q[-1] = Q[0]  # two equal rows
        for g in range(0, sizes.size, 5):  # every fifth game is constant
            Q[:, ptr[g]:ptr[g + 1]] = 2.0
    return Q, ptr


def certified_values(Q, ptr, res) -> np.ndarray:
    """Check distributions and certificates of every game; returns the certified values."""
    values = []
    assert res.x.shape == (ptr.size - 1, Q.shape[0]) and res.y.shape == (Q.shape[1],)
    for g in range(ptr.size - 1):
        Qg = Q[:, ptr[g]:ptr[g + 1]]
        x, y = res.x[g], res.y[ptr[g]:ptr[g + 1]]
        assert x.min() >= 0 and y.min() >= 0
        assert abs(x.sum() - 1) <= 1e-12 and abs(y.sum() - 1) <= 1e-12
        lower, upper = float((x @ Qg).min()), float((Qg @ y).max())
        scale = max(1.0, float(np.abs(Qg).max()))
        assert res.scale[g] == pytest.approx(np.abs(Qg).max(), rel=1e-15)
        assert upper - lower <= REL * scale, (g, upper - lower)
        values.append(0.5 * (lower + upper))
    return np.array(values)


SIZES = {
    "small": lambda rng: rng.integers(1, 8, size=30),
    "medium": lambda rng: rng.integers(1, 120, size=20),
    "large": lambda rng: np.array([1, 2000, 3, 777, 1500, 40]),
}


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["continuous", "integer", "ties"])
@pytest.mark.parametrize("m", [1, 2, 3, 4, 5])
@pytest.mark.parametrize("size", list(SIZES))
def test_kernel_agrees_with_linprog(m, kind, size):
    rng = np.random.default_rng([m, len(kind), len(size)])
    Q, ptr = block(rng, m, SIZES[size](rng), kind)
    res = ExactBlockSolver().solve(Q, ptr)
    assert res.ok.all()
    values = certified_values(Q, ptr, res)
    for g, v in enumerate(values):
        Qg = Q[:, ptr[g]:ptr[g + 1]]
        assert abs(v - lp_value(Qg)) <= REL * max(1.0, np.abs(Qg).max()), g
    # the bases are the game's own columns and slacks, in the local encoding
    sizes = np.diff(ptr)
    assert np.all((res.basis >= -m) & (res.basis < sizes[:, None]))


@pytest.mark.parametrize("kind", ["continuous", "integer", "ties"])
@pytest.mark.parametrize("m", [1, 2, 3, 5])
def test_kernel_equals_numpy_reference(m, kind):
    rng = np.random.default_rng(10 * m + len(kind))
    Q, ptr = block(rng, m, rng.integers(1, 300, size=40), kind)
    fast = ExactBlockSolver().solve(Q, ptr)
    ref = NumpyBlockSolver().solve(Q, ptr)
    assert fast.ok.all() and ref.ok.all()
    np.testing.assert_allclose(certified_values(Q, ptr, fast), certified_values(Q, ptr, ref),
                               rtol=0, atol=1e-12 * max(1.0, np.abs(Q).max()))
    np.testing.assert_array_equal(fast.scale, ref.scale)
    # both follow the same pivot rules from the same slack basis, so where the game has a
    # unique equilibrium both find it
    if kind == "continuous":
        np.testing.assert_allclose(fast.x, ref.x, atol=1e-10)
        np.testing.assert_allclose(fast.y, ref.y, atol=1e-10)


@pytest.mark.parametrize("kernel", [ExactBlockSolver, NumpyBlockSolver], ids=["numba", "numpy"])
def test_warm_start_round_trips(kernel):
    rng = np.random.default_rng(5)
    solver = kernel()
    Q, ptr = block(rng, 3, rng.integers(1, 200, size=50), "integer")
    cold = solver.solve(Q, ptr)
    again = solver.solve(Q, ptr, cold.basis)  # same payoffs: every warm basis is optimal
    assert again.pivots == 0 and again.warm_hits == ptr.size - 1
    np.testing.assert_array_equal(again.basis, cold.basis)
    np.testing.assert_allclose(again.x, cold.x, atol=1e-14)
    np.testing.assert_allclose(again.y, cold.y, atol=1e-14)
    # a value-iteration-like drift of the payoffs: some bases survive, the rest re-pivot
    Q2 = 0.9 * Q + rng.normal(size=Q.shape) * 0.05
    warm = solver.solve(Q2, ptr, cold.basis)
    ref = solver.solve(Q2, ptr)
    assert warm.ok.all() and 0 < warm.warm_hits < ptr.size - 1
    np.testing.assert_allclose(certified_values(Q2, ptr, warm), certified_values(Q2, ptr, ref),
                               atol=1e-10)
    back = solver.solve(Q2, ptr, warm.basis)
    assert back.pivots == 0 and back.warm_hits == ptr.size - 1


def test_kernel_warm_start_from_bad_bases():
    """Out-of-range, repeated (singular) and infeasible warm bases fall back to a cold start."""
    rng = np.random.default_rng(6)
    Q, ptr = block(rng, 3, rng.integers(3, 30, size=20), "continuous")
    ref = ExactBlockSolver().solve(Q, ptr)
    G = ptr.size - 1
    for bad in (np.tile([[0, 0, 10_000]], (G, 1)), np.tile([[0, 0, 1]], (G, 1)),
                np.tile([[-7, -1, -2]], (G, 1)), np.tile([[2, 1, 0]], (G, 1))):
        res = ExactBlockSolver().solve(Q, ptr, bad)
        assert res.ok.all()
        np.testing.assert_allclose(certified_values(Q, ptr, res),
                                   certified_values(Q, ptr, ref), atol=1e-10)


def test_kernel_pivot_limit_is_reported():
    rng = np.random.default_rng(9)
    Q, ptr = block(rng, 4, [200] * 10, "continuous")
    res = ExactBlockSolver(max_pivots=1).solve(Q, ptr)
    assert not res.ok.all()  # one pivot cannot solve a 4 x 200 game from the slack basis
    assert np.allclose(res.x.sum(axis=1), 1) and res.x.min() >= 0 and res.y.min() >= 0
    assert np.allclose(np.add.reduceat(res.y, ptr[:-1]), 1)


def test_unknown_kernel_is_an_option_error():
    with pytest.raises(OptionError, match="kernel"):
        ExactBlockSolver(kernel="cuda")
    with pytest.raises(OptionError, match="kernel: 'numpy' is no longer"):
        ExactBlockSolver(kernel="numpy")


@pytest.mark.slow
def test_exact_doctests():
    """The examples of solve_game_exact, ExactBlockSolver and undominated_mask still hold."""
    result = doctest.testmod(exact, extraglobs={"np": np})
    assert result.attempted >= 3 and result.failed == 0


def undominated_reference(QL, QU, ptr) -> np.ndarray:
    """The pruning rule as a plain loop (the rule of adgt.shapley.undominated_columns)."""
    keep = np.ones(QL.shape[1], dtype=bool)
    for g in range(ptr.size - 1):
        a, e = ptr[g], ptr[g + 1]
        b = a + int(np.argmin(QU[:, a:e].max(axis=0)))
        for j in range(a, e):
            keep[j] = not all(QU[r, b] + 1e-9 * max(1.0, abs(QU[r, b])) < QL[r, j]
                              for r in range(QL.shape[0]))
        keep[b] = True
    return keep


@pytest.mark.parametrize("m", [1, 2, 3, 5])
def test_undominated_mask(m):
    rng = np.random.default_rng(m)
    sizes = rng.integers(1, 60, size=40)
    ptr = np.r_[0, np.cumsum(sizes)]
    QU = rng.integers(0, 6, size=(m, ptr[-1])).astype(float)
    QL = QU - rng.integers(0, 2, size=QU.shape)  # a bracket, with ties between L and U
    keep = undominated_mask(QL, QU, ptr)
    np.testing.assert_array_equal(keep, undominated_reference(QL, QU, ptr))
    assert (~keep).sum() > 0 and np.all(np.add.reduceat(keep, ptr[:-1]) >= 1)
    # soundness: every dropped column is worse for blue than some kept one in every row,
    # whatever value V* in [L, U] the stage payoffs have
    for g in range(ptr.size - 1):
        a, e = ptr[g], ptr[g + 1]
        kept = np.flatnonzero(keep[a:e]) + a
        for j in np.flatnonzero(~keep[a:e]) + a:
            assert any(np.all(QU[:, b] < QL[:, j]) for b in kept)


@pytest.mark.parametrize("m", [1, 3, 5])
def test_block_bounds(m):
    rng = np.random.default_rng(20 + m)
    Q, ptr = block(rng, m, rng.integers(1, 500, size=30), "continuous")
    res = ExactBlockSolver().solve(Q, ptr)
    lower, upper = block_bounds(Q, ptr, res.x, res.y)
    for g in range(ptr.size - 1):
        Qg = Q[:, ptr[g]:ptr[g + 1]]
        yg = res.y[ptr[g]:ptr[g + 1]]
        tol = 1e-13 * max(1.0, np.abs(Qg).max())
        assert lower[g] == pytest.approx((res.x[g] @ Qg).min(), abs=tol)
        assert upper[g] == pytest.approx((Qg @ yg).max(), abs=tol)
    # a strategy that is not an equilibrium opens the bracket
    x = np.zeros_like(res.x)
    x[:, 0] = 1.0
    low0, _ = block_bounds(Q, ptr, x, res.y)
    np.testing.assert_allclose(low0, np.minimum.reduceat(Q[0], ptr[:-1]))


def test_kernels_reject_bad_csr_pointers():
    """The compiled loops do not check bounds, so the wrappers check the layout."""
    Q = np.ones((2, 4))
    for ptr in ([0, 2, 2, 4], [0, 3], [1, 4], [0, 5]):
        with pytest.raises(ValueError, match="ptr"):
            ExactBlockSolver().solve(Q, np.array(ptr))
        with pytest.raises(ValueError, match="ptr"):
            undominated_mask(Q, Q, np.array(ptr))
    with pytest.raises(ValueError, match="basis"):
        ExactBlockSolver().solve(Q, np.array([0, 4]), np.zeros((2, 2), dtype=np.int64))


def certificate_sums_numpy(Q, ptr, x, y):
    """The numpy formulas the solver used before it called block_bounds."""
    col_vals = np.einsum("ia,ai->a", Q, np.repeat(x, np.diff(ptr), axis=0))
    lower = np.minimum.reduceat(col_vals, ptr[:-1])
    upper = np.add.reduceat(Q * y[None, :], ptr[:-1], axis=1).max(axis=0)
    return lower, upper


@pytest.mark.parametrize("width", [10, 200, 3000, 30000])
def test_block_bounds_bit_identical_to_numpy(width):
    """The solver's numbers rest on the certificate sums: the kernel sums in numpy's order."""
    rng = np.random.default_rng(width)
    for _ in range(20):
        m = int(rng.integers(1, 9))
        ptr = np.r_[0, np.cumsum(rng.integers(1, width, size=int(rng.integers(1, 12))))]
        Q = rng.random((m, ptr[-1])) * rng.choice([1.0, 1e3, 1e9])
        x = rng.random((ptr.size - 1, m))
        x /= x.sum(axis=1, keepdims=True)
        y = rng.random(ptr[-1]) * (rng.random(ptr[-1]) < 0.5)
        for got, want in zip(block_bounds(Q, ptr, x, y), certificate_sums_numpy(Q, ptr, x, y),
                             strict=True):
            np.testing.assert_array_equal(got, want)


@pytest.mark.parametrize("width", [10, 130, 300, 3000, 30000])
def test_block_bounds_sparse_strategies_bit_identical(width):
    """The kernel multiplies only the non-zero entries of x and y (a simplex solution has at
    most m of them per game): the sums must still be numpy's doubles, in every lane and
    branch of the pairwise order (short games, 8 lanes, the halving above 128 entries)."""
    rng = np.random.default_rng(100 + width)
    for _ in range(40):
        m = int(rng.integers(1, 6))
        sizes = rng.integers(1, width, size=int(rng.integers(1, 12)))
        ptr = np.r_[0, np.cumsum(sizes)]
        A = int(ptr[-1])
        Q = rng.random((m, A)) * rng.choice([1.0, 1e3, 1e9]) + rng.choice([0.0, 30.0])
        x = rng.random((ptr.size - 1, m)) * (rng.random((ptr.size - 1, m)) < 0.6)
        x[np.arange(ptr.size - 1), rng.integers(0, m, size=ptr.size - 1)] += 0.5
        x /= x.sum(axis=1, keepdims=True)
        y = np.zeros(A)
        for g in range(ptr.size - 1):  # a few non-zeros per game, anywhere (also first)
            k = int(rng.integers(1, m + 2))
            y[rng.integers(ptr[g], ptr[g + 1], size=k)] = rng.random(k)
        if rng.random() < 0.3:
            y[rng.random(A) < 0.2] = rng.random()  # and denser patterns
        for got, want in zip(block_bounds(Q, ptr, x, y), certificate_sums_numpy(Q, ptr, x, y),
                             strict=True):
            np.testing.assert_array_equal(got, want)


def test_undominated_mask_bit_identical_to_numpy():
    """The pruning kernel gives the mask of the numpy formula shapley used before it."""
    from adgt.matrix_games.exact import _segment_argmin

    rng = np.random.default_rng(3)
    for _ in range(50):
        m = int(rng.integers(1, 5))
        sizes = rng.integers(1, 300, size=20)
        ptr = np.r_[0, np.cumsum(sizes)]
        QU = rng.random((m, ptr[-1])) * rng.choice([1.0, 1e3, 1e9])
        QL = QU - rng.random(QU.shape) * rng.choice([0.1, 1.0, 100.0])
        ref = _segment_argmin(QU.max(axis=0), ptr)
        Qref = np.repeat(QU[:, ref], sizes, axis=1)
        want = ~np.all(Qref + 1e-9 * np.maximum(1.0, np.abs(Qref)) < QL, axis=0)
        want[ref] = True
        np.testing.assert_array_equal(undominated_mask(QL, QU, ptr), want)


def test_undominated_factored_is_the_mask_of_the_materialised_payoffs():
    """Pruning computes the payoffs gamma V[:, nxt] + cost inside the kernel: the same bits
    as stage_payoffs' materialised arrays, hence the same mask (also with ties and gamma 1)."""
    from adgt.matrix_games.exact import undominated_factored

    rng = np.random.default_rng(11)
    for _ in range(60):
        m, P = int(rng.integers(1, 6)), int(rng.integers(1, 40))
        sizes = rng.integers(1, 200, size=int(rng.integers(1, 15)))
        ptr = np.r_[0, np.cumsum(sizes)]
        A = int(ptr[-1])
        nxt = rng.integers(0, P, size=A)
        cost = rng.choice([0.0, 1e-9, 1.0, 3.0, 7.5], size=A) * rng.choice([1.0, 1e6])
        gamma = float(rng.choice([1.0, 0.95, 0.5]))
        VU = np.round(rng.random((m, P)) * 20.0, int(rng.integers(0, 3)))
        VL = VU - rng.random((m, P)) * rng.choice([0.0, 1e-6, 1.0, 10.0])
        QL = gamma * np.take(VL, nxt, axis=1)
        QL += cost
        QU = gamma * np.take(VU, nxt, axis=1)
        QU += cost
        np.testing.assert_array_equal(undominated_factored(ptr, nxt, cost, VL, VU, gamma),
                                      undominated_mask(QL, QU, ptr))
    with pytest.raises(ValueError, match="nxt"):
        undominated_factored(np.array([0, 2]), np.array([0, 5]), np.zeros(2), VL[:, :1],
                             VU[:, :1], 1.0)


@pytest.mark.parametrize("m", [1, 2, 3, 5])
def test_solve_returns_the_certificate_sums_of_its_strategies(m):
    """The compiled solve computes each game's certificate sums in its own loop: they must be
    block_bounds of the strategies it returns, bit for bit (also the m = 1 shortcut, ties)."""
    rng = np.random.default_rng(40 + m)
    for kind in ("continuous", "ties"):
        Q, ptr = block(rng, m, rng.integers(1, 300, size=25), kind)
        res = ExactBlockSolver().solve(Q, ptr)
        lower, upper = block_bounds(Q, ptr, res.x, res.y)
        np.testing.assert_array_equal(res.lower, lower)
        np.testing.assert_array_equal(res.upper, upper)


@pytest.mark.parametrize("kernel", [ExactBlockSolver, NumpyBlockSolver], ids=["numba", "numpy"])
def test_solve_factored_is_solve_of_the_materialised_payoffs(kernel):
    """solve_factored(V, nxt, cost, gamma) == solve(gamma * V[:, nxt] + cost), bit for bit,
    certificate sums included, for both kernels; bad indices are refused."""
    rng = np.random.default_rng(7)
    for _ in range(20):
        m, P = int(rng.integers(1, 5)), int(rng.integers(2, 30))
        ptr = np.r_[0, np.cumsum(rng.integers(1, 40, size=int(rng.integers(1, 12))))]
        A = int(ptr[-1])
        nxt = rng.integers(0, P, size=A)
        cost = rng.choice([0.0, 1.0, 2.5, 1e-9], size=A)
        V = np.round(rng.random((m, P)) * 30.0, 1)
        gamma = float(rng.choice([1.0, 0.9]))
        Q = gamma * np.take(V, nxt, axis=1)
        Q += cost
        es = kernel()
        got = es.solve_factored(V, nxt, cost, gamma, ptr)
        want = es.solve(Q, ptr)
        for name in ("x", "y", "basis", "ok"):
            np.testing.assert_array_equal(getattr(got, name), getattr(want, name))
        lower, upper = block_bounds(Q, ptr, want.x, want.y)
        np.testing.assert_array_equal(got.lower, lower)
        np.testing.assert_array_equal(got.upper, upper)
    with pytest.raises(ValueError, match="nxt"):
        kernel().solve_factored(V, np.full(A, P), cost, 1.0, ptr)


@pytest.mark.parametrize("upper", [False, True])
def test_gauss_seidel_is_the_sequential_sweep(upper):
    """``gauss_seidel``: the games solved last to first, each alone with the V the games
    after it (in the block) left, its bound ``adgt.certify.round_down`` / ``round_up`` of the
    certificate sum over the strategy's total (summed first to last), written where it
    improves: bit for bit, strategies, bases,
    certificate sums, bounds and the final V; a Jacobi solve of the same block differs."""
    from adgt.certify import round_down, round_up

    rng = np.random.default_rng(11)
    es = ExactBlockSolver()
    differs = 0
    for _ in range(25):
        m = int(rng.integers(1, 5))
        G = int(rng.integers(2, 15))
        p0 = int(rng.integers(0, 4))
        P = p0 + G + int(rng.integers(0, 4))
        sizes = rng.integers(1, 12, size=G)
        ptr = np.r_[0, np.cumsum(sizes)]
        A = int(ptr[-1])
        nxt = rng.integers(0, P, size=A)
        cost = rng.choice([0.0, 1.0, 2.5, 1e-9], size=A)
        V = np.round(rng.random((m, P)) * 30.0, 1)
        gamma, row, nq = 0.999, int(rng.integers(0, m)), int(rng.integers(2, 5))
        Vref = V.copy()
        want = {name: [None] * G for name in ("x", "y", "basis", "lower", "upper", "bound")}
        for g in range(G - 1, -1, -1):
            a, b = ptr[g], ptr[g + 1]
            one = es.solve_factored(Vref, nxt[a:b], cost[a:b], gamma, np.array([0, b - a]))
            want["x"][g], want["y"][g], want["basis"][g] = one.x[0], one.y, one.basis[0]
            want["lower"][g], want["upper"][g] = one.lower[0], one.upper[0]
            assert one.ok[0]
            if upper:
                s, total = int((one.y > 0).sum()), 0.0
                for v in one.y.tolist():  # first to last (numpy's sum is pairwise)
                    total += v
                bnd = float(round_up(one.upper[0] / total, 4 * (nq + 2 * s + 6)))
                better = bnd <= Vref[row, p0 + g]
            else:
                bnd = float(round_down(one.lower[0] / one.x[0].sum(), 4 * (nq + 2 * m + 6)))
                better = bnd >= Vref[row, p0 + g]
            want["bound"][g] = bnd
            if better:
                Vref[row, p0 + g] = bnd
        Vgs = V.copy()
        got = es.solve_factored(Vgs, nxt, cost, gamma, ptr, gauss_seidel=(row, p0, upper, nq))
        np.testing.assert_array_equal(got.x, np.array(want["x"]))
        np.testing.assert_array_equal(got.y, np.concatenate(want["y"]))
        np.testing.assert_array_equal(got.basis, np.array(want["basis"]))
        np.testing.assert_array_equal(got.lower, np.array(want["lower"]))
        np.testing.assert_array_equal(got.upper, np.array(want["upper"]))
        np.testing.assert_array_equal(got.bound, np.array(want["bound"]))
        np.testing.assert_array_equal(Vgs, Vref)
        jacobi = es.solve_factored(V.copy(), nxt, cost, gamma, ptr)
        differs += not np.array_equal(jacobi.lower, got.lower)
    assert differs > 5
    with pytest.raises(ValueError, match="gauss_seidel"):
        es.solve_factored(V, nxt, cost, gamma, ptr, gauss_seidel=(m, 0, upper, 2))



def test_listed_games_are_solved_in_their_order_and_the_others_left_alone():
    """``games``: only the listed games, in the listed order (each reading what the games
    before it wrote into V), bit for bit the full Gauss-Seidel sweep of those games alone;
    a game left out writes nothing into V, keeps its warm basis, and has NaN sums and bound
    and pure strategies (probability vectors)."""
    rng = np.random.default_rng(5)
    es = ExactBlockSolver()
    for _ in range(20):
        m = int(rng.integers(2, 5))
        G = int(rng.integers(3, 12))
        sizes = rng.integers(1, 9, size=G)
        ptr = np.r_[0, np.cumsum(sizes)]
        A = int(ptr[-1])
        nxt = rng.integers(0, G, size=A)
        cost = rng.choice([1.0, 2.5, 4.0], size=A)
        V = np.round(rng.random((m, G)) * 30.0, 1)
        gamma, row, nq, upper = 0.999, int(rng.integers(0, m)), 3, bool(rng.integers(0, 2))
        basis = es.solve_factored(V, nxt, cost, gamma, ptr).basis
        games = rng.permutation(G)[:int(rng.integers(1, G))]
        Vgs = V.copy()
        got = es.solve_factored(Vgs, nxt, cost, gamma, ptr, basis,
                                gauss_seidel=(row, 0, upper, nq), games=games)
        Vref = V.copy()
        for g in games.tolist():  # one game at a time, in the listed order
            a, b = ptr[g], ptr[g + 1]
            Vrow = Vref.copy()
            one = es.solve_factored(Vrow, nxt[a:b], cost[a:b], gamma, np.array([0, b - a]),
                                    basis[g:g + 1], gauss_seidel=(row, g, upper, nq))
            Vref[row, g] = Vrow[row, g]  # what the sweep of this game alone wrote
            np.testing.assert_array_equal(got.x[g], one.x[0])
            np.testing.assert_array_equal(got.y[a:b], one.y)
            np.testing.assert_array_equal(got.basis[g], one.basis[0])
            assert (got.lower[g], got.upper[g]) == (one.lower[0], one.upper[0])
            np.testing.assert_array_equal(got.bound[g], one.bound[0])
        np.testing.assert_array_equal(Vgs, Vref)
        out = np.setdiff1d(np.arange(G), games)
        assert np.isnan(got.lower[out]).all() and np.isnan(got.upper[out]).all()
        assert np.isnan(got.bound[out]).all()
        np.testing.assert_array_equal(got.basis[out], basis[out])
        np.testing.assert_array_equal(got.x[out].sum(axis=1), 1.0)
        np.testing.assert_array_equal(np.add.reduceat(got.y, ptr[:-1])[out], 1.0)
    with pytest.raises(ValueError, match="games"):
        es.solve_factored(V, nxt, cost, gamma, ptr, games=np.array([0, 0]))
    with pytest.raises(ValueError, match="games"):
        es.solve_factored(V, nxt, cost, gamma, ptr, games=np.array([G]))

def _segment_argmin_numpy(values, ptr, tiebreak=None):
    """The compiled ``segment_argmin`` as a numpy formula (reference)."""
    G = ptr.size - 1
    mins = np.minimum.reduceat(values, ptr[:-1])
    game_of_col = np.repeat(np.arange(G), np.diff(ptr))
    is_min = values <= mins[game_of_col]
    if tiebreak is not None:
        second = np.where(is_min, tiebreak, np.inf)
        best2 = np.minimum.reduceat(second, ptr[:-1])
        is_min &= second <= best2[game_of_col]
    idx = np.flatnonzero(is_min)
    g = game_of_col[idx]
    first = np.flatnonzero(np.concatenate([[True], g[1:] != g[:-1]]))
    return idx[first]


def test_segment_argmin_is_the_numpy_formula():
    """Plain and factored (ties to the smaller V[nxt], then the first): the indices of the
    numpy formula on ties, signed zeros, infinities and float ties such as 2e-9 + 2e9."""
    from adgt.matrix_games.exact import _segment_argmin, segment_argmin_factored

    rng = np.random.default_rng(5)
    for _ in range(200):
        G = int(rng.integers(1, 20))
        ptr = np.r_[0, np.cumsum(rng.integers(1, 9, size=G))]
        A, P = int(ptr[-1]), int(rng.integers(1, 12))
        cost = rng.choice([0.0, -0.0, 1.0, 2.0, 2e-9, 2e9, 3.5], size=A)
        V = rng.choice([0.0, -0.0, 1.0, 2e9, 2e9 + 4.0, np.inf, 7.25], size=P)
        nxt = rng.integers(0, P, size=A)
        scale = float(rng.choice([1.0, 0.999999999, 0.5]))
        np.testing.assert_array_equal(_segment_argmin(cost, ptr),
                                      _segment_argmin_numpy(cost, ptr))
        values = cost + scale * V[nxt]
        if np.isnan(values).any():
            continue
        np.testing.assert_array_equal(segment_argmin_factored(cost, V, nxt, scale, ptr),
                                      _segment_argmin_numpy(values, ptr, tiebreak=V[nxt]))
