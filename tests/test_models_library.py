"""Every scenario in models/ loads, solves, and produces the numbers its header documents."""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest

import adgt
from adgt.policy import equilibrium_policies
from adgt.simulation import simulate

ROOT = Path(__file__).resolve().parents[1]
MODELS = ROOT / "models"
FILES = sorted(p.name for p in MODELS.glob("*.yaml") if not p.name.endswith(".study.yaml"))

VALUE_TOL = 1e-6  # relative; the solver certifies 1e-7
DOC_TOL = 5e-5  # numbers quoted with 4 decimals in the headers
PROB_TOL = 1e-5


@functools.cache
def solved(name: str, overrides: tuple = ()) -> adgt.SolveResult:
    model = adgt.load_model(MODELS / name)
    if overrides:
        model = model.with_(**dict(overrides))
    return adgt.solve(model)


@dataclass(frozen=True)
class Case:
    """A documented number: the value (and optionally bounds/strategies) at a state."""

    file: str
    value: float
    overrides: tuple = ()
    state: tuple | None = None
    per_robot: float | None = None
    bounds: tuple[float, float] | None = None
    blue: dict = field(default_factory=dict)  # {(moves as tuples): probability}; unique ones only
    red: dict = field(default_factory=dict)  # {graph: probability}
    quoted: tuple[str, ...] = ()  # strings the file's header must contain

    @property
    def id(self) -> str:
        extra = ",".join(f"{k}={v}" for k, v in self.overrides)
        return f"{self.file}[{extra}]{self.state or ''}"


def _moves(*pairs) -> tuple:
    return tuple(tuple(p) for p in pairs)


CASES = [
    # two-branches: the hand-solved reference game
    Case("two-branches.yaml", 7.5, bounds=(6, 9),
         blue={_moves((1, 2)): 0.5, _moves((1, 3)): 0.5}, red={"g1": 0.75, "g2": 0.25},
         quoted=("7.5",)),
    # mixing with waiting: the paper's numbers, exactly
    Case("mixing-with-waiting.yaml", 8.0, bounds=(7, 12),
         blue={_moves((1, 1)): 0.5, _moves((1, 2)): 0.25, _moves((1, 3)): 0.25},
         red={"g1": 0.5, "g2": 0.25, "g3": 0.25},
         quoted=("[0.5, 0.25, 0.25]", "value 8", "J_lower = 7, J_upper = 12")),
    Case("mixing-with-waiting.yaml", 7.5, state=([1], "g2", 1), bounds=(6, 9),
         blue={_moves((1, 2)): 0.5, _moves((1, 3)): 0.5}, red={"g2": 0.75, "g3": 0.25},
         quoted=("[0, 0.5, 0.5]", "[0, 0.75, 0.25]", "value 7.5")),
    Case("mixing-with-waiting.yaml", 7.0, overrides=(("ammo", 0),), quoted=("7 on g1",)),
    Case("mixing-with-waiting.yaml", 6.0, overrides=(("ammo", 0), ("start_graph", "g2")),
         quoted=("6 on g2",)),
    # coordination: 20 for one robot, 13 per robot for two
    Case("coordination.yaml", 20.0, overrides=(("robots", 1),), bounds=(5, 20),
         quoted=("value = 4 + 16 = 20",)),
    Case("coordination.yaml", 26.0, per_robot=13.0, bounds=(10, 40),
         blue={_moves((1, 3), (1, 2)): 1.0}, red={"g2": 1.0},
         quoted=("13 per robot", "J_lower = 10, J_upper = 40")),
    Case("coordination.yaml", 26.0, overrides=(("ammo", 2),), quoted=("ammo 2",)),
    Case("coordination.yaml", 20.0, overrides=(("ammo", 2), ("robots", 1))),
    Case("coordination.yaml", 5.0, overrides=(("ammo", 0), ("robots", 1)),
         quoted=("5 for one robot",)),
    Case("coordination.yaml", 10.0, overrides=(("ammo", 0),), quoted=("10 for two",)),
    # the leading robot waits at the sheltered node 5 so both cross the risky edges together
    Case("coordination.yaml", 20.0, state=([5, 4], "g2", 1),
         blue={_moves((5, 5), (4, 6)): 1.0}, quoted=("(5,4) -> (5,6)",)),
    Case("coordination.yaml", 17.0, state=([5, 6], "g2", 1),
         blue={_moves((5, 7), (6, 7)): 1.0}),
    # bridge and road (named nodes and graphs, irreversible red moves)
    Case("bridge-and-road.yaml", 17.875, per_robot=8.9375, bounds=(10, 18),
         red={"bridge_out": 7 / 16, "trees_down": 9 / 16},
         quoted=("8.9375 = 143/16", "17.875", "J_lower = 5, J_upper = 9")),
    Case("bridge-and-road.yaml", 8.9375, overrides=(("robots", 1),), bounds=(5, 9),
         blue={_moves(("base", "road")): 9 / 16, _moves(("base", "bank")): 7 / 16},
         red={"bridge_out": 7 / 16, "trees_down": 9 / 16}, quoted=("9/16", "7/16")),
    Case("bridge-and-road.yaml", 6.2472, overrides=(("robots", 1), ("ammo", 1)),
         quoted=("6.2472",)),
    Case("bridge-and-road.yaml", 5.0, overrides=(("robots", 1), ("ammo", 0)),
         quoted=("ammo 0: 5",)),
    # the larger game
    Case("ten-nodes.yaml", 55.5818, per_robot=13.8954, bounds=(48, 72),
         quoted=("55.5818", "13.8954", "J_lower = 48", "J_upper = 72")),
    Case("ten-nodes.yaml", 14.5630, overrides=(("robots", 1),), quoted=("14.5630",)),
    Case("ten-nodes.yaml", 12.0, overrides=(("robots", 1), ("ammo", 0)),
         quoted=("ammo 0: 12 per robot",)),
    Case("ten-nodes.yaml", 55.1596, overrides=(("ammo", 1),), quoted=("55.1596",)),
    Case("ten-nodes.yaml", 27.9025, overrides=(("robots", 2), ("ammo", 2)),
         quoted=("27.9025",)),
    Case("unknown-ammo.yaml", 4.5, quoted=("value 4.5", "5/3", "5/6")),
]


@pytest.mark.slow
@pytest.mark.parametrize("name", FILES)
def test_every_model_loads_solves_and_is_documented(name: str) -> None:
    text = (MODELS / name).read_text()
    assert text.startswith("#"), f"{name}: needs a comment header saying what it shows"
    model = adgt.load_model(MODELS / name)
    assert model.name == name.removesuffix(".yaml")
    sol = solved(name)
    assert sol.converged
    lo, up = sol.interval()
    assert lo <= up and up - lo <= 1e-6 * max(1.0, up)
    if model.is_typed:  # blue does not know red's ammo: a bracket at the prior, no J bounds
        assert any(c.file == name for c in CASES), f"{name}: add its numbers to CASES"
        return
    jl, ju = sol.bounds()
    assert jl <= sol.value() * (1 + 1e-9) and sol.value() <= ju * (1 + 1e-9)
    assert any(c.file == name and not c.overrides and c.state is None for c in CASES), \
        f"{name}: add its documented start-state numbers to CASES"


@pytest.mark.slow
@pytest.mark.parametrize("case", CASES, ids=lambda c: c.id)
def test_documented_numbers(case: Case) -> None:
    sol = solved(case.file, case.overrides)
    # 4-decimal numbers are rounded: DOC_TOL; the others are exact up to the certificate
    rounded = abs(case.value * 1e4 - round(case.value * 1e4)) < 1e-6 and \
        abs(case.value * 16 - round(case.value * 16)) > 1e-9
    tol = DOC_TOL if rounded else VALUE_TOL * max(1.0, abs(case.value))
    assert sol.value(case.state) == pytest.approx(case.value, abs=tol)
    if case.per_robot is not None:
        assert sol.value(case.state) / sol.model.robots == pytest.approx(case.per_robot,
                                                                         abs=DOC_TOL)
    if case.bounds is not None:
        assert sol.bounds(case.state) == pytest.approx(case.bounds, rel=1e-6)
    strat = sol.strategies(case.state) if case.blue or case.red else {}
    if case.blue:
        got = {tuple(sorted(tuple(m) for m in e["moves"])): e["probability"]
               for e in strat["blue"] if e["probability"] > PROB_TOL}
        want = {tuple(sorted(k)): v for k, v in case.blue.items()}
        assert set(got) == set(want)
        for k, v in want.items():
            assert got[k] == pytest.approx(v, abs=PROB_TOL)
    if case.red:
        got = {e["graph"]: e["probability"] for e in strat["red"] if e["probability"] > PROB_TOL}
        assert set(got) == set(case.red)
        for g, v in case.red.items():
            assert got[g] == pytest.approx(v, abs=PROB_TOL)
    text = (MODELS / case.file).read_text()
    header = "\n".join(line for line in text.splitlines() if line.startswith("#"))
    for s in case.quoted:
        assert s in header, f"{case.file}: header should quote {s!r}"


def test_bridge_and_road_uses_names_and_irreversible_moves() -> None:
    model = adgt.load_model(MODELS / "bridge-and-road.yaml")
    assert all(isinstance(n, str) for n in model.nodes)
    assert model.graphs == ("intact", "bridge_out", "trees_down", "both_blocked")
    both = model.graph_index("both_blocked")
    assert model.red_moves[both] == (both,)  # nothing leads back
    sol = solved("bridge-and-road.yaml")
    # every equilibrium sends on average 7/8 of a robot to the bank and 9/8 to the road
    mass: dict[str, float] = {}
    for e in sol.strategies()["blue"]:
        for _, v in e["moves"]:
            mass[v] = mass.get(v, 0.0) + e["probability"]
    assert mass["bank"] == pytest.approx(7 / 8, abs=PROB_TOL)
    assert mass["road"] == pytest.approx(9 / 8, abs=PROB_TOL)


def test_multiple_robots_help_in_the_larger_game() -> None:
    per4 = solved("ten-nodes.yaml").value() / 4
    per1 = solved("ten-nodes.yaml", (("robots", 1),)).value()
    assert per4 < per1


def test_ten_nodes_sampled_play_is_consistent() -> None:
    sol = solved("ten-nodes.yaml")
    model = sol.model
    blue, red = equilibrium_policies(sol)
    run = simulate(sol.game, blue, red, seed=1)
    assert run.reached_goal
    assert run.positions[0] == (1, 1, 1, 1) and run.graphs[0] == "g1" and run.ammo[0] == 5
    assert all(p == 10 for p in run.positions[-1])
    W = model.W
    for t in range(run.num_steps):
        k = model.graph_index(run.graphs[t])
        step = sum(W[k, model.node_index(u), model.node_index(v)]
                   for u, v in zip(run.positions[t], run.positions[t + 1], strict=True))
        assert np.isfinite(step)
        assert run.cost[t + 1] - run.cost[t] == pytest.approx(step)
        switched = run.graphs[t + 1] != run.graphs[t]
        assert run.ammo[t + 1] == run.ammo[t] - int(switched)
