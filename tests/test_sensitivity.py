"""Sensitivity: the equilibrium gradient against re-solving, cvxpy's derivative and Euler."""

from __future__ import annotations

import itertools
import json

import cvxpy as cp
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import adgt
from adgt.cli import main
from adgt.errors import ModelError
from adgt.sensitivities import stage_traversals, with_weight
from conftest import examples

TOL = 1e-10


def _fd(model, sens, e, k):
    """Central and one-sided differences of the value along one weight (tight solves)."""
    u, v = sens.edges[e]
    w = float(sens.weights[e, k])
    h = 1e-4 * max(1.0, w)
    lab, g = (model.nodes[u], model.nodes[v]), model.graphs[k]
    up = adgt.solve(with_weight(model, lab, g, w + h), tol=TOL).value()
    down = adgt.solve(with_weight(model, lab, g, w - h), tol=TOL).value()
    return (up - down) / (2 * h)


def _check_fd(model, sample=None):
    sol = adgt.solve(model, tol=TOL)
    sens = adgt.sensitivity(sol, directional=False)
    pairs = list(np.ndindex(*sens.gradient.shape))
    if sample is not None:  # the largest gradients and a few others
        order = [divmod(int(i), model.num_graphs) for i in sens.order()]
        pairs = order[:sample] + order[sample::max(1, len(order) // sample)][:sample]
    checked = 0
    for e, k in pairs:
        if not sens.differentiable[e, k]:
            continue
        fd = _fd(model, sens, e, k)
        assert sens.gradient[e, k] == pytest.approx(fd, rel=1e-4, abs=1e-6), (e, k)
        checked += 1
    return sens, checked


@pytest.mark.slow
@pytest.mark.parametrize("name", ["two-branches", "mixing-with-waiting", "coordination",
                                  "bridge-and-road"])
def test_gradient_matches_finite_differences_on_bundled_models(name) -> None:
    model = adgt.load_model(f"models/{name}.yaml")
    sens, checked = _check_fd(model)
    assert checked >= sens.gradient.size // 2


@pytest.mark.slow
def test_ten_nodes_largest_gradients_match_finite_differences() -> None:
    model = adgt.load_model("models/ten-nodes.yaml")
    sol = adgt.solve(model, tol=TOL)
    sens = adgt.sensitivity(sol, directional=False)
    K = model.num_graphs
    top = [divmod(int(i), K) for i in sens.order()]
    top = [ek for ek in top if sens.differentiable[ek]][:2]
    for e, k in top:
        assert sens.gradient[e, k] == pytest.approx(_fd(model, sens, e, k), rel=1e-4)


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_gradient_matches_finite_differences_on_random_instances(seed) -> None:
    model = adgt.random_model(5, seed=seed, ammo=2, num_graphs=2)
    sens, checked = _check_fd(model, sample=6)
    assert checked > 0


def test_kinks_are_flagged_and_bracket_the_central_difference() -> None:
    # two routes of equal cost 5 and no ammo: V = min(route a, route b) has a kink in every
    # weight of either route; D- (decrease: take this route) = 1, D+ (increase: the other) = 0
    model = adgt.Model.from_dict({
        "name": "tie", "goal": "t", "graphs": ["g"], "red": {"ammo": 0},
        "edges": [{"from": u, "to": v, "weights": [w]}
                  for u, v, w in [("s", "a", 2), ("a", "t", 3), ("s", "b", 3), ("b", "t", 2)]],
        "start": {"positions": ["s"], "graph": "g"}, "discount": 1.0})
    sol = adgt.solve(model, tol=TOL)
    sens = adgt.sensitivity(sol)
    assert not sens.unique
    e = next(i for i, (u, v) in enumerate(sens.edges.tolist())
             if (model.nodes[u], model.nodes[v]) == ("s", "a"))
    assert not sens.differentiable[e, 0]
    lo, hi = sens.directional[e, 0]
    assert lo == pytest.approx(1.0, abs=1e-4) and hi == pytest.approx(0.0, abs=1e-4)
    fd = _fd(model, sens, e, 0)
    assert min(lo, hi) - 1e-6 <= fd <= max(lo, hi) + 1e-6
    entry = next(d for d in sens.to_dict()["gradients"] if (d["from"], d["to"]) == ("s", "a"))
    assert entry["dvalue"] is None and entry["differentiable"] is False


def _independent_counts(model, game, p, k):
    """Edge counts (actions at p, E) of the cheapest robot assignment, by brute force."""
    edges = {tuple(e): i for i, e in enumerate(model.edges.tolist())}
    nodes = game.positions[p].tolist()
    W = model.weights[:, k]
    counts = np.zeros((game.num_actions_at(p), len(model.edges)))
    for j, act in enumerate(range(game.act_ptr[p], game.act_ptr[p + 1])):
        target = sorted(game.positions[game.act_next[act]].tolist())
        best = None
        succ = [[b for a, b in edges if a == u] if u != model.goal else [u] for u in nodes]
        for cand in itertools.product(*succ):
            if sorted(cand) != target:
                continue
            cost = sum(W[edges[(u, v)]] for u, v in zip(nodes, cand, strict=True))
            if best is None or cost < best[0] - 1e-12:
                best = (cost, [edges[(u, v)] for u, v in zip(nodes, cand, strict=True)])
        for i in best[1]:
            counts[j, i] += 1
    return counts


@pytest.mark.parametrize("name", ["mixing-with-waiting", "coordination", "two-branches"])
def test_stage_sensitivity_matches_cvxpy_backward(name) -> None:
    model = adgt.load_model(f"models/{name}.yaml")
    sol = adgt.solve(model, tol=TOL)
    game = sol.game
    a, k, p = game.start_state
    rows = game.red_rows(k, a)
    acts = np.arange(game.act_ptr[p], game.act_ptr[p + 1])
    gamma = model.discount
    cont = np.array([[gamma * sol.v[a - (r != k), r, game.act_next[j]] for j in acts]
                     for r in rows])
    counts = _independent_counts(model, game, p, k)  # (n, E)
    w = cp.Parameter(len(model.edges), nonneg=True, value=model.weights[:, k])
    y, t = cp.Variable(acts.size, nonneg=True), cp.Variable()
    cost = counts @ w  # stage cost of each column, affine in the parameter
    prob = cp.Problem(cp.Minimize(t), [cont @ y + cost @ y <= t, cp.sum(y) == 1])
    assert prob.is_dpp()
    prob.solve(requires_grad=True, solver=cp.SCS, eps=1e-10)
    assert t.value == pytest.approx(sol.value(), rel=1e-5)
    t.gradient = 1.0
    prob.backward()
    ours = stage_traversals(sol)[:, k]
    assert np.allclose(w.gradient, ours, atol=1e-4)
    assert np.all(stage_traversals(sol)[:, [i for i in range(model.num_graphs) if i != k]] == 0)


@pytest.mark.slow
@pytest.mark.filterwarnings("ignore::adgt.ModelWarning")
@settings(max_examples=examples(15), deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 10_000), discount=st.floats(0.3, 1.0), scale=st.floats(0.1, 10.0),
       robots=st.integers(1, 2))
def test_euler_weighted_gradients_sum_to_the_value(seed, discount, scale, robots) -> None:
    model = adgt.random_model(4, seed=seed, ammo=1, num_graphs=2, robots=robots)
    model = model.with_(discount=min(discount, 1.0), weight_scale=scale)
    sol = adgt.solve(model, tol=1e-9)
    sens = adgt.sensitivity(sol, directional=False)
    total = float((sens.weights * sens.gradient).sum())
    assert total == pytest.approx(sens.value, rel=1e-7)
    assert sens.traversals.sum() == pytest.approx(sens.gradient.sum())


@pytest.mark.filterwarnings("ignore::adgt.ModelWarning")
def test_discount_derivative_and_ammo_values() -> None:
    model = adgt.load_model("models/mixing-with-waiting.yaml").with_(discount=0.9)
    sol = adgt.solve(model, tol=TOL)
    sens = adgt.sensitivity(sol)
    assert sens.unique
    h = 1e-5
    fd = (adgt.solve(model.with_(discount=0.9 + h), tol=TOL).value()
          - adgt.solve(model.with_(discount=0.9 - h), tol=TOL).value()) / (2 * h)
    assert sens.d_discount == pytest.approx(fd, rel=1e-4)
    for a in range(model.ammo + 1):
        assert sens.ammo_values[a] == pytest.approx(adgt.solve(model.with_(ammo=a)).value(),
                                                    rel=1e-6)
    assert sens.ammo_increments.shape == (model.ammo,)


def test_with_weight_changes_one_loop_and_names_bad_edges() -> None:
    model = adgt.load_model("models/mixing-with-waiting.yaml")  # wait_cost 1 everywhere
    m2 = with_weight(model, (1, 1), "g2", 5.0)
    i = next(i for i, e in enumerate(m2.edges.tolist()) if e == [m2.node_index(1)] * 2)
    assert m2.weights[i].tolist() == [1.0, 5.0, 1.0]
    with pytest.raises(ModelError, match="not an edge"):
        with_weight(model, (2, 3), "g1", 1.0)


def test_cli_json_is_strict_and_top_limits(capsys) -> None:
    assert main(["sensitivity", "models/bridge-and-road.yaml", "--json", "--top", "3"]) == 0
    d = json.loads(capsys.readouterr().out, parse_constant=lambda c: pytest.fail(c))
    assert set(d) >= {"value", "gradients", "discount", "ammo", "unique"}
    assert len(d["gradients"]) == 3
    assert {"from", "to", "graph", "weight", "dvalue"} <= set(d["gradients"][0])
    assert [x["ammo"] for x in d["ammo"]] == [0, 1, 2]
    assert main(["sensitivity", "models/two-branches.yaml"]) == 0
    assert "largest gradients" in capsys.readouterr().out
    assert main(["sensitivity", "models/nope.yaml"]) == 2


def test_study_sensitivity_adds_the_top_gradients(tmp_path) -> None:
    from adgt.studies import Study, read_table, run_study

    spec = {"name": "sens", "models": ["two-branches.yaml"], "per_ammo": True,
            "sensitivity": True}
    res = run_study(Study.from_dict(spec, base_dir="models"), tmp_path, workers=0,
                    progress=False)
    rows = {r["ammo"]: r for r in read_table(tmp_path / "results.csv")}
    assert rows == {r["ammo"]: r for r in res.rows}
    full = rows[1]
    assert full["gradient_unique"] is True
    assert full["d_discount"] == pytest.approx(5.0, rel=1e-6)
    # two equal gradients (0.5 each, up to round-off): their order is not part of the result
    assert sorted(full["top_gradients"].split("; ")[:2]) == ["1->2@g1=0.5", "1->3@g1=0.5"]
    assert rows[0]["top_gradients"] is None
    with pytest.raises(ModelError, match="sensitivity: must be true or false"):
        Study.from_dict({**spec, "sensitivity": 3}, base_dir="models")


@pytest.mark.slow
def test_sensitivity_pictures(tmp_path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    from adgt.plots import draw_sensitivity

    sol = adgt.solve(adgt.load_model("models/bridge-and-road.yaml"))
    fig = draw_sensitivity(adgt.sensitivity(sol, directional=False), top=5)
    assert len(fig.axes) == 1 + sol.model.num_graphs
    tornado = fig.axes[0]
    assert len(tornado.patches) == 5 and tornado.patches[0].get_width() == pytest.approx(1.125)
    out = tmp_path / "s.png"
    assert main(["draw", "models/two-branches.yaml", "--what", "sensitivity",
                 "--out", str(out)]) == 0
    assert out.stat().st_size > 1000
