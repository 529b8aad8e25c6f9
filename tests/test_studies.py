"""Studies: declarative grids, tidy tables, executors (process pool, Dask), resume, figures."""

from __future__ import annotations

import csv
import io
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

import adgt.shapley
from adgt.cli import main
from adgt.errors import ModelError, OptionError
from adgt.studies import (
    COLUMNS,
    FAILED,
    OK,
    Study,
    load_study,
    read_table,
    run_study,
)
from adgt.studies.claims import paper_claims
from adgt.studies.table import ammo_table, cost_by_nodes_table

ROOT = Path(__file__).resolve().parent.parent
MODELS = ROOT / "models"
TOL = 1e-6

SMALL_RANDOM = {  # 6 cases, ~0.2 s each
    "name": "small",
    "generator": {"ammo": 2},
    "seeds": 3,
    "grid": {"num_nodes": [5], "robots": [1, 2]},
    "per_ammo": True,
    "metrics": ["value", "security", "naive"],
}


def _csv_without_seconds(path: Path) -> list[list[str]]:
    with path.open(newline="") as fh:
        rows = list(csv.reader(fh))
    i = rows[0].index("seconds")
    return [r[:i] + r[i + 1:] for r in rows]


def _study(spec: dict, base_dir: Path = MODELS, **kw) -> Study:
    return Study.from_dict(spec, base_dir=base_dir, **kw)


# ---------------------------------------------------------------------- validation
@pytest.mark.parametrize(("spec", "message"), [
    ({"generator": {"num_nodes": 5}}, "name: required"),
    ({"name": "x"}, "models/generator: give exactly one"),
    ({"name": "x", "models": ["two-branches.yaml"], "generator": {}}, "exactly one"),
    ({"name": "x", "models": ["nope.yaml"]}, "models[0]: "),
    ({"name": "x", "models": ["two-branches.yaml"], "grid": {"num_nodes": [4]}},
     "grid.num_nodes: unknown axis (num_nodes needs a generator)"),
    ({"name": "x", "models": ["two-branches.yaml"], "grid": {"ammo": 3}}, "grid.ammo: must be"),
    ({"name": "x", "models": ["two-branches.yaml"], "seeds": 3}, "seeds: only meaningful"),
    ({"name": "x", "generator": {"num_nodes": 5}, "seeds": -1}, "seeds: expected"),
    ({"name": "x", "generator": {"num_nodes": 5, "colour": 1}}, "generator.colour: unknown"),
    ({"name": "x", "generator": {"num_nodes": 5}, "metrics": ["security"]}, "metrics: "),
    ({"name": "x", "generator": {"num_nodes": 5}, "solve": {"method": "vi"}}, "solve.method"),
    ({"name": "x", "generator": {"num_nodes": 5}, "figures": ["pie"]}, "figures[0]: unknown"),
    ({"name": "x", "generator": {"num_nodes": 5}, "frobnicate": 1}, "frobnicate: unknown key"),
    ({"name": "x", "models": ["two-branches.yaml"], "grid": {"ammo": [-1]}},
     "grid (ammo=-1): red.ammo"),
])
def test_invalid_studies_name_the_key(spec, message):
    with pytest.raises(ModelError) as err:
        _study(spec)
    assert message in str(err.value)


@pytest.mark.slow
def test_study_files_in_models_load_and_enumerate():
    paper = load_study("paper")
    assert paper.num_cases == 5 * 3 * 100  # N_max 4..8, M = 1..3, 100 graphs each
    assert paper.per_ammo and set(paper.metrics) == {"value", "security", "naive"}
    assert {c.ammo for c in paper.cases} == {6}
    quick = load_study("paper", quick=True)
    assert quick.num_cases == 5 * 2 * 8 and {c.ammo for c in quick.cases} == {3}
    sweep = load_study(MODELS / "ammo-sweep.study.yaml")
    assert sweep.num_cases == 16
    assert len({c.case_id for c in sweep.cases}) == 16
    with pytest.raises(ModelError, match="known studies: .*paper"):
        load_study("no-such-study")


# ---------------------------------------------------------------------- table contents
def test_table_values_on_the_hand_solved_game(tmp_path):
    study = _study({"name": "tb", "models": ["two-branches.yaml"],
                    "grid": {"robots": [1], "weight_scale": [1, 2]}, "per_ammo": True})
    res = run_study(study, tmp_path, workers=0, progress=False)
    assert res.complete and res.computed == 2
    rows = read_table(tmp_path / "results.csv")
    assert rows == res.rows and len(rows) == 4  # ammo 0 and 1 per case
    a1 = [r for r in rows if r["ammo"] == 1]
    for r, scale in zip(a1, (1, 2), strict=True):
        assert r["status"] == OK and r["converged"]
        assert r["value"] == pytest.approx(7.5 * scale, rel=TOL)
        assert (r["J_lower"], r["J_upper"]) == pytest.approx((6 * scale, 9 * scale), rel=TOL)
        assert r["normalised"] == pytest.approx(0.5, abs=TOL)
        assert r["value_per_robot"] == r["value"]
    a0 = [r for r in rows if r["ammo"] == 0]
    assert a0[0]["value"] == pytest.approx(6.0, rel=TOL)  # no ammo: shortest path on g1
    assert list(json.loads((tmp_path / "results.jsonl").read_text().splitlines()[0])) == \
        list(COLUMNS)


def test_trivial_instances_are_excluded_and_counted(tmp_path):
    (tmp_path / "chain.yaml").write_text(yaml.safe_dump({
        "name": "chain", "goal": 3, "graphs": ["a", "b"],
        "edges": [{"from": 1, "to": 2, "weights": [2, 2]},
                  {"from": 2, "to": 3, "weights": [3, 3]}],
        "wait_cost": 1, "red": {"ammo": 1}, "start": {"positions": [1], "graph": "a"}}))
    (tmp_path / "tb.yaml").write_text((MODELS / "two-branches.yaml").read_text())
    study = _study({"name": "triv", "models": ["chain.yaml", "tb.yaml"],
                    "grid": {"robots": [1, 2]}}, base_dir=tmp_path)
    res = run_study(study, tmp_path / "out", workers=0, progress=False)
    chain = [r for r in res.rows if r["model"] == "chain"]
    assert all(r["trivial"] and r["normalised"] is None for r in chain)
    assert [r["value_per_robot"] for r in chain] == pytest.approx([5.0, 5.0], rel=TOL)
    s = res.summary
    assert s["trivial_cases"] == 2 and s["normalised_value"]["count"] == 2
    assert "2 trivial case(s) excluded" in res.report()


def test_failed_case_is_recorded_and_the_study_goes_on(tmp_path, monkeypatch):
    real = adgt.shapley.solve

    def flaky(model, **kw):
        if model.robots == 2:
            raise RuntimeError("solver exploded\non two lines")
        return real(model, **kw)

    monkeypatch.setattr(adgt.shapley, "solve", flaky)
    study = _study({"name": "f", "models": ["two-branches.yaml"],
                    "grid": {"robots": [1, 2, 3]}})
    res = run_study(study, tmp_path, workers=0, progress=False)
    status = {r["robots"]: (r["status"], r["error"]) for r in res.rows}
    assert status[1][0] == OK and status[3][0] == OK
    assert status[2] == (FAILED, "RuntimeError: solver exploded on two lines")
    assert res.summary["failed_cases"] == 1
    # rerun: nothing recomputed, the failure stays; retry_failed recomputes it only
    again = run_study(study, tmp_path, workers=0, progress=False)
    assert again.computed == 0 and again.reused == 3
    monkeypatch.setattr(adgt.shapley, "solve", real)
    fixed = run_study(study, tmp_path, workers=0, progress=False, retry_failed=True)
    assert fixed.computed == 1 and all(r["status"] == OK for r in fixed.rows)


def test_resume_repairs_a_cut_journal_and_refuses_other_settings(tmp_path):
    spec = {**SMALL_RANDOM, "metrics": ["value"], "seeds": 2, "grid": {"num_nodes": [4],
                                                                       "robots": [1]}}
    first = run_study(_study(spec), tmp_path, workers=0, progress=False)
    assert first.computed == 2
    with (tmp_path / "results.jsonl").open("a") as fh:
        fh.write('{"case_id": "random:amm')  # a kill in the middle of a write
    more = run_study(_study({**spec, "seeds": 3}), tmp_path, workers=0, progress=False)
    assert (more.computed, more.reused) == (1, 2)
    lines = (tmp_path / "results.jsonl").read_text().splitlines()
    assert all(json.loads(ln) for ln in lines) and len(lines) == 3 * 3
    with pytest.raises(OptionError, match="other settings"):
        run_study(_study({**spec, "solve": {"tol": 1e-5}}), tmp_path, workers=0,
                  progress=False)


def test_progress_bar_and_quiet(tmp_path, capsys):
    stream = io.StringIO()
    spec = {**SMALL_RANDOM, "metrics": ["value"], "seeds": 2, "grid": {"num_nodes": [4]}}
    run_study(_study(spec), tmp_path / "a", workers=0, progress_stream=stream)
    text = stream.getvalue()
    assert "0/2 cases" in text and "2/2 cases" in text and "cases/s" in text and "ETA" in text
    path = tmp_path / "q.study.yaml"
    path.write_text(yaml.safe_dump(spec))
    assert main(["study", str(path), "--out", str(tmp_path / "b"), "--workers", "0",
                 "--quiet"]) == 0
    out = capsys.readouterr()
    assert out.out == "" and out.err == ""
    assert len(read_table(tmp_path / "b")) == 2 * 3


# ---------------------------------------------------------------------- executors
@pytest.mark.slow
def test_same_table_in_process_on_a_process_pool_and_on_dask(tmp_path):
    distributed = pytest.importorskip("distributed")
    study = _study(SMALL_RANDOM)
    run_study(study, tmp_path / "inline", workers=0, progress=False)
    pool = run_study(study, tmp_path / "pool", workers=2, progress=False)
    assert pool.computed == 6 and pool.complete
    with distributed.LocalCluster(processes=False, protocol="tcp", host="127.0.0.1",
                                  n_workers=1, threads_per_worker=1,
                                  dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        run_study(study, tmp_path / "dask", executor=client.get_executor(), progress=False)
        run_study(study, tmp_path / "tcp", scheduler=cluster.scheduler_address,
                  progress=False)
    ref = _csv_without_seconds(tmp_path / "inline" / "results.csv")
    assert len(ref) == 1 + 6 * 3
    for name in ("pool", "dask", "tcp"):
        assert _csv_without_seconds(tmp_path / name / "results.csv") == ref, name
    rows = read_table(tmp_path / "pool")
    assert all(r["status"] == OK and r["converged"] for r in rows)


def test_bad_scheduler_and_workers_are_option_errors(tmp_path):
    study = _study({**SMALL_RANDOM, "seeds": 1, "grid": {"num_nodes": [4]}})
    with pytest.raises(OptionError, match="workers"):
        run_study(study, tmp_path / "w", workers=-1, progress=False)


# ---------------------------------------------------------------------- kill and resume
@pytest.mark.slow
def test_kill_and_resume_for_real(tmp_path):
    spec = {**SMALL_RANDOM, "name": "killme", "seeds": 5, "grid": {"num_nodes": [6],
                                                                   "robots": [1, 2]}}
    study_file = tmp_path / "killme.study.yaml"
    study_file.write_text(yaml.safe_dump(spec))
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "adgt.cli", "study", str(study_file), "--out", str(out),
           "--workers", "1", "--quiet"]
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen(cmd, start_new_session=True, env=env, cwd=tmp_path,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    journal = out / "results.jsonl"
    deadline = time.monotonic() + 60
    try:
        while time.monotonic() < deadline:
            done = read_table(journal) if journal.exists() else []
            if len({r["case_id"] for r in done}) >= 3:
                break
            assert proc.poll() is None, proc.stderr.read().decode()
            time.sleep(0.05)
        os.killpg(proc.pid, signal.SIGKILL)  # the CLI and its pool worker
    finally:
        proc.wait(timeout=30)
        proc.stderr.close()
    rows_before: dict[str, list] = {}
    for r in read_table(journal):
        rows_before.setdefault(r["case_id"], []).append(r)
    finished = {cid: rs[0]["seconds"] for cid, rs in rows_before.items() if len(rs) == 3}
    n_before = len(finished)
    assert 3 <= n_before < 10, "the kill came too late to test resuming"

    rerun = subprocess.run(cmd[:-1], env=env, cwd=tmp_path, capture_output=True, text=True,
                           timeout=120)
    assert rerun.returncode == 0, rerun.stderr
    assert f"({10 - n_before} computed now, {n_before} reused" in rerun.stdout
    after = read_table(journal)
    ids = [r["case_id"] for r in after]
    assert len(ids) == 10 * 3 and len(set(ids)) == 10  # every case once, 3 ammo rows each
    for r in after:  # no finished case was recomputed: its timing is the first run's
        if r["case_id"] in finished:
            assert r["seconds"] == finished[r["case_id"]]

    ref = tmp_path / "ref"
    run_study(load_study(study_file), ref, workers=0, progress=False)
    assert _csv_without_seconds(out / "results.csv") == \
        _csv_without_seconds(ref / "results.csv")


@pytest.mark.slow
def test_ctrl_c_keeps_finished_cases_and_rerun_completes(tmp_path):
    spec = {**SMALL_RANDOM, "name": "sigint", "seeds": 6, "grid": {"num_nodes": [6],
                                                                   "robots": [1, 2]}}
    study_file = tmp_path / "sigint.study.yaml"
    study_file.write_text(yaml.safe_dump(spec))
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "adgt.cli", "study", str(study_file), "--out", str(out),
           "--workers", "2", "--quiet"]
    # a test run started in the background (``cmd &``) inherits SIGINT ignored, and so would
    # the CLI: give it the terminal's default disposition, as a user's shell does
    proc = subprocess.Popen(cmd, start_new_session=True, cwd=tmp_path,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    journal = out / "results.jsonl"
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and proc.poll() is None:
        if journal.exists() and len({r["case_id"] for r in read_table(journal)}) >= 2:
            break
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGINT)  # what Ctrl-C in a terminal does
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "adgt: interrupted" in err
    kept = {r["case_id"] for r in read_table(journal)}
    assert len(kept) >= 2
    rerun = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert rerun.returncode == 0, rerun.stderr
    rows = read_table(out)
    assert len(rows) == 12 * 3 and kept <= {r["case_id"] for r in rows}


def test_a_dead_worker_loses_only_unfinished_cases(tmp_path, monkeypatch):
    if sys.platform != "linux":
        pytest.skip("relies on fork() carrying the monkeypatch into the pool")
    real = adgt.shapley.solve

    def die_on_two_robots(model, **kw):
        if model.robots == 2:
            time.sleep(0.5)  # let the other worker finish its one-robot cases first
            os._exit(3)  # the worker process dies, as with the OOM killer
        return real(model, **kw)

    monkeypatch.setattr(adgt.shapley, "solve", die_on_two_robots)
    study = _study({**SMALL_RANDOM, "metrics": ["value"], "seeds": 2})
    res = run_study(study, tmp_path, workers=2, progress=False)
    assert res.lost >= 1 and not res.complete
    assert all(r["status"] == OK for r in res.rows)  # no case blamed for the dead worker
    monkeypatch.setattr(adgt.shapley, "solve", real)
    again = run_study(study, tmp_path, workers=2, progress=False)
    assert again.complete and again.computed == 4 - again.reused
    assert again.reused == len({r["case_id"] for r in res.rows})


# ---------------------------------------------------------------------- the paper's figures
@pytest.fixture(scope="module")
def quick_paper(tmp_path_factory):
    out = tmp_path_factory.mktemp("paper")
    t0 = time.perf_counter()
    rc = main(["study", "paper", "--quick", "--out", str(out), "--quiet"])
    return rc, out, time.perf_counter() - t0


@pytest.mark.slow
def test_quick_paper_study_draws_the_figures(quick_paper):
    rc, out, seconds = quick_paper
    assert rc == 0
    assert seconds < 240  # about 10 s on 2 idle cores; generous for a loaded machine
    for stem in ("cost_by_nodes", "ammo"):
        for ext in ("png", "svg", "csv"):
            assert (out / f"{stem}.{ext}").stat().st_size > 100, (stem, ext)
    assert (out / "cost_by_nodes.png").read_bytes()[:4] == b"\x89PNG"
    assert b"<svg" in (out / "ammo.svg").read_bytes()[:2000]
    rows = read_table(out)
    assert len(rows) == 80 * 4 and all(r["status"] == OK for r in rows)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["cases"] == 80 and summary["value_within_bounds"] == \
        summary["value_within_bounds_of"]


@pytest.mark.slow
def test_quick_paper_claims_that_must_hold(quick_paper):
    _, out, _ = quick_paper
    rows = read_table(out)
    for r in rows:
        # bounds respected, NE never worse than either blue baseline, security below J_upper
        assert r["J_lower"] * (1 - TOL) <= r["value"] <= r["J_upper"] * (1 + TOL)
        assert r["value"] <= r["security_cost"] * (1 + TOL)
        assert r["value"] <= r["naive_cost"] * (1 + TOL)
        assert r["security_cost"] <= r["J_upper"] * (1 + TOL)
    # the value is nondecreasing in ammo for every case
    by_case: dict[str, list] = {}
    for r in rows:
        by_case.setdefault(r["case_id"], []).append((r["ammo"], r["value"]))
    for vals in by_case.values():
        v = [x for _, x in sorted(vals)]
        assert all(b >= a * (1 - TOL) for a, b in zip(v, v[1:], strict=False))
    # the tables behind the figures agree with the table of the study
    table = ammo_table(rows)
    assert [t["ammo"] for t in table if t["robots"] == 1] == [0, 1, 2, 3]
    assert all(t["mean"] == pytest.approx(0, abs=1e-6) for t in table if t["ammo"] == 0)
    boxes = cost_by_nodes_table(rows)
    assert {t["series"] for t in boxes} == {"NE, M = 1", "NE, M = 2", "security strategy",
                                            "naive strategy"}
    with (out / "cost_by_nodes.csv").open() as fh:
        assert len(list(csv.DictReader(fh))) == len(boxes)


def test_figure_tables_on_a_synthetic_table():
    def row(cid, nodes, robots, ammo, value, trivial=False, sec=None):
        return {"case_id": cid, "status": OK, "nodes": nodes, "robots": robots, "ammo": ammo,
                "ammo_max": 1, "trivial": trivial, "normalised": None if trivial else value,
                "security_normalised": sec, "naive_normalised": None}

    rows = [row("a", 5, 1, 0, 0.0), row("a", 5, 1, 1, 0.2, sec=1.0),
            row("b", 5, 1, 0, 0.0), row("b", 5, 1, 1, 0.4, sec=0.5),
            row("c", 5, 1, 0, 0.0), row("c", 5, 1, 1, 0.9, sec=1.0),
            row("d", 5, 1, 0, 0.0), row("d", 5, 1, 1, 0.0, trivial=True),
            {"case_id": "e", "status": FAILED, "ammo": 1, "ammo_max": 1}]
    boxes = {t["series"]: t for t in cost_by_nodes_table(rows)}
    ne = boxes["NE, M = 1"]
    assert (ne["count"], ne["trivial_excluded"]) == (3, 1)
    assert ne["mean"] == pytest.approx(0.5) and ne["median"] == pytest.approx(0.4)
    assert boxes["security strategy"]["mean"] == pytest.approx(2.5 / 3)
    assert "naive strategy" not in boxes
    amm = {t["ammo"]: t for t in ammo_table(rows)}
    assert amm[1]["count"] == 3 and amm[1]["mean"] == pytest.approx(0.5)
    assert amm[0]["count"] == 3 and amm[0]["trivial_excluded"] == 1  # d excluded at ammo 0 too


@pytest.mark.slow
def test_claims_of_the_paper_are_checked_with_numbers(quick_paper):
    _, out, _ = quick_paper
    claims = {c["claim"]: c for c in json.loads((out / "claims.json").read_text())}
    assert "| claim (paper, Sec. V-B) |" in (out / "claims.md").read_text()
    must = [c for name, c in claims.items() if name.startswith((
        "The bounds are respected", "The NE policy has lower costs",
        "The value is nondecreasing in ammo", "The security and naive strategies have"))]
    assert len(must) == 4 and all(c["holds"] is True for c in must), must
    plateau = next(c for name, c in claims.items() if "plateaus" in name)
    assert plateau["holds"] is None and "ammo 3" in plateau["detail"]  # quick stops at 3


def test_claims_detect_a_violation():
    def row(cid, value, ammo=1, robots=1, sec=9.0):
        return {"case_id": cid, "status": OK, "nodes": 5, "robots": robots, "ammo": ammo,
                "ammo_max": 1, "trivial": False, "value": value, "J_lower": 6.0,
                "J_upper": 9.0, "normalised": (value - 6) / 3, "security_cost": sec,
                "security_normalised": (sec - 6) / 3, "naive_cost": None,
                "naive_normalised": None}

    rows = [row("a", 7.0), row("a", 8.0, ammo=0), row("b", 9.5), row("b", 6.5, ammo=0),
            row("c", 7.5), row("c", 6.0, ammo=0)]
    claims = {c["claim"].split(" (")[0]: c for c in paper_claims(rows)}
    bounds = claims["The bounds are respected by the NE value and by the security strategy"]
    assert bounds["holds"] is False and "2/3 non-trivial" in bounds["detail"]
    ammo = claims["The value is nondecreasing in ammo"]
    assert ammo["holds"] is False and "2/3 cases" in ammo["detail"]


def test_figures_of_a_table_without_usable_rows(tmp_path):
    import warnings

    from adgt.studies.figures import draw_figures

    rows = [{"case_id": "x", "status": FAILED, "ammo": 1, "ammo_max": 1, "error": "boom"}]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        paths = draw_figures(rows, ["cost_by_nodes", "ammo"], tmp_path)
    assert {p.name for p in paths} == {f"{s}.{e}" for s in ("cost_by_nodes", "ammo")
                                       for e in ("png", "svg", "csv")} | {"claims.md",
                                                                          "claims.json"}
    claims = json.loads((tmp_path / "claims.json").read_text())
    assert all(c["holds"] is None for c in claims)


# ------------------------------------------------------------ the subpackage adgt.studies
STUDY_TEXT = """\
name: safe
models: [{models}]
grid:
  robots: [1, 2]
"""


@pytest.mark.parametrize(("text", "message"), [
    ("name: a\nmodels: &m [two-branches.yaml]\ngrid: {robots: [1]}\nquick: {models: *m}\n",
     "line 4: aliases (*m) are not allowed"),
    ("name: a\nmodels: [two-branches.yaml]\nname: b\n", "line 3: duplicate key 'name'"),
    ("name: a\nmodels: [two-branches.yaml]\ngrid:\n  robots: [1]\n  robots: [2]\n",
     "line 5: duplicate key 'robots'"),
    ("name: a\n---\nname: b\n", "expected exactly one YAML document, found 2"),
    ("name: [a\n", "yaml: line 2, column 1: "),
])
def test_study_files_use_the_safe_model_loader(tmp_path, text, message):
    """The study loader is the model loader: no aliases, no duplicate keys, one-line errors."""
    path = tmp_path / "bad.study.yaml"
    path.write_text(text)
    (tmp_path / "two-branches.yaml").write_text((MODELS / "two-branches.yaml").read_text())
    with pytest.raises(ModelError) as err:
        load_study(path)
    assert len(err.value.problems) == 1
    assert message in err.value.problems[0]
    assert str(err.value).startswith(f"{path}: ")
    path.write_text(STUDY_TEXT.format(models="two-branches.yaml"))  # the same, valid
    assert load_study(path).num_cases == 2


def test_a_model_with_an_alias_is_refused_inside_a_study(tmp_path):
    (tmp_path / "m.yaml").write_text((MODELS / "two-branches.yaml").read_text()
                                     .replace("name: two-branches", "name: &n two-branches")
                                     + "description: *n\n")
    path = tmp_path / "s.study.yaml"
    path.write_text(STUDY_TEXT.format(models="m.yaml"))
    with pytest.raises(ModelError, match=r"models\[0\]: .*aliases"):
        load_study(path)


def test_study_names_resolve_from_any_folder(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # no ./models here: the checkout's models/ is used
    assert load_study("ammo-sweep").num_cases == 16


def test_cases_are_frozen_picklable_dataclasses():
    import dataclasses
    import pickle

    from adgt.studies import Case

    study = _study({**SMALL_RANDOM, "seeds": 2, "grid": {"num_nodes": [5], "robots": [1, 2]}})
    case = study.cases[3]
    assert isinstance(case, Case) and case.index == 3
    assert case.case_id == "random:ammo=2:num_nodes=5:robots=2:seed=1"
    assert (case.robots, case.seed, case.ammo, case.num_rows) == (2, 1, 2, 3)
    assert study.expected_rows(case) == case.num_rows
    with pytest.raises(dataclasses.FrozenInstanceError):
        case.robots = 3  # type: ignore[misc]
    assert pickle.loads(pickle.dumps(case)) == case
    assert len(set(study.cases)) == study.num_cases  # hashable, and distinct


def test_figures_without_matplotlib_raise_the_error_of_adgt_plots(tmp_path, monkeypatch):
    """One lazy importer for every figure: the AdgtError documented in adgt.studies.figures."""
    import adgt.plots
    from adgt.errors import AdgtError
    from adgt.studies.figures import draw_figures

    monkeypatch.setitem(sys.modules, "matplotlib", None)  # `import matplotlib` fails
    with pytest.raises(AdgtError, match="matplotlib") as from_study:
        draw_figures([], ["ammo"], tmp_path)
    with pytest.raises(AdgtError, match="matplotlib") as from_plots:
        adgt.plots.draw_model(adgt.load_model(MODELS / "two-branches.yaml"))
    assert type(from_study.value) is type(from_plots.value) is AdgtError


def test_the_study_modules_import_only_the_stages_before_them():
    import ast

    order = ["spec", "cases", "table", "claims", "figures", "run"]
    pkg = ROOT / "adgt" / "studies"
    assert sorted(p.stem for p in pkg.glob("*.py")) == sorted([*order, "__init__"])
    for i, name in enumerate(order):
        tree = ast.parse((pkg / f"{name}.py").read_text())
        used = {node.module.split(".")[0] for node in ast.walk(tree)
                if isinstance(node, ast.ImportFrom) and node.level == 1 and node.module}
        assert used <= set(order[:i]), (name, used - set(order[:i]))
