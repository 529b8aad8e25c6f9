"""Pictures: deterministic layouts, what each figure shows, and ``adgt draw``."""

from __future__ import annotations

import io
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import networkx as nx  # noqa: E402
import pytest  # noqa: E402

import adgt  # noqa: E402
from adgt.cli import main  # noqa: E402
from adgt.errors import OptionError  # noqa: E402
from adgt.plots import (  # noqa: E402
    draw,
    draw_model,
    draw_policy,
    draw_trajectory,
    node_layout,
    trajectory_steps,
)
from adgt.policy import equilibrium_policies  # noqa: E402
from adgt.simulation import simulate  # noqa: E402

MODELS = Path(__file__).resolve().parents[1] / "models"


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    plt.close("all")


@pytest.fixture(scope="module")
def mixing():
    return adgt.load_model(MODELS / "mixing-with-waiting.yaml")


@pytest.fixture(scope="module")
def mixing_sol(mixing):
    return adgt.solve(mixing)


def _texts(ax) -> list[str]:
    return [t.get_text() for t in ax.texts]


def _png(fig) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=50, metadata={"Software": None})
    return buf.getvalue()


@pytest.mark.parametrize("name", ["coordination.yaml", "ten-nodes.yaml", "bridge-and-road.yaml"])
def test_layered_layout_points_every_edge_right(name: str) -> None:
    model = adgt.load_model(MODELS / name)
    pos = node_layout(model)
    assert set(pos) == set(range(model.num_nodes))
    for a, b in model.edges.tolist():
        if a != b:
            assert pos[a][0] < pos[b][0], (model.nodes[a], model.nodes[b])
    assert pos[model.goal][0] == max(x for x, _ in pos.values())
    assert len(set(pos.values())) == model.num_nodes  # no two nodes on the same spot


def test_layouts_are_deterministic(mixing) -> None:
    assert node_layout(mixing) == node_layout(mixing)
    assert node_layout(mixing, "spring", seed=3) == node_layout(mixing, "spring", seed=3)
    with pytest.raises(OptionError, match="layout"):
        node_layout(mixing, "circular")


def test_layout_with_a_cycle_uses_hops() -> None:
    model = adgt.Model.from_dict({
        "name": "cycle", "goal": 3, "graphs": ["a"],
        "edges": [{"from": 1, "to": 2, "weights": [1]}, {"from": 2, "to": 1, "weights": [1]},
                  {"from": 2, "to": 3, "weights": [1]}],
        "red": {"ammo": 0}, "start": {"positions": [1]}})
    assert not nx.is_directed_acyclic_graph(nx.DiGraph(model.edges[:, :2].tolist()))
    pos = node_layout(model)
    assert [pos[model.node_index(n)][0] for n in (1, 2, 3)] == [0.0, 1.0, 2.0]


@pytest.mark.slow
def test_draw_model_shows_every_weight_per_graph(mixing) -> None:
    fig = draw_model(mixing)
    K = mixing.num_graphs
    axes = fig.axes
    assert len(axes) == K + 2  # K graphs, red's action graph, the colour scale
    W = mixing.W
    for k in range(K):
        texts = _texts(axes[k])
        assert axes[k].get_title().startswith(mixing.graphs[k])
        for a, b in mixing.edges.tolist():
            if a != b:
                assert f"{W[k, a, b]:g}" in texts
        assert all(str(n) in texts for n in mixing.nodes)
        assert "waiting costs 1" in axes[k].get_title()
    red = axes[K]
    assert "ammo 1" in red.get_title()
    assert set(mixing.graphs) <= set(_texts(red))
    assert len(red.patches) == sum(len(m) - 1 for m in mixing.red_moves)  # one arrow per switch
    assert _png(draw_model(mixing)) == _png(draw_model(mixing))  # same model, same picture


@pytest.mark.slow
def test_draw_model_marks_special_waiting_costs() -> None:
    model = adgt.load_model(MODELS / "coordination.yaml")
    fig = draw_model(model)
    assert "wait 1" in _texts(fig.axes[0])  # the sheltered node 5
    assert "except where marked" in fig.axes[0].get_title()


def test_draw_model_into_given_axes(mixing) -> None:
    fig, ax = plt.subplots()
    assert draw_model(mixing, ax, graph="g2") is fig
    assert ax.get_title().startswith("g2")
    fig, axes = plt.subplots(1, 4)
    draw_model(mixing, list(axes))
    assert axes[3].get_title().startswith("red's action graph")
    with pytest.raises(OptionError, match="expected 4 axes"):
        draw_model(mixing, list(axes[:2]))


def test_draw_policy_shows_both_mixed_strategies(mixing_sol) -> None:
    fig = draw_policy(mixing_sol)
    ax, ax_red, ax_txt = fig.axes
    texts = _texts(ax)
    assert "wait 0.5" in texts
    assert texts.count("0.25") == 2  # 1->2 and 1->3
    heights = [b.get_width() for b in ax_red.patches]
    assert heights == pytest.approx([0.5, 0.25, 0.25], abs=1e-6)
    assert "g1 (stay)" in [t.get_text() for t in ax_red.get_yticklabels()]
    assert "1 waits" in _texts(ax_txt)[0]
    assert "value 8" in fig.get_suptitle()


def test_draw_policy_at_another_state(mixing_sol) -> None:
    fig = draw_policy(mixing_sol, ([1], "g2", 1))
    ax, ax_red, _ = fig.axes
    assert [b.get_width() for b in ax_red.patches] == pytest.approx([0, 0.75, 0.25], abs=1e-6)
    assert not any(t.startswith("wait") for t in _texts(ax))
    assert "value 7.5" in fig.get_suptitle()
    fig = draw_policy(mixing_sol, ([4], "g3", 0))  # at the goal: nothing moves, nothing waits
    ax, ax_red, _ = fig.axes
    assert not any(t.startswith("wait") for t in _texts(ax))
    assert [b.get_width() for b in ax_red.patches] == pytest.approx([0, 0, 1])
    assert "value 0" in fig.get_suptitle()


STEPS = [
    {"t": 0, "positions": [1, 1], "graph": "g2", "ammo": 1, "cost": 0},
    {"t": 1, "positions": [3, 2], "graph": "g2", "ammo": 1, "cost": 3},
    {"t": 2, "positions": [5, 4], "graph": "g2", "ammo": 1, "cost": 6},
    {"t": 3, "positions": [5, 6], "graph": "g1", "ammo": 0, "cost": 9},
    {"t": 4, "positions": [7, 7], "graph": "g1", "ammo": 0, "cost": 26},
]


def test_draw_trajectory_from_rows() -> None:
    model = adgt.load_model(MODELS / "coordination.yaml")
    fig = draw_trajectory(model, STEPS)
    titles = [ax.get_title() for ax in fig.axes if ax.get_title()]
    assert len(titles) == 4  # t = 1..4 by default
    assert titles[2].startswith("t = 3: graph g1, cost so far 9")
    assert "\u25b3" in titles[2] and "(0)" in titles[2]
    third = [ax for ax in fig.axes if ax.get_title().startswith("t = 3")][0]
    assert "waited" in _texts(third)  # the leader waited at node 5
    fig = draw_trajectory(model, STEPS, times=[0, 4], ncols=1)
    assert sum(1 for ax in fig.axes if ax.get_title()) == 2
    with pytest.raises(OptionError, match="outside the trajectory"):
        draw_trajectory(model, STEPS, times=[5])


def test_trajectory_steps_normalises_and_refuses() -> None:
    steps = trajectory_steps(STEPS)
    assert steps[3].positions == (5, 6) and steps[3].ammo == 0 and steps[3].cost == 9.0
    with pytest.raises(OptionError, match="no steps"):
        trajectory_steps([])
    with pytest.raises(OptionError, match="ammo"):
        trajectory_steps([{"positions": [1], "graph": "g1", "cost": 0}])


def test_draw_trajectory_of_a_simulated_play(mixing_sol) -> None:
    blue, red = equilibrium_policies(mixing_sol)
    run = simulate(mixing_sol.game, blue, red, seed=0, max_steps=200)
    fig = draw("trajectory", mixing_sol.model, run, seed=0)
    assert "a play" in fig.get_suptitle()
    with pytest.raises(OptionError, match="data: drawing the policy needs a SolveResult"):
        draw("policy", mixing_sol.model)
    with pytest.raises(OptionError, match="unknown picture"):
        draw("movie", mixing_sol.model, mixing_sol)


@pytest.mark.slow
@pytest.mark.parametrize(("what", "ext", "magic"), [
    ("model", "png", b"\x89PNG"), ("policy", "svg", b"<?xml"), ("trajectory", "png", b"\x89PNG"),
])
def test_cli_draw(tmp_path, capsys, what: str, ext: str, magic: bytes) -> None:
    out = tmp_path / f"fig.{ext}"
    rc = main(["draw", str(MODELS / "two-branches.yaml"), "--what", what, "--out", str(out),
               "--dpi", "40"])
    assert rc == 0
    assert out.read_bytes().startswith(magic)
    assert f"{what} of model 'two-branches'" in capsys.readouterr().out


def test_cli_draw_refuses_a_bad_file_name(tmp_path, capsys) -> None:
    rc = main(["draw", str(MODELS / "two-branches.yaml"), "--out", str(tmp_path / "fig.txt")])
    assert rc == 2
    err = capsys.readouterr().err
    assert err.startswith("adgt: error: --out:") and err.count("\n") == 1
    assert not (tmp_path / "fig.txt").exists()
