"""adgt against an independent, deliberately naive implementation written from the paper.

The reference builds the distinguishable game directly from ``model.W`` (no JointStateGraph,
no bounds, no warm starts), solves every stage game with ``scipy.optimize.linprog`` and runs
plain Shapley value iteration to a fixed point.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest

import adgt
from conftest import lp_value, tiny_random_model

pytestmark = pytest.mark.slow  # whole games by plain iteration: the slow tier


def reference_value(model: adgt.Model, iters: int = 400, W: np.ndarray | None = None) -> float:
    """Plain Shapley iteration on the distinguishable game of ``model``.

    ``W`` (K, N, N) replaces the model's weights; its edges leaving the goal are then real
    moves: a robot at the goal may leave it while another robot is still on its way.
    """
    leave_goal = W is not None
    W = model.W if W is None else W
    K, N, M, goal = model.num_graphs, model.num_nodes, model.robots, model.goal
    succ = [[j for j in range(N) if np.isfinite(W[0, i, j])] if i != goal or leave_goal
            else [goal] for i in range(N)]
    positions = list(itertools.product(range(N), repeat=M))
    V = {(p, k, a): 0.0 for p in positions for k in range(K) for a in range(model.ammo + 1)}
    gamma = model.discount
    for _ in range(iters):
        new = {}
        for (p, k, a) in V:
            if all(x == goal for x in p):
                new[(p, k, a)] = 0.0
                continue
            rows = model.red_moves[k] if a > 0 else (k,)
            cols = list(itertools.product(*[succ[x] for x in p]))
            Q = np.empty((len(rows), len(cols)))
            for j, q in enumerate(cols):
                cost = sum(W[k, x, y] for x, y in zip(p, q, strict=True))
                for i, r in enumerate(rows):
                    Q[i, j] = cost + gamma * V[(q, r, a - (r != k))]
            new[(p, k, a)] = lp_value(Q)
        V = new
    p0 = tuple(model.start_positions)
    return V[(p0, model.start_graph, model.ammo)]


@pytest.mark.parametrize(("n", "seed", "K", "ammo", "robots"), [
    (4, 0, 2, 1, 1), (5, 1, 3, 2, 1), (4, 2, 3, 1, 2), (5, 3, 2, 2, 1),
])
def test_matches_naive_reference(n, seed, K, ammo, robots):
    # gamma = 0.8 makes plain value iteration a contraction:
    # 160 sweeps from 0 reach 0.8**160 ~ 3e-16 relative
    model = tiny_random_model(n, seed, K=K, ammo=ammo, robots=robots, discount=0.8)
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", adgt.ModelWarning)
        sol = adgt.solve(model, tol=1e-9)
        ref = reference_value(model, iters=160)
    lo, up = sol.interval()
    assert lo - 1e-9 <= ref <= up + 1e-9
    assert sol.value() == pytest.approx(ref, rel=1e-8)


def test_undiscounted_matches_long_reference():
    model = tiny_random_model(4, 5, K=2, ammo=1, discount=1.0)
    sol = adgt.solve(model, tol=1e-10)
    ref = reference_value(model, iters=200)
    assert sol.value() == pytest.approx(ref, rel=1e-8)
