"""Per-state tables (to_frame, adgt solve --states), reach probabilities, notebook HTML."""

from __future__ import annotations

import csv
import json
import warnings

import numpy as np
import pytest

import adgt
from adgt._markov import _chain
from adgt.cli import main
from adgt.evaluation import reach_probabilities
from adgt.policy import equilibrium_policies, naive_policy, red_security_policy
from adgt.tables import COLUMNS, state_table
from conftest import MODELS, tiny_random_model

TWO = MODELS / "two-branches.yaml"


def _hitting_reference(game, blue, red) -> np.ndarray:
    """Slow and independent: for each target t, iterate h = T h with h[t] = 1 from h = 0."""
    T, _ = _chain(game, blue, red)
    T = T.toarray()
    S = T.shape[0]
    s0 = np.ravel_multi_index(game.start_state, (game.num_ammo, game.num_graphs,
                                                 game.num_positions))
    out = np.zeros(S)
    for t in range(S):
        h = np.zeros(S)
        h[t] = 1.0
        for _ in range(4000):
            h = T @ h
            h[t] = 1.0
        out[t] = h[s0]
    return out


@pytest.mark.slow
@pytest.mark.parametrize("name", ["two-branches", "mixing-with-waiting", "tiny"])
def test_reach_probabilities_match_hitting_iteration(name):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", adgt.ModelWarning)
        model = tiny_random_model(4, 3, K=2, ammo=1, robots=2, discount=0.9) if name == "tiny" \
            else adgt.load_model(MODELS / f"{name}.yaml")
        sol = adgt.solve(model)
    game = sol.game
    for blue, red in (equilibrium_policies(sol), (naive_policy(game), red_security_policy(game))):
        R = reach_probabilities(game, blue, red)
        np.testing.assert_allclose(R.ravel(), _hitting_reference(game, blue, red), atol=1e-9)
        assert R[game.start_state] == 1.0


def test_state_table_hand_solved_two_branches():
    sol = adgt.solve(adgt.load_model(TWO))
    df = sol.to_frame()
    assert list(df.columns) == list(COLUMNS) and len(df) == sol.game.num_states
    start = df[df.start]
    assert len(start) == 1 and start.iloc[0].value == pytest.approx(sol.value())
    assert start.iloc[0].reach_probability == 1.0
    assert start.iloc[0].blue_support == 2 and start.iloc[0].red_top == "g1"
    assert start.iloc[0].red_top_probability == pytest.approx(0.75)

    def reach(ammo, graph, node):
        row = df[(df.ammo == ammo) & (df.graph == graph) & (df.positions == f"[{node}]")]
        return float(row.reach_probability.iloc[0])

    # blue 1->2 or 1->3 w.p. 1/2 each; red stays (3/4) or switches to g2, spending its ammo
    assert reach(1, "g1", 2) == pytest.approx(3 / 8) and reach(0, "g2", 2) == pytest.approx(1 / 8)
    assert reach(1, "g1", 3) == pytest.approx(3 / 8) and reach(0, "g2", 3) == pytest.approx(1 / 8)
    assert reach(0, "g1", 2) == 0.0 and reach(1, "g2", 2) == 0.0
    np.testing.assert_array_equal(df.lower.to_numpy(), sol.v_lower.ravel())
    np.testing.assert_array_equal(df.bound_upper.to_numpy(), sol.bound_upper.ravel())
    top = json.loads(start.iloc[0].blue_strategy)
    assert {tuple(e["next"]) for e in top} == {(2,), (3,)}


def test_state_table_top_and_errors():
    sol = adgt.solve(adgt.load_model(TWO))
    cols = state_table(sol, top=1, reach=False)
    assert all(len(json.loads(x)) <= 1 for x in cols["blue_strategy"])
    assert all(np.isnan(cols["reach_probability"]))
    with pytest.raises(adgt.OptionError, match="top: must be an integer >= 1"):
        state_table(sol, top=0)


def test_cli_states_csv_and_parquet(tmp_path, capsys):
    pd = pytest.importorskip("pandas")
    pytest.importorskip("pyarrow")
    out = tmp_path / "s.csv"
    assert main(["solve", str(TWO), "--robots", "2", "--states", str(out)]) == 0
    sol = adgt.solve(adgt.load_model(TWO).with_(robots=2))
    with out.open() as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == sol.game.num_states and list(rows[0]) == list(COLUMNS)
    frame = sol.to_frame()
    assert [r["positions"] for r in rows] == list(frame.positions)
    np.testing.assert_allclose([float(r["reach_probability"]) for r in rows],
                               frame.reach_probability, atol=1e-12)
    pq = tmp_path / "s.parquet"
    assert main(["solve", str(TWO), "--robots", "2", "--states", str(pq), "--json"]) == 0
    back = pd.read_parquet(pq)
    assert list(back.columns) == list(COLUMNS) and len(back) == sol.game.num_states
    capsys.readouterr()
    assert main(["solve", str(TWO), "--states", str(tmp_path / "s.txt")]) == 2
    assert capsys.readouterr().err.strip() == ("adgt: error: --states: expected a file name "
                                               f"ending in .csv or .parquet, got "
                                               f"'{tmp_path / 's.txt'}'")


@pytest.mark.slow
def test_notebook_html():
    pytest.importorskip("matplotlib")
    model = adgt.load_model(TWO)
    page = model._repr_html_()
    assert "<table>" in page and "two-branches" in page and "data:image/png;base64" in page
    sol = adgt.solve(model)
    page = sol._repr_html_()
    assert "certified bracket" in page and "7.499999995" in page and "<img" in page
    from adgt.generators import grid_model

    big = grid_model(7, 7, seed=0)  # 49 nodes: text only
    assert "<img" not in big._repr_html_() and "49" in big._repr_html_()


def test_notebook_html_without_matplotlib(monkeypatch):
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: None if name == "matplotlib" else real(name, *a))
    page = adgt.load_model(TWO)._repr_html_()
    assert "<table>" in page and "<img" not in page
