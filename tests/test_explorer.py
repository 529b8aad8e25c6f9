"""The equilibrium explorer's data (adgt.explorer) against the SolveResult it comes from."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

import adgt
from adgt import explorer
from adgt.cli import main
from adgt.errors import OptionError
from adgt.evaluation import evaluate, named_policies
from adgt.export import solution_from_dict, solution_to_dict
from adgt.policy import equilibrium_policies, state_labels
from adgt.simulation import simulate

ROOT = Path(__file__).resolve().parents[1]
DATA = re.compile(r'<script id="adgt-data" type="application/json">(.*?)</script>', re.S)


@pytest.fixture(scope="module")
def coordination() -> adgt.SolveResult:
    return adgt.solve(adgt.load_model(ROOT / "models" / "coordination.yaml"))


@pytest.fixture(scope="module")
def two_branches_sol() -> adgt.SolveResult:
    return adgt.solve(adgt.load_model(ROOT / "models" / "two-branches.yaml"))


def embedded(data: dict) -> dict[tuple[int, int, int], dict]:
    """The page's states by (alpha, k, p) of the game (positions back to game indices)."""
    return {tuple(map(int, key.split(","))): rec for key, rec in data["states"].items()}


def game_state(sol, data, key) -> tuple[int, int, int]:
    a, k, i = key
    return a, k, sol.game.position_index(data["positions"][i])


def test_states_match_the_solution_at_sampled_states(coordination) -> None:
    sol = coordination
    model = sol.model
    data = explorer.page_data(sol, seeds=[0], all_states=True, compare=False)
    states = embedded(data)
    assert len(states) == sol.game.num_states == data["counts"]["total"]
    rng = np.random.default_rng(0)
    keys = list(states)
    for n in rng.choice(len(keys), size=min(40, len(keys)), replace=False):
        key = keys[int(n)]
        a, k, p = game_state(sol, data, key)
        rec = states[key]
        labels = state_labels(sol.game, a, k, p)
        assert (rec["lo"], rec["up"]) == sol.interval(labels)
        assert (rec["jl"], rec["ju"]) == sol.bounds(labels)
        strat = sol.strategies(labels)
        assert [q for q, _, _ in rec["blue"]] == [e["probability"] for e in strat["blue"]]
        for (_, moves, nxt), e in zip(rec["blue"], strat["blue"], strict=True):
            got = [[model.nodes[moves[i]], model.nodes[moves[i + 1]]]
                   for i in range(0, len(moves), 2)]
            assert got == e["moves"]
            # the successor position is where the moves lead
            assert sorted(data["positions"][nxt]) == sorted(moves[1::2])
        assert [[model.graphs[g], q] for g, q in rec["red"]] == \
            [[e["graph"], e["probability"]] for e in strat["red"]]
        # expected robots per edge: out of each node leave as many robots as stand on it
        out = np.zeros(model.num_nodes)
        for u, _, m in rec["mass"]:
            out[u] += m
        here = np.bincount(sol.game.positions[p], minlength=model.num_nodes)
        assert out == pytest.approx(here, abs=1e-6)
        assert {(u, v): m for u, v, m in rec["mass"]} == sol.edge_robots(labels)


def test_reachable_states_of_the_hand_solved_game(two_branches_sol) -> None:
    sol = two_branches_sol
    data = explorer.page_data(sol, seeds=[0, 1], compare=False)
    got = {state_labels(sol.game, *game_state(sol, data, key)) for key in embedded(data)}
    # blue mixes 1->2 / 1->3, red stays (g1, ammo 1) or switches to g2 (ammo 0)
    assert got == {((1,), "g1", 1), ((2,), "g1", 1), ((3,), "g1", 1), ((2,), "g2", 0),
                   ((3,), "g2", 0), ((4,), "g1", 1), ((4,), "g2", 0)}
    assert data["counts"] == {"embedded": 7, "total": 16, "left_out": 9, "all_states": False,
                              "reachable": 7, "max_states": explorer.MAX_STATES}


def test_sampled_plays_stay_in_the_reachable_states(coordination) -> None:
    sol = coordination
    reach = set(explorer.reachable_states(sol))
    blue, red = equilibrium_policies(sol)
    for seed in range(50):
        run = simulate(sol.game, blue, red, seed=seed)
        for pos, g, a in zip(run.positions, run.graphs, run.ammo, strict=True):
            assert sol.state_index((list(pos), g, a)) in reach


def test_plays_are_those_of_adgt_simulate(coordination) -> None:
    sol = coordination
    data = explorer.page_data(sol, seeds=[3, 7], compare=False)
    blue, red = equilibrium_policies(sol)
    model = sol.model
    for play, seed in zip(data["plays"][:2], [3, 7], strict=True):
        run = simulate(sol.game, blue, red, seed=seed, max_steps=200)
        assert play["seed"] == seed
        assert [[model.nodes[i] for i in pos] for pos in play["positions"]] == \
            [list(p) for p in run.positions]
        assert [model.graphs[k] for k in play["graphs"]] == run.graphs
        assert play["ammo"] == run.ammo and play["cost"] == run.cost
        # every state of a play is embedded
        for pos, k, a in zip(play["positions"], play["graphs"], play["ammo"], strict=True):
            p = sol.game.position_index(pos)
            i = data["positions"].index(sol.game.positions[p].tolist())
            assert f"{a},{k},{i}" in data["states"]


def test_most_likely_play_of_the_hand_solved_game(two_branches_sol) -> None:
    sol = two_branches_sol
    play = explorer.most_likely_play(sol)
    labels = [state_labels(sol.game, *s) for s in play["states"]]
    # blue's tie 1->2 / 1->3 (0.5 each) goes to the first listed; red stays (0.75)
    first = sol.strategies()["blue"][0]["moves"][0][1]
    assert labels[0] == ((1,), "g1", 1)
    assert labels[1] == ((first,), "g1", 1)
    assert labels[-1][0] == (4,) and play["end"] == "goal"
    w = {2: 1 + 8, 3: 4 + 2}[first]  # the edge weights on g1
    assert play["cost"][-1] == pytest.approx(w)


def test_value_against_ammo_and_comparison(two_branches_sol) -> None:
    sol = two_branches_sol
    data = explorer.page_data(sol, seeds=[0])
    assert [c["ammo"] for c in data["ammo_curve"]] == [0, 1]
    a1 = sol.model.with_(ammo=0)
    assert 0.5 * (data["ammo_curve"][0]["lo"] + data["ammo_curve"][0]["up"]) == \
        pytest.approx(adgt.solve(a1).value(), rel=1e-9)
    assert 0.5 * (data["ammo_curve"][1]["lo"] + data["ammo_curve"][1]["up"]) == \
        pytest.approx(7.5, rel=1e-8)
    rows = {r["blue"]: r for r in data["comparison"]}
    assert rows["equilibrium"]["best-response"] == pytest.approx(7.5, rel=1e-8)
    assert rows["security"]["best-response"] == pytest.approx(9.0, rel=1e-8)
    bp, rp = named_policies(sol.game, "naive", "best-response", solution=sol)
    assert rows["naive"]["best-response"] == evaluate(sol.game, bp, rp).value()


def test_page_is_self_contained_and_states_version_and_hash(tmp_path, two_branches_sol) -> None:
    sol = two_branches_sol
    spec = sol.model.to_dict()
    spec["description"] = "tricky </script><script>alert(1)</script> text"
    tricky = adgt.solve(adgt.Model.from_dict(spec))
    path = tricky.to_html(tmp_path / "game.html")
    text = path.read_text()
    assert text.count("<script") == 2 and text.count("</script>") == 2
    data = json.loads(DATA.search(text).group(1))
    assert data["model"]["description"] == spec["description"]
    assert data["adgt_version"] == adgt.__version__
    assert data["model_hash"] == explorer.model_hash(tricky.model)
    assert explorer.model_hash(sol.model) != data["model_hash"]
    assert explorer.model_hash(adgt.load_model(ROOT / "models" / "two-branches.yaml")) == \
        explorer.model_hash(sol.model)
    urls = set(re.findall(r"https?://[^\s\"'<>)]+", text))
    assert urls == {"http://www.w3.org/2000/svg"}  # the SVG namespace, never fetched
    assert "<link" not in text and "src=" not in text


def test_saved_solution_gives_the_same_page(coordination) -> None:
    sol = coordination
    back = solution_from_dict(json.loads(json.dumps(solution_to_dict(sol))))
    a = explorer.page_data(sol, seeds=[0, 1, 2], compare=False)
    b = explorer.page_data(back, seeds=[0, 1, 2], compare=False)
    assert a["states"] == b["states"] and a["plays"] == b["plays"]
    assert a["ammo_curve"] == b["ammo_curve"] and a["model_hash"] == b["model_hash"]


def test_the_page_has_a_size_limit(monkeypatch, coordination) -> None:
    sol = coordination
    with pytest.raises(OptionError, match="all_states: the game has .* states, more than the "
                       "page's limit of 10"):
        explorer.page_data(sol, all_states=True, max_states=10)
    reach = explorer.reachable_states(sol)
    assert len(reach) > 2
    data = explorer.page_data(sol, seeds=[], max_states=2, compare=False)
    got = {game_state(sol, data, key) for key in embedded(data)}
    # the nearest to the start, and the states of the one play (the most likely)
    assert got == set(reach[:2]) | set(explorer.most_likely_play(sol)["states"])
    assert data["counts"]["reachable"] == len(reach)
    monkeypatch.setattr(explorer, "MAX_STATES", 3)
    assert explorer.page_data(sol, seeds=[], compare=False)["counts"]["max_states"] == 3


def test_cli_report_from_model_and_from_saved_solution(tmp_path, capsys) -> None:
    model = str(ROOT / "models" / "two-branches.yaml")
    out = tmp_path / "a.html"
    assert main(["report", model, "--out", str(out), "--seeds", "0", "1"]) == 0
    assert "7 of 16 states embedded" in capsys.readouterr().out
    saved = tmp_path / "sol.json"
    assert main(["export", model, "--format", "json", "--out", str(saved)]) == 0
    out2 = tmp_path / "b.html"
    assert main(["report", str(saved), "--out", str(out2), "--seeds", "0", "1"]) == 0
    a = json.loads(DATA.search(out.read_text()).group(1))
    b = json.loads(DATA.search(out2.read_text()).group(1))
    assert a["states"] == b["states"] and a["plays"] == b["plays"]
    capsys.readouterr()
    assert main(["report", str(saved), "--ammo", "0", "--out", str(out2)]) == 2
    assert "--ammo: cannot override a saved solution" in capsys.readouterr().err
    assert main(["report", model, "--out", str(tmp_path / "no" / "x.html")]) == 2
    assert "--out: cannot write" in capsys.readouterr().err
    bad = tmp_path / "bad.json"
    bad.write_text('{"format": "something"}')
    assert main(["report", str(bad), "--out", str(out2)]) == 2
    assert "format: not an adgt solution" in capsys.readouterr().err


# ---------------------------------------------------------------------- the typed game
@pytest.fixture(scope="module")
def unknown_ammo():
    """The hand-solved typed game: V = 4.5 at q = 0.25, full information 2 and 16/3."""
    return adgt.solve(adgt.load_model(ROOT / "models" / "unknown-ammo.yaml"))


def test_typed_page_has_the_proved_numbers(tmp_path, unknown_ammo) -> None:
    res = unknown_ammo
    path = res.to_html(tmp_path / "typed.html", seeds=[0])
    text = path.read_text()
    assert text.count("<script") == 2 and text.count("</script>") == 2
    assert set(re.findall(r"https?://[^\s\"'<>)]+", text)) == {"http://www.w3.org/2000/svg"}
    assert "<link" not in text and "src=" not in text
    data = json.loads(DATA.search(text).group(1))
    assert data["format"] == "adgt-explorer-typed" and data["converged"]
    assert data["model_hash"] == explorer.model_hash(res.model)
    assert data["bracket"] == list(res.interval())
    assert data["bracket"][0] <= 4.5 <= data["bracket"][1]
    assert data["value_of_information"] == list(res.value_of_information())
    assert data["value_of_information"][0] <= 5 / 3 <= data["value_of_information"][1]
    assert data["worst_type_premium"] == list(res.worst_type_premium())
    assert data["worst_type_premium"][0] <= 5 / 6 <= data["worst_type_premium"][1]
    assert [(t["name"], t["probability"], t["ammo"]) for t in data["types"]] == \
        [("unarmed", 0.75, 0), ("armed", 0.25, 1)]
    full = res.full_information()
    assert [t["value_interval"] for t in data["types"]] == [f["value_interval"] for f in full]
    lo, up = data["types"][1]["value_interval"]
    assert lo <= 16 / 3 <= up
    check = res.check()
    assert data["best_reply"]["per_type"] == [check["per_type"]["unarmed"],
                                              check["per_type"]["armed"]]
    assert data["best_reply"]["expected"] == check["expected"]


def test_typed_plays_are_those_of_simulate_typed(unknown_ammo) -> None:
    from adgt.bayes.play import simulate_typed

    res = unknown_ammo
    model = res.model
    data = explorer.page_data(res, seeds=[3, 5], compare=False)
    assert data["best_reply"] is None
    assert [(p["red_type"], p["seed"]) for p in data["plays"]] == \
        [("unarmed", 3), ("armed", 3), ("unarmed", 5), ("armed", 5)]
    for play in data["plays"]:
        run = simulate_typed(res, seed=play["seed"], red_type=play["red_type"], max_steps=200)
        assert [tuple(model.nodes[i] for i in pos) for pos in play["positions"]] == \
            [tuple(p) for p in run.positions]
        assert [model.graphs[k] for k in play["graphs"]] == run.graphs
        assert play["switches"] == run.switches and play["cost"] == run.cost
        assert play["beliefs"] == [[b["unarmed"], b["armed"]] for b in run.beliefs]
        assert play["reached_goal"] == run.reached_goal
    # blue goes to a; the armed type storms, and the storm tells blue the type
    armed = data["plays"][1]
    assert armed["beliefs"][0] == [0.75, 0.25] and armed["beliefs"][1] == [0.0, 1.0]
    assert armed["switches"] == [0, 1, 1] and armed["cost"][-1] == 12.0


def test_typed_page_options_and_cli(tmp_path, capsys, unknown_ammo) -> None:
    with pytest.raises(OptionError, match="all_states: a model with red.types"):
        explorer.page_data(unknown_ammo, all_states=True)
    with pytest.raises(OptionError, match="max_steps: must be an integer >= 1"):
        explorer.page_data(unknown_ammo, max_steps=0)
    out = tmp_path / "typed.html"
    model = str(ROOT / "models" / "unknown-ammo.yaml")
    assert main(["report", model, "--out", str(out), "--seeds", "1"]) == 0
    assert "(red's ammo private), 2 plays with blue's belief" in capsys.readouterr().out
    data = json.loads(DATA.search(out.read_text()).group(1))
    assert data["bracket"] == list(unknown_ammo.interval())
    assert [p["seed"] for p in data["plays"]] == [1, 1]


def unclosed_typed():
    """A typed game stopped before its first search trial (the bracket is proved, not closed),
    with a third type that has its own moves (it may storm from calm only)."""
    from adgt.bayes import solve_typed

    spec = adgt.load_model(ROOT / "models" / "unknown-ammo.yaml").to_dict()
    spec["red"]["types"][0]["probability"] = 0.5
    spec["red"]["types"].append({"name": "stormy", "probability": 0.25, "ammo": 2,
                                 "moves": {"calm": ["storm"]}})
    return solve_typed(adgt.Model.from_dict(spec), time_limit=1e-9)


def test_typed_page_of_an_unclosed_bracket(tmp_path, capsys, monkeypatch) -> None:
    import adgt.cli

    res = unclosed_typed()
    assert not res.converged
    data = explorer.page_data(res, seeds=[0])
    assert not data["converged"] and data["best_reply"] is None  # checked once it closes
    assert data["bracket"] == list(res.interval())
    assert [t["moves"] for t in data["types"]][1:] == [[[0, 1], [0, 1]], [[0, 1], [1]]]
    monkeypatch.setattr(adgt.cli, "solve_from_args", lambda args: res)
    out = tmp_path / "unclosed.html"
    model = str(ROOT / "models" / "unknown-ammo.yaml")
    assert main(["report", model, "--out", str(out)]) == adgt.cli.EXIT_UNCERTIFIED
    err = capsys.readouterr().err
    assert "the value bracket did not close" in err and "(the page says so)" in err
    assert json.loads(DATA.search(out.read_text()).group(1))["converged"] is False
