"""The explorer page in a real browser: headless Chromium driven by Selenium.

The ``browser`` fixture (``tests/conftest.py``, ``tests/chromium.py``) needs Debian's ``chromium``
and ``chromium-driver`` and the ``selenium`` package; without them the tests are skipped, or fail
when ``ADGT_REQUIRE_BROWSER=1`` (``.ci/run`` sets it once the browser is installed).
"""

from __future__ import annotations

from pathlib import Path

import pytest
from chromium import console_errors

import adgt
from adgt.policy import equilibrium_policies, state_labels
from adgt.simulation import simulate

ROOT = Path(__file__).resolve().parents[1]

pytestmark = pytest.mark.slow  # a real browser: the slow tier


@pytest.fixture(scope="module")
def ten_nodes() -> adgt.SolveResult:
    return adgt.solve(adgt.load_model(ROOT / "models" / "ten-nodes.yaml"))


def _open(driver, path: Path) -> None:
    driver.get(path.resolve().as_uri())
    assert driver.find_element("tag name", "body").get_attribute("data-ready") == "1"


def _shown_blue(driver) -> list[tuple[float, str, str]]:
    return [(float(li.get_attribute("data-prob")), li.get_attribute("data-moves"), li.text)
            for li in driver.find_elements("css selector", "#blue-list li")]


def _shown_red(driver) -> list[tuple[str, float]]:
    return [(r.get_attribute("data-graph"), float(r.get_attribute("data-prob")))
            for r in driver.find_elements("css selector", "#red-list .bar")]


def _expected_blue(sol, state) -> list[tuple[float, str]]:
    return [(e["probability"], ", ".join(f"{u}->{v}" for u, v in e["moves"]))
            for e in sol.strategies(state)["blue"]]


def _status(driver) -> str:
    return driver.find_element("id", "state-status").text


def test_start_state_is_shown_as_adgt_solve_prints_it(browser, ten_nodes, tmp_path) -> None:
    sol = ten_nodes
    path = sol.to_html(tmp_path / "ten.html")
    _open(browser, path)
    summary = sol.summary().splitlines()
    i = summary.index("blue strategy:")
    j = summary.index("red strategy (next graph):")
    blue_lines = [s.strip() for s in summary[i + 1:j]]
    red_lines = [s.strip() for s in summary[j + 1:] if s.startswith("  ")]
    shown = _shown_blue(browser)
    assert [text for _, _, text in shown] == blue_lines
    assert [(q, mv) for q, mv, _ in shown] == _expected_blue(sol, None)
    red_text = [" ".join(r.find_element("class name", "q").text.split() +
                         [r.get_attribute("data-graph")])
                for r in browser.find_elements("css selector", "#red-list .bar")]
    assert [" ".join(s.split()) for s in red_lines] == red_text
    assert browser.find_element("id", "value").text.split()[1] == f"{sol.value():.10g}"
    assert "(the start state)" in _status(browser)
    assert console_errors(browser) == []


def test_pick_a_state_step_a_play_and_click(browser, ten_nodes, tmp_path) -> None:
    from selenium.webdriver.support.ui import Select

    sol = ten_nodes
    game, model = sol.game, sol.model
    path = sol.to_html(tmp_path / "ten.html", seeds=[1, 2])
    _open(browser, path)

    # pick a reachable state with a mixed blue strategy, through the selects
    from adgt.explorer import reachable_states

    state = next(s for s in reachable_states(sol)[1:]
                 if len(sol.strategies(state_labels(game, *s))["blue"]) > 1)
    positions, graph, ammo = state_labels(game, *state)
    for m, node in enumerate(positions):
        Select(browser.find_element("id", f"robot-{m}")).select_by_visible_text(str(node))
    Select(browser.find_element("id", "graph-pick")).select_by_visible_text(str(graph))
    Select(browser.find_element("id", "ammo-pick")).select_by_visible_text(str(ammo))
    labels = (list(positions), graph, ammo)
    assert [(q, mv) for q, mv, _ in _shown_blue(browser)] == _expected_blue(sol, labels)
    assert _shown_red(browser) == [(e["graph"], e["probability"])
                                   for e in sol.strategies(labels)["red"]]
    lo, up = sol.interval(labels)
    assert browser.find_element("id", "value").text.split()[1] == f"{0.5 * (lo + up):.10g}"
    mass = {el.get_attribute("data-edge"): float(el.get_attribute("data-mass"))
            for el in browser.find_elements("css selector", "#graph text.mass")}
    want = {f"{model.nodes[u]}->{model.nodes[v]}": m
            for (u, v), m in sol.edge_robots(labels).items()
            if u != model.goal or v != model.goal}
    assert mass == want

    # a state the page left out says so: the start positions with no ammo left
    browser.find_element("id", "to-start").click()
    Select(browser.find_element("id", "ammo-pick")).select_by_visible_text("0")
    a0, k0, p0 = game.start_state
    assert (0, k0, p0) not in set(reachable_states(sol))
    assert "not embedded" in _status(browser)
    assert browser.find_elements("css selector", "#blue-list li") == []

    # click the most likely next state
    browser.find_element("id", "to-start").click()
    first = browser.find_elements("css selector", "#next-list li")[0]
    key = first.get_attribute("data-key")
    first.click()
    assert browser.find_element("id", "state-status").get_attribute("data-key") == key

    # clicking a node moves the selected robot
    browser.find_element("id", "to-start").click()
    browser.find_element("id", "robot-0").click()
    browser.find_element("css selector", '#graph g.node[data-node="2"]').click()
    assert Select(browser.find_element("id", "robot-0")).first_selected_option.text == "2"

    # step the sampled play of seed 1 forwards and backwards, as adgt simulate --seed 1
    blue, red = equilibrium_policies(sol)
    run = simulate(game, blue, red, seed=1, max_steps=200)
    Select(browser.find_element("id", "play-pick")).select_by_index(0)
    browser.find_element("id", "play-first").click()
    assert run.num_steps >= 3
    for button, t in [("fwd", 1), ("fwd", 2), ("fwd", 3), ("back", 2)]:
        browser.find_element("id", f"play-{button}").click()
        where = browser.find_element("id", "play-where")
        assert where.get_attribute("data-t") == str(t)
        row = run.rows()[t]
        assert f"cost so far {row['cost']:.10g}" in where.text
        status = _status(browser)
        shown = status.split("]")[0].split("[")[1].split(", ")
        assert sorted(shown) == sorted(str(x) for x in row["positions"])
        assert f"graph {row['graph']}, ammo {row['ammo']}" in status
    assert console_errors(browser) == []


def test_typed_page_shows_the_brackets_and_the_belief_along_a_play(browser, tmp_path) -> None:
    from selenium.webdriver.support.ui import Select

    from adgt.bayes.play import simulate_typed

    res = adgt.solve(adgt.load_model(ROOT / "models" / "unknown-ammo.yaml"))
    path = res.to_html(tmp_path / "typed.html", seeds=[0])
    _open(browser, path)
    assert console_errors(browser) == []

    def text(id_: str) -> str:
        return browser.find_element("id", id_).text

    def bracket(b) -> str:  # as the page writes it (JavaScript's toPrecision(12))
        return f"[{b[0]:#.12g}, {b[1]:#.12g}]"

    assert text("bayes-bracket").split(":", 1)[1].strip() == bracket(res.interval())
    assert text("voi").split(":", 1)[1].split("\n")[0].strip() == \
        bracket(res.value_of_information())
    assert text("premium").split(":", 1)[1].split("\n")[0].strip() == \
        bracket(res.worst_type_premium())
    rows = browser.find_elements("css selector", "#types-table tr[data-type]")
    assert [r.get_attribute("data-type") for r in rows] == ["unarmed", "armed"]
    for row, f in zip(rows, res.full_information(), strict=True):
        assert bracket(f["value_interval"]) in row.text

    def bars() -> list[tuple[str, float]]:
        return [(b.get_attribute("data-type"), float(b.get_attribute("data-prob")))
                for b in browser.find_elements("css selector", "#belief-bars .bar")]

    # step the armed type's play: the storm at t = 1 tells blue the type
    run = simulate_typed(res, seed=0, red_type="armed", max_steps=200)
    Select(browser.find_element("id", "type-play-pick")).select_by_visible_text(
        "red armed, seed 0")
    browser.find_element("id", "type-play-first").click()
    seen = []
    for t in range(len(run.graphs)):
        if t:
            browser.find_element("id", "type-play-fwd").click()
        where = browser.find_element("id", "type-play-where")
        assert where.get_attribute("data-t") == str(t)
        assert f"graph {run.graphs[t]}, switches {run.switches[t]}" in where.text
        assert f"cost so far {run.cost[t]:.10g}" in where.text
        assert bars() == list(run.beliefs[t].items())
        robot = run.positions[t][0]
        fill = browser.find_element("css selector", f'#graph g.node[data-node="{robot}"] '
                                    "ellipse").get_attribute("fill")
        assert fill in ("#cfe0ff", "#ffd54f")  # the robot's node (gold: the goal)
        seen.append(bars())
    assert seen[0] == [("unarmed", 0.75), ("armed", 0.25)]
    assert seen[1] == [("unarmed", 0.0), ("armed", 1.0)]
    browser.find_element("id", "type-play-back").click()
    assert browser.find_element("id", "type-play-where").get_attribute("data-t") == \
        str(len(run.graphs) - 2)
    assert console_errors(browser) == []


def test_typed_page_of_an_unclosed_bracket_says_so(browser, tmp_path) -> None:
    from test_explorer import unclosed_typed

    path = unclosed_typed().to_html(tmp_path / "unclosed.html", seeds=[0])
    _open(browser, path)
    assert "NOT CONVERGED" in browser.find_element("id", "meta").text
    assert browser.find_element("id", "bayes-value").text.endswith("not converged")
    head = browser.find_element("css selector", "#types-table tr").text
    assert "moves" in head and "best reply" not in head
    stormy = browser.find_element("css selector", '#types-table tr[data-type="stormy"]').text
    assert "calm\u2192storm" in stormy and "storm\u2192calm" not in stormy
    assert len(browser.find_elements("css selector", "#belief-bars .bar")) == 3
    assert console_errors(browser) == []
