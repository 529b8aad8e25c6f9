"""Resource limits: counts without building the game, memory estimate, budget and refusal."""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

import pytest

import adgt
from adgt import resources
from adgt.cli import main
from adgt.resources import (
    BUDGET_ENV,
    check_resources,
    estimate_memory,
    game_size,
    get_memory_budget,
    memory_budget,
    parse_bytes,
)
from adgt.state_space import JointStateGraph
from conftest import MODELS, tiny_random_model

TWO = str(Path(__file__).resolve().parents[1] / "models" / "two-branches.yaml")


@pytest.mark.parametrize(("n", "seed", "robots", "K"), [(4, 0, 1, 2), (5, 1, 2, 2), (5, 2, 3, 3),
                                                        (6, 3, 2, 1), (4, 4, 4, 2)])
@pytest.mark.parametrize("reduce", [True, False])
def test_counts_bound_the_built_game(n, seed, robots, K, reduce):
    model = tiny_random_model(n, seed, K=K, robots=robots)
    bound = game_size(model, reduce=reduce)
    game = JointStateGraph.from_model(model, reduce=reduce)
    assert game.num_positions <= bound.num_positions
    assert game.num_actions <= bound.num_actions
    assert bound.num_states == bound.num_ammo * bound.num_graphs * bound.num_positions
    exact = game_size(model, reduce=reduce, exact=True)
    assert (exact.num_positions, exact.num_actions) == (game.num_positions, game.num_actions)
    assert exact.exact and not bound.exact


def test_counts_are_exact_for_one_robot_with_wait_loops(two_branches):
    size = game_size(two_branches)
    game = JointStateGraph.from_model(two_branches)
    assert (size.num_positions, size.num_actions) == (game.num_positions, game.num_actions) \
        == (4, 8)
    # M robots on the same start, all nodes with wait loops: every multiset is reachable
    m3 = two_branches.with_(robots=3)
    assert game_size(m3).num_positions == math.comb(4 + 2, 3) == \
        JointStateGraph.from_model(m3).num_positions
    assert game_size(m3, reduce=False).num_positions == 4**3


def test_counts_are_cheap_for_huge_games(two_branches):
    big = two_branches.with_(robots=5000, ammo=10**9)
    t = time.perf_counter()
    size = game_size(big)
    assert time.perf_counter() - t < 1.0
    assert size.num_positions == math.comb(4 + 5000 - 1, 5000)
    assert size.memory_bytes > 2**40


def test_estimate_grows_with_size():
    kw = {"num_graphs": 2, "num_robots": 2, "num_ammo": 3}
    assert estimate_memory(10, 100, **kw) < estimate_memory(1000, 100, **kw) \
        < estimate_memory(1000, 10**6, **kw)


def test_solve_refuses_over_budget_before_building(two_branches, monkeypatch):
    called = []
    monkeypatch.setattr(JointStateGraph, "from_model",
                        classmethod(lambda cls, *a, **k: called.append(1)))
    with memory_budget("1M"), pytest.raises(adgt.ResourceError) as exc:
        adgt.solve(two_branches)
    msg = str(exc.value)
    assert not called
    assert len(msg.splitlines()) == 1
    for part in ("4 joint positions", "16 states", "8 joint actions", "1.0 MiB",
                 BUDGET_ENV, "use less ammo"):
        assert part in msg


def test_huge_game_refused_with_suggestions(two_branches):
    big = two_branches.with_(robots=60, ammo=40)
    with pytest.raises(adgt.ResourceError, match="use fewer robots, use less ammo"):
        adgt.solve(big)
    with pytest.raises(adgt.ResourceError, match="keep robots indistinguishable"):
        check_resources(big, reduce=False)


def test_budget_from_environment(monkeypatch, two_branches):
    monkeypatch.setenv(BUDGET_ENV, "2K")
    assert get_memory_budget() == 2048
    with pytest.raises(adgt.ResourceError):
        check_resources(two_branches)
    monkeypatch.setenv(BUDGET_ENV, "0")
    assert get_memory_budget() is None
    check_resources(two_branches.with_(robots=200, ammo=50))  # no limit
    monkeypatch.setenv(BUDGET_ENV, "lots")
    with pytest.raises(adgt.OptionError, match=BUDGET_ENV):
        get_memory_budget()
    monkeypatch.delenv(BUDGET_ENV)
    assert 0 < get_memory_budget() <= resources.machine_memory() * 3 // 4
    assert 0 < resources.default_budget() <= resources.machine_memory() * 3 // 4


def test_default_budget_is_at_most_what_is_available(monkeypatch):
    avail = resources.available_memory()  # free memory plus this process's resident set
    assert avail is None or 0 < avail <= 2 * resources.machine_memory()
    monkeypatch.setattr(resources, "available_memory", lambda: 2**30)
    assert resources.default_budget() == min(2**30, resources.machine_memory() * 3 // 4)
    monkeypatch.setattr(resources, "available_memory", lambda: None)
    assert resources.default_budget() == resources.machine_memory() * 3 // 4


def test_memory_budget_context_nests():
    outer = get_memory_budget()
    with memory_budget("1G"):
        assert get_memory_budget() == 2**30
        with memory_budget(None):
            assert get_memory_budget() is None
        assert get_memory_budget() == 2**30
    assert get_memory_budget() == outer


@pytest.mark.parametrize(("text", "value"), [("0", 0), ("512", 512), ("1K", 1024),
                                             ("1.5G", 3 * 2**29), ("2 GiB", 2**31),
                                             ("3mb", 3 * 2**20), (7, 7), (1e3, 1000)])
def test_parse_bytes(text, value):
    assert parse_bytes(text) == value


@pytest.mark.parametrize("bad", ["", "G", "-1G", "1X", "one", float("nan"), -5, True])
def test_parse_bytes_rejects(bad):
    with pytest.raises(adgt.OptionError, match="memory budget"):
        parse_bytes(bad)


def test_cli_info(capsys):
    assert main(["info", TWO]) == 0
    out = capsys.readouterr().out
    assert "joint positions:  4" in out and "joint actions:    8" in out
    assert "states:           16" in out and "exact" in out
    assert main(["info", TWO, "--robots", "3", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["num_positions"] == 20 and d["exact"] and d["fits"]
    assert main(["info", TWO, "--robots", "3000", "--ammo", "100", "--memory-budget", "1G"]) == 0
    out = capsys.readouterr().out
    assert "upper bounds" in out and "adgt solve would refuse this game" in out


def test_cli_solve_refusal_exit_2(capsys, monkeypatch):
    monkeypatch.setenv(BUDGET_ENV, "1K")
    assert main(["solve", TWO]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("adgt: error: resources:")
    assert main(["info", TWO, "--memory-budget", "x"]) == 2
    assert "memory budget" in capsys.readouterr().err


def test_absurd_sizes_are_reported_not_crashed(two_branches, capsys):
    huge = two_branches.with_(robots=10_000)
    with pytest.raises(adgt.ResourceError) as exc:
        check_resources(huge, reduce=False)
    msg = str(exc.value)
    assert "over 10^6020 joint positions" in msg and "needs over 2^" in msg
    assert BUDGET_ENV not in msg  # no budget can hold it: do not suggest raising it
    assert resources.format_count(10**400) == "over 10^399"
    assert main(["info", TWO, "--robots", "10000", "--distinguishable", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["num_positions"].startswith("over 10^") and d["fits"] is False


def test_info_falls_back_to_bounds_when_the_graph_cannot_be_built(tmp_path, capsys):
    path = tmp_path / "chain.yaml"
    path.write_text("name: chain\ngoal: 3\ngraphs: [a]\nedges:\n"
                    "  - {from: 1, to: 2, weights: [1]}\n  - {from: 2, to: 3, weights: [1]}\n"
                    "wait_cost: 1\nred: {ammo: 0}\nrobots: 40\nstart: {positions: [1]}\n")
    assert main(["info", str(path)]) == 0
    out = capsys.readouterr().out
    assert "joint positions:  861" in out
    # 3**40 positional keys overflow, the multiset index (41**3 count keys) does not
    assert main(["info", str(path), "--exact"]) == 0
    assert "joint positions:  861" in capsys.readouterr().out
    # distinguishable robots: 3**40 joint positions are refused before anything is built
    assert main(["info", str(path), "--exact", "--distinguishable"]) == 2
    assert "memory budget" in capsys.readouterr().err


# ---------------------------------------------------------------------- exact counts, phases
@pytest.mark.parametrize("reduce", [True, False])
@pytest.mark.parametrize("name,robots", [("ten-nodes", 2), ("coordination", 3),
                                         ("bridge-and-road", 2)])
def test_count_pass_equals_the_built_game(name, robots, reduce):
    from adgt.state_space import JointStateGraph, count_joint_game

    model = adgt.load_model(MODELS / f"{name}.yaml").with_(robots=robots)
    game = JointStateGraph.from_model(model, reduce=reduce)
    assert count_joint_game(model, reduce=reduce) == (game.num_positions, game.num_actions)
    size = resources.game_size(model, reduce=reduce, exact=True)
    assert size.exact and (size.num_positions, size.num_actions) == \
        (game.num_positions, game.num_actions)


def test_refusal_on_the_bounds_is_rechecked_with_exact_counts():
    model = adgt.random_model(12, seed=2, robots=3, ammo=2)
    bound = resources.game_size(model)
    exact = resources.game_size(model, exact=True)
    assert exact.num_actions < bound.num_actions  # the bound overcounts here
    between = (exact.memory_bytes + bound.memory_bytes) // 2
    size = resources.check_resources(model, budget=between)  # fits once counted exactly
    assert size.exact and size.memory_bytes == exact.memory_bytes
    with pytest.raises(adgt.ResourceError, match="needs about"):
        resources.check_resources(model, budget=exact.memory_bytes - 1)


def test_refusal_counts_exactly_and_stops_once_nothing_fits(monkeypatch):
    """A game whose bounds do not fit is counted exactly (no game built) when its bound is
    at most EXACT_COUNT_MAX_ACTIONS, and the count stops as soon as the positions and actions
    found so far no longer fit, so a refusal does not wait for the whole count."""
    from adgt.state_space import count_joint_game

    model = adgt.random_model(12, seed=2, robots=3, ammo=2)
    bound, exact = resources.game_size(model), resources.game_size(model, exact=True)
    between = (exact.memory_bytes + bound.memory_bytes) // 2
    monkeypatch.setattr(resources, "EXACT_COUNT_MAX_ACTIONS", bound.num_actions)
    assert resources.check_resources(model, budget=between).exact
    seen = []
    P, A = count_joint_game(model, stop=lambda p, a: seen.append((p, a)) or a > 100)
    assert 100 < A < exact.num_actions and exact.num_positions > P and seen[-1] == (P, A)
    assert count_joint_game(model, stop=lambda p, a: False) == \
        (exact.num_positions, exact.num_actions)
    # refused on the partial counts, which already do not fit
    monkeypatch.setattr(resources, "count_joint_game",
                        lambda m, reduce, stop, workers=1: seen.append("counted")
                        or count_joint_game(m, reduce=reduce, stop=stop, workers=workers))
    with pytest.raises(adgt.ResourceError, match="counting stopped at .* already too many"):
        resources.check_resources(model, budget=exact.memory_bytes - 1)
    assert seen[-1] == "counted"
    # a bound above EXACT_COUNT_MAX_ACTIONS is refused at once, without the count
    monkeypatch.setattr(resources, "EXACT_COUNT_MAX_ACTIONS", bound.num_actions - 1)
    seen.clear()
    with pytest.raises(adgt.ResourceError, match="up to"):
        resources.check_resources(model, budget=between)
    assert not seen


def test_solve_builds_once_where_the_guard_counts(monkeypatch):
    """``adgt.solve`` of a game whose bounds do not fit builds it in the guard (no separate
    count, no second build): the same certified result as a solve that never counted."""
    model = adgt.random_model(12, seed=2, robots=3, ammo=2)
    bound, exact = resources.game_size(model), resources.game_size(model, exact=True)
    with memory_budget(None):
        plain = adgt.solve(model)
    calls = []
    monkeypatch.setattr(resources, "count_joint_game", lambda *a, **k: calls.append("count"))
    monkeypatch.setattr(JointStateGraph, "from_model",
                        classmethod(lambda cls, *a, **k: calls.append("from_model")))
    with memory_budget((exact.memory_bytes + bound.memory_bytes) // 2):
        fused = adgt.solve(model)
    assert not calls
    for name in ("v_lower", "v_upper", "bound_lower", "bound_upper"):
        assert getattr(fused, name).tobytes() == getattr(plain, name).tobytes(), name
    assert fused.build_time_s > 0


def test_exact_count_refused_only_when_the_count_does_not_fit():
    model = adgt.random_model(12, seed=2, robots=3, ammo=2)
    bound = resources.game_size(model)
    need = resources.count_memory(model, bound.num_positions)
    assert need < 300 * 2**20  # tiny: the interpreter, the positions and one batch
    assert resources.count_fits(model, bound.num_positions, need) is None
    assert resources.game_size(model, exact=True, budget=need).exact  # the game does not fit
    assert need < bound.memory_bytes
    with pytest.raises(adgt.ResourceError, match="counting the joint actions .* needs about"):
        resources.game_size(model, exact=True, budget=need - 1)
    assert resources.count_seconds(10**9) > 60  # the count's time: a rough upper bound


def test_info_exact_counts_a_game_over_the_budget_and_says_how_long(monkeypatch, capsys):
    monkeypatch.setattr(resources, "COUNT_ACTIONS_PER_SECOND", 1)  # as for a huge game
    assert main(["info", TWO, "--robots", "3", "--exact", "--memory-budget", "230M"]) == 0
    out, err = capsys.readouterr()
    assert "exact (one pass" in out and "adgt solve would refuse this game" in out
    assert err.startswith("adgt: counting up to ") and "may take up to about" in err
    assert main(["info", TWO, "--robots", "3", "--exact", "--memory-budget", "1K"]) == 2
    assert "counting the joint actions" in capsys.readouterr().err


def test_polish_threshold_is_the_solvers():
    from adgt import shapley

    assert resources.POLISH_MAX_CHOICES == shapley.POLISH_MAX_CHOICES
    # one definition, in resources, imported by the solver (no copy of the number elsewhere)
    package = Path(resources.__file__).parent
    for path in package.rglob("*.py"):
        if path.name != "resources.py":
            text = path.read_text()
            assert "\nPOLISH_MAX_CHOICES = " not in text and "\nCHUNK_ACTIONS = " not in text, path
    assert shapley.CHUNK_ACTIONS == resources.CHUNK_ACTIONS


def test_solve_skips_a_check_that_does_not_fit(monkeypatch, capsys):
    from adgt import shapley

    monkeypatch.setattr(shapley, "POLISH_MAX_CHOICES", 0)  # as for a game too large to polish
    monkeypatch.setattr(resources, "POLISH_MAX_CHOICES", 0)
    model = adgt.load_model(MODELS / "two-branches.yaml")
    size = resources.game_size(model, exact=True)
    assert size.polish_bytes == 0 and size.check_bytes == size.phases["check"]
    assert size.check_bytes > size.memory_bytes
    monkeypatch.setenv(resources.BUDGET_ENV, str((size.memory_bytes + size.check_bytes) // 2))
    assert main(["solve", str(MODELS / "two-branches.yaml")]) == 0
    out, err = capsys.readouterr()
    assert "value:           7.499999995" in out and "exploitability" not in out
    assert err.startswith("adgt: warning: resources: the equilibrium check") and "skipped" in err
    assert err.count("\n") == 1  # one line
    monkeypatch.delenv(resources.BUDGET_ENV)
    assert main(["solve", str(MODELS / "two-branches.yaml")]) == 0
    assert "exploitability" in capsys.readouterr().out


def _phase_peaks(model, polish: bool = True) -> tuple[dict, dict]:
    """tracemalloc peak of each phase of ``adgt solve`` (arrays, not the interpreter);
    without ``polish`` the check computes both best responses itself."""
    import tracemalloc
    import warnings

    from adgt.evaluation import check_equilibrium
    from adgt.polish import polish_bracket

    adgt.solve(model)  # imports and compiled kernels outside the measurement
    peaks, sol = {}, None
    tracemalloc.start()
    try:
        game = JointStateGraph.from_model(model)
        peaks["build"] = tracemalloc.get_traced_memory()[1]
        for name, run in (("solve", lambda s: adgt.solve(model, game=game, polish=False)),
                          ("polish", polish_bracket), ("check", check_equilibrium)):
            if name == "polish" and not polish:
                continue
            tracemalloc.reset_peak()
            cur = tracemalloc.get_traced_memory()[0]
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                out = run(sol if name != "solve" else None)
            peaks[name] = tracemalloc.get_traced_memory()[1] - cur
            if name != "check":
                sol = out
    finally:
        tracemalloc.stop()
    est = resources.check_resources(model, game=game, budget=0).phases
    if sol.best_response_values is not None:
        est = {**est, "check": est["check_known"]}
    return peaks, est


@pytest.mark.slow
@pytest.mark.parametrize("polish", [True, False])
@pytest.mark.parametrize(("name", "robots"), [("ten-nodes", 3), ("coordination", 4),
                                              ("bridge-and-road", 3)])
def test_estimate_bounds_every_phase(name, robots, polish):
    """Each phase's estimate, less the interpreter and the solve's modules and compiled
    kernels (which tracemalloc does not see), bounds the arrays the phase allocates: the
    check with the polish's best-response values or (no polish) computing both."""
    model = adgt.load_model(MODELS / f"{name}.yaml").with_(robots=robots)
    peaks, est = _phase_peaks(model, polish)
    fixed = {"build": resources.OVERHEAD_BYTES}
    for phase, peak in peaks.items():
        own = est[phase] - fixed.get(phase, resources.OVERHEAD_BYTES
                                     + resources.SOLVE_OVERHEAD_BYTES)
        assert peak <= own, (phase, peak, own)
    assert est["build"] <= est["solve"] <= est["polish"]


def test_polish_skipped_when_it_does_not_fit():
    model = adgt.load_model(MODELS / "ten-nodes.yaml").with_(robots=2)
    size = resources.game_size(model, exact=True)
    assert size.memory_bytes < size.polish_bytes
    with memory_budget((size.memory_bytes + size.polish_bytes) // 2), \
            pytest.warns(UserWarning, match="bracket polish .* needs about .* skipped") as rec:
        sol = adgt.solve(model)
    assert len(rec) == 1 and len(str(rec[0].message).splitlines()) == 1
    assert not sol.polished and "polish_skipped" in sol.stage_stats
    assert sol.stage_stats["verified"]  # the bracket of value iteration, still proved
    with memory_budget(None):
        full = adgt.solve(model)
    assert full.polished and "polish_skipped" not in full.stage_stats
    lo, up = sol.interval()
    assert lo <= full.interval()[1] and full.interval()[0] <= up


def test_cli_skips_polish_and_check_in_one_line_each(monkeypatch, capsys):
    path = str(MODELS / "ten-nodes.yaml")
    size = resources.game_size(adgt.load_model(path), exact=True)
    monkeypatch.setenv(BUDGET_ENV, str((size.memory_bytes + size.polish_bytes) // 2))
    assert main(["solve", path]) in (0, 3)
    out, err = capsys.readouterr()
    lines = err.splitlines()
    assert "value:" in out and "exploitability" not in out
    assert any("bracket polish" in x and "skipped" in x for x in lines)
    assert any("equilibrium check" in x and "skipped" in x for x in lines)
    assert all(x.startswith("adgt: ") for x in lines)


def test_info_shows_each_phase(capsys):
    assert main(["info", TWO, "--robots", "2"]) == 0
    out = capsys.readouterr().out
    assert "bracket polish:   about" in out and "equilibrium check: about" in out
    assert main(["info", TWO, "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert set(d["phases"]) == {"build", "solve", "polish", "check", "check_known"}
    assert d["memory_bytes"] == max(d["phases"]["build"], d["phases"]["solve"])
