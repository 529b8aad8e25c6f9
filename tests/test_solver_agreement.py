"""The speed-ups change no answer: backends, methods and work-removal agree to 1e-9."""

from __future__ import annotations

import numpy as np
import pytest

import adgt
from adgt.state_space import JointStateGraph
from conftest import MODELS, tiny_random_model

TOL = 1e-9


@pytest.fixture(scope="module")
def small_models():
    return [
        adgt.load_model(MODELS / "two-branches.yaml"),
        tiny_random_model(5, seed=1, K=3, ammo=2, robots=2),
        tiny_random_model(6, seed=2, K=2, ammo=2, robots=1),
    ]


def _close(a, b, tol=TOL):
    scale = max(1.0, float(np.abs(b.v_upper).max()))
    assert np.abs(a.v_lower - b.v_lower).max() <= tol * scale + np.abs(b.v_upper - b.v_lower).max()
    assert np.abs(a.v_upper - b.v_upper).max() <= tol * scale + np.abs(b.v_upper - b.v_lower).max()


def test_default_backend_is_exact(two_branches):
    sol = adgt.solve(two_branches)
    assert sol.solver == "exact"
    assert sol.value() == pytest.approx(7.5, abs=1e-7)  # discount 1 - 1e-9
    assert sol.stage_stats["lp_solves"] == 0


@pytest.mark.slow
@pytest.mark.parametrize("solver", ["clarabel", "highs"])
def test_exact_matches_cvxpy_backends(small_models, solver):
    for model in small_models:
        fast = adgt.solve(model, solver="exact", tol=1e-10)
        ref = adgt.solve(model, solver=solver, tol=1e-10)
        assert fast.converged and ref.converged
        _close(fast, ref)


@pytest.mark.slow
@pytest.mark.parametrize("method", adgt.METHODS)
def test_methods_agree_with_exact_backend(small_models, method):
    for model in small_models:
        a = adgt.solve(model, method=method, tol=1e-10)
        b = adgt.solve(model, method="layered", solver="highs", tol=1e-10)
        _close(a, b)


def test_warm_start_is_used(small_models):
    sol = adgt.solve(small_models[1], tol=1e-10)
    stats = sol.stage_stats
    assert stats["support_hits"] > stats["games"] // 2  # most games keep their basis
    assert stats["max_stage_gap"] <= 1e-12


@pytest.mark.slow
@pytest.mark.parametrize("reduce", [True, False])
def test_state_space_build_is_consistent(reduce):
    """Every action's cost is the cheapest assignment reaching its next joint position."""
    model = tiny_random_model(5, seed=4, K=2, ammo=1, robots=3)
    game = JointStateGraph.from_model(model, reduce=reduce)
    W = model.W
    for p in range(game.num_positions):
        nodes = game.positions[p]
        for a in range(game.act_ptr[p], game.act_ptr[p + 1]):
            target = game.positions[game.act_next[a]]
            for k in range(model.num_graphs):
                moves = game.moves(p, a, k)
                assert [u for u, _ in moves] == nodes.tolist()
                got = sorted(v for _, v in moves) if reduce else [v for _, v in moves]
                assert got == (sorted(target.tolist()) if reduce else target.tolist())
                assert sum(W[k, u, v] for u, v in moves) == pytest.approx(game.act_cost[a, k])


@pytest.mark.slow
def test_chunked_steps_agree(small_models, monkeypatch):
    """Blocks split into many position chunks (Gauss-Seidel between chunks): same answer."""
    from adgt import shapley

    model = small_models[1]
    whole = adgt.solve(model, tol=1e-10)
    monkeypatch.setattr(shapley, "CHUNK_ACTIONS", 7)
    assert len(shapley._position_chunks(whole.game)) > 10
    for solver in ("exact", "highs"):
        chunked = adgt.solve(model, tol=1e-10, solver=solver)
        assert chunked.converged
        _close(chunked, whole)


@pytest.mark.slow
@pytest.mark.parametrize("refresh", [0.0, 1e-2, 0.5])
def test_pruning_is_exact(small_models, monkeypatch, refresh):
    """Dropping bracket-dominated columns changes neither the bracket nor the guarantees."""
    from adgt import shapley

    monkeypatch.setattr(shapley, "PRUNE_REFRESH", refresh)
    model = small_models[1]
    pruned = adgt.solve(model, tol=1e-10)
    full = adgt.solve(model, tol=1e-10, prune=False)
    _close(pruned, full)
    highs = adgt.solve(model, tol=1e-10, solver="highs")
    _close(highs, full)
    if refresh > 0:
        return
    assert pruned.stage_stats["kept_columns"] > 0
    blocks = (model.ammo) * model.num_graphs  # layers 1.. are iterated
    assert pruned.stage_stats["kept_columns"] < blocks * pruned.game.num_actions
    # blue's strategies are distributions over the full action set of each state
    for s in range(pruned.blue_ptr.size - 1):
        probs = pruned.blue_prob[pruned.blue_ptr[s]:pruned.blue_ptr[s + 1]]
        assert probs.sum() == pytest.approx(1.0, abs=1e-9)


@pytest.mark.parametrize("reduce", [True, False])
def test_state_space_matches_brute_force(reduce):
    """The vectorised construction finds exactly the joint actions of a brute-force BFS."""
    import itertools

    model = tiny_random_model(5, seed=9, K=2, ammo=1, robots=3)
    game = JointStateGraph.from_model(model, reduce=reduce)
    W, goal = model.W, model.goal
    succ = {v: ([goal] if v == goal else model.out_neighbors(v).tolist())
            for v in range(model.num_nodes)}
    norm = (lambda t: tuple(sorted(t))) if reduce else tuple
    start = norm(model.start_positions)
    seen, queue, actions = {start}, [start], {}
    while queue:
        p = queue.pop()
        best: dict = {}
        for nxt in itertools.product(*[succ[v] for v in p]):
            cost = np.array([sum(W[k, u, v] for u, v in zip(p, nxt, strict=True))
                             for k in range(model.num_graphs)])
            key = norm(nxt)
            best[key] = np.minimum(best[key], cost) if key in best else cost
            if key not in seen:
                seen.add(key)
                queue.append(key)
        actions[p] = best
    assert game.num_positions == len(seen)
    for p in range(game.num_positions):
        mine = {tuple(game.positions[game.act_next[a]].tolist()): game.act_cost[a]
                for a in range(game.act_ptr[p], game.act_ptr[p + 1])}
        ref = actions[tuple(game.positions[p].tolist())]
        assert mine.keys() == ref.keys()
        for key, cost in ref.items():
            np.testing.assert_array_equal(mine[key], cost)


@pytest.mark.slow
def test_benchmark_naive_method_agrees():
    """The benchmarks' naive reference (fresh cvxpy LP per state, full game) lands in the
    certified bracket of the default solver, on a tiny instance of the paper's generator."""
    import sys

    sys.path.insert(0, str(MODELS.parent / "benchmarks"))
    try:
        from bench_naive import naive_solve
        from instances import paper_model
    finally:
        sys.path.pop(0)
    model = paper_model(5, robots=1, ammo=1, seed=3)
    sol = adgt.solve(model, tol=1e-9)
    lo, up = sol.interval()
    naive = naive_solve(model, tol=1e-10, max_iter=200)
    assert lo - 1e-6 <= naive["value"] <= up + 1e-6
