"""Matrix-game backends: agreement, certificates, and the solver fallback."""

from __future__ import annotations

import numpy as np
import pytest

import adgt
from adgt import matrix_games as mg
from adgt.errors import OptionError, SolverError

TOL = 1e-9
Q_REF = np.array([[9.0, 6.0], [3.0, 12.0]])  # two-branches start state, value 7.5


@pytest.mark.parametrize("solver", mg.SOLVERS)
def test_every_backend_solves_the_reference_game(solver):
    sol = mg.solve_matrix_game(Q_REF, solver=solver)
    assert sol.value == pytest.approx(7.5, abs=TOL)
    np.testing.assert_allclose(sol.row_strategy, [0.75, 0.25], atol=1e-8)
    np.testing.assert_allclose(sol.col_strategy, [0.5, 0.5], atol=1e-8)
    assert sol.gap <= 1e-8


def test_exact_is_first_and_default():
    assert mg.SOLVERS[0] == "exact"
    assert set(mg.CVXPY_SOLVERS) <= set(mg.SOLVERS)


def test_unknown_solver_is_an_option_error():
    with pytest.raises(OptionError, match="unknown solver"):
        mg.solve_matrix_game(Q_REF, solver="gurobi")
    with pytest.raises(OptionError, match="unknown solver"):
        mg.BlockSolver("gurobi")


def _failing(name):
    orig = mg.CvxpyGameSolver.solve

    def solve(self, Q):
        if self.solver == name:
            self.num_solves += 1
            raise SolverError(f"{name} crashed (test)")
        return orig(self, Q)

    return solve


def _inaccurate(name):
    orig = mg.CvxpyGameSolver.solve

    def solve(self, Q):
        sol = orig(self, Q)
        if self.solver == name:
            return mg.certify(Q, sol.row_strategy, sol.col_strategy, mg.OPTIMAL_INACCURATE)
        return sol

    return solve


@pytest.mark.parametrize("broken", ["clarabel", "highs"])
def test_failed_backend_falls_back_to_the_other(monkeypatch, broken):
    monkeypatch.setattr(mg.CvxpyGameSolver, "solve", _failing(broken))
    sol = mg.solve_with_fallback(Q_REF, broken, solvers={})
    assert sol.status == mg.OPTIMAL
    assert sol.value == pytest.approx(7.5, abs=TOL)


def test_inaccurate_status_is_retried(monkeypatch):
    monkeypatch.setattr(mg.CvxpyGameSolver, "solve", _inaccurate("clarabel"))
    cache: dict = {}
    sol = mg.solve_with_fallback(Q_REF, "clarabel", solvers=cache)
    assert sol.status == mg.OPTIMAL
    assert cache["highs"].num_solves == 1


def test_both_backends_failing_names_the_state(monkeypatch):
    def broken(self, Q):
        raise SolverError("boom")

    monkeypatch.setattr(mg.CvxpyGameSolver, "solve", broken)
    bs = mg.BlockSolver("clarabel")
    with pytest.raises(SolverError, match=r"state S7.*clarabel: boom.*highs: boom"):
        bs.solve(Q_REF, np.array([0, 2]), None, where=lambda g: f"state S{g + 7}")


def test_exact_backend_falls_back_to_lp_when_not_ok(monkeypatch):
    """A game the simplex reports as not ok (pivot limit) is solved by an LP instead."""
    bs = mg.BlockSolver("exact")
    bs._exact.max_pivots = 0  # no pivot allowed: every cold game is "not ok"
    Q = np.concatenate([Q_REF, np.array([[1.0, 0.0], [0.0, 1.0]])], axis=1)
    sol = bs.solve(Q, np.array([0, 2, 4]), None)
    lower, upper, x, y = sol.lower, sol.upper, sol.x, sol.y
    np.testing.assert_allclose(lower, [7.5, 0.5], atol=1e-8)
    np.testing.assert_allclose(upper, [7.5, 0.5], atol=1e-8)
    assert bs.stats.lp_solves == 2
    np.testing.assert_allclose(x.sum(axis=1), 1.0)
    np.testing.assert_allclose([y[:2].sum(), y[2:].sum()], 1.0)


def test_solve_reports_the_failing_state(monkeypatch, two_branches):
    def broken(self, Q):
        raise SolverError("boom")

    monkeypatch.setattr(mg.CvxpyGameSolver, "solve", broken)
    with pytest.raises(SolverError, match=r"positions \[1\], graph g1, ammo 1"):
        adgt.solve(two_branches, solver="highs")


@pytest.mark.parametrize("solver", mg.SOLVERS)
def test_block_solver_strategies_are_distributions(solver):
    rng = np.random.default_rng(5)
    sizes = rng.integers(1, 12, size=15)
    ptr = np.r_[0, np.cumsum(sizes)]
    Q = rng.integers(0, 3, size=(3, ptr[-1])).astype(float)
    bs = mg.BlockSolver(solver)
    sol = bs.solve(Q, ptr, None)
    lower, upper, x, y, sup = sol.lower, sol.upper, sol.x, sol.y, sol.warm
    assert np.all(upper - lower <= 1e-8)
    assert x.min() >= 0 and y.min() >= 0
    np.testing.assert_allclose(x.sum(axis=1), 1.0)
    np.testing.assert_allclose(np.add.reduceat(y, ptr[:-1]), 1.0)
    # second call warm-starts from what the first returned
    sol2 = bs.solve(Q, ptr, sup)
    lower2 = sol2.lower
    np.testing.assert_allclose(lower2, lower, atol=1e-8)
    assert bs.stats.support_hits > 0
