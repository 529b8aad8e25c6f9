"""Running a study: one case at a time, on a process pool or on Dask, journalled and resumable.

:func:`run_case` computes one case: one :func:`adgt.solve` (plus, if asked, the worst-case cost
of blue's security and naive strategies, and the value's gradients) and gives one row of the
table, or one row per ammo level ``0..ammo`` with ``per_ammo: true`` (the layered solver
computes every lower ammo level anyway, and the sub-game with ammo ``a`` *is* the game with
ammo ``a``). A case whose computation raises is a row with ``status = "failed"`` and its
``error``; the study goes on.

:func:`run_study` sends the cases to an executor (a local process pool by default, a Dask
cluster, or this process) and records each finished case at once: its rows are appended to
``results.jsonl`` (the journal), flushed and fsynced, and to ``results.csv``. When the run
ends, ``results.csv`` is rewritten in case order, with ``summary.json`` and the figures;
``study.json`` holds the resolved study (rerunning into the same folder with other solve
settings is refused).

Resuming: rerunning the same study into the same folder reads the journal and computes only the
missing cases; a truncated last line (a kill during a write) is dropped. A failed case is not
retried unless ``retry_failed=True``. A case lost with its worker (a killed process) is not
recorded: rerun.

Determinism: a case is a pure function of its parameters (seeded generator, deterministic
solvers), floats are written with ``repr`` (exact round trip) and the final table is in case
order, so the same study gives the same table bit for bit on a process pool, on Dask or
in-process; only the ``seconds`` column (wall time) differs between runs.
"""

from __future__ import annotations

import concurrent.futures as cf
import io
import json
import math
import os
import sys
import time
import warnings
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

from .._values import is_int as _is_int
from ..errors import ConvergenceWarning, ModelWarning, OptionError
from ..summary import to_json
from .cases import Case, Study, load_study
from .table import (
    FAILED,
    OK,
    SENSITIVITY_TOP,
    TRIVIAL_REL,
    atomic_write,
    complete_row,
    normalise,
    summarize,
    write_csv,
)

__all__ = ["StudyResult", "run_study", "run_case"]


# ====================================================================== one case
def run_case(case: Case) -> list[dict]:
    """Compute one case: its table rows (one, or one per ammo level with ``per_ammo``).

    This is the function the executor runs; it takes and returns plain picklable data.

    Parameters
    ----------
    case : Case
        One of :attr:`Study.cases <adgt.studies.cases.Study.cases>`.

    Returns
    -------
    list of dict
        Rows with every key of :data:`~adgt.studies.table.COLUMNS` (missing values are
        ``None``). A problem of the case itself never raises: it gives a single row with
        ``status = "failed"`` and the exception in ``error``.
    """
    t0 = time.perf_counter()
    base = {"case": case.index, "case_id": case.case_id, "study": case.study,
            "source": case.source, "seed": case.seed, "num_nodes_max": case.num_nodes_max,
            "edge_probability": case.edge_probability, "num_graphs": case.num_graphs,
            "ammo_max": case.ammo, "robots": case.robots, "discount": case.discount,
            "weight_scale": case.weight_scale, "start_graph": case.start_graph}
    try:
        rows = _solve_case(case, base)
    except Exception as exc:  # noqa: BLE001 - a failed case is data, the study goes on
        msg = " ".join(str(exc).split()) or "(no message)"
        rows = [{**base, "ammo": case.ammo, "status": FAILED,
                 "error": f"{type(exc).__name__}: {msg}"[:500]}]
    seconds = time.perf_counter() - t0
    return [complete_row(dict(r, seconds=seconds)) for r in rows]


def _solve_case(case: Case, base: dict) -> list[dict]:
    """Solve the case's model and make its rows (``base`` gets the model's size)."""
    from ..model import Model
    from ..shapley import solve  # looked up at call time: tests replace adgt.shapley.solve

    model = Model.from_dict(case.spec)
    base.update(model=model.name, nodes=model.num_nodes, edges=int(len(model.edges)))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        warnings.simplefilter("ignore", ModelWarning)
        sol = solve(model, **case.solve)
        game = sol.game
        a0, k0, p0 = game.start_state
        levels = range(a0 + 1) if case.per_ammo else [a0]
        costs = {metric: _strategy_costs(game, metric, levels, k0, p0)
                 for metric in case.metrics if metric != "value"}
        grads = _top_gradients(sol) if case.sensitivity and sol.converged else {}
    num_states = int(game.num_ammo * game.num_graphs * game.num_positions)
    rows = []
    for i, a in enumerate(levels):
        row = {**base, "ammo": int(a), "num_states": num_states,
               **_level_columns(sol, (a, k0, p0), model.robots)}
        for metric in ("security", "naive"):
            c = costs[metric][i] if metric in costs else math.nan
            row[f"{metric}_cost"] = c
            row[f"{metric}_normalised"] = normalise(c, row["J_lower"], row["J_upper"])
        if a == a0:
            row.update(grads)
        rows.append(row)
    return rows


def _level_columns(sol: Any, state: tuple[int, int, int], robots: int) -> dict:
    """The value columns of one ammo level at the start: bracket, bounds, normalised value."""
    lo, up = float(sol.v_lower[state]), float(sol.v_upper[state])
    v = 0.5 * (lo + up)
    jl, ju = float(sol.bound_lower[state]), float(sol.bound_upper[state])
    return {"status": OK, "error": "", "value": v, "value_lower": lo, "value_upper": up,
            "value_per_robot": v / robots, "J_lower": jl, "J_upper": ju,
            "trivial": bool(ju - jl <= TRIVIAL_REL * max(1.0, abs(ju))),
            "normalised": normalise(v, jl, ju), "converged": bool(sol.converged),
            "iterations": int(sol.num_iter)}


def _top_gradients(sol: Any) -> dict:
    """The sensitivity columns of a case's full-ammo row."""
    from ..sensitivities import sensitivity

    sens = sensitivity(sol, directional=False)
    top = "; ".join(f"{d['from']}->{d['to']}@{d['graph']}={d['dvalue']:.6g}"
                    for d in sens.top(SENSITIVITY_TOP))
    return {"gradient_unique": sens.unique, "d_discount": sens.d_discount,
            "top_gradients": top}


def _strategy_costs(game, metric: str, levels: Iterable[int], k: int, p: int) -> list[float]:
    """Worst-case expected cost (red's best response) of a blue baseline at each ammo level."""
    from ..best_response import red_best_response
    from ..policy import naive_policy, security_policy

    blue = security_policy(game) if metric == "security" else naive_policy(game)
    br = red_best_response(game, blue)
    return [float(br.value(("index", a, k, p))) for a in levels]


# ====================================================================== progress
class _Progress:
    """A one-line progress bar on a stream: case counter, rate and ETA."""

    def __init__(self, total: int, done: int, *, enabled: bool, label: str,
                 stream: IO[str] | None = None) -> None:
        self.total, self.done, self.start_done = total, done, done
        self.enabled, self.label = enabled and total > done, label
        self.stream = stream or sys.stderr
        self.t0 = time.monotonic()
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self._last = -1.0
        self.failed = 0
        if self.enabled:
            self._draw(force=True)

    def update(self, n: int = 1, failed: bool = False) -> None:
        self.done += n
        self.failed += int(failed)
        if self.enabled:
            self._draw(force=self.done >= self.total)

    def _draw(self, force: bool = False) -> None:
        now = time.monotonic()
        if not force and now - self._last < (0.2 if self.tty else 10.0):
            return
        self._last = now
        elapsed = now - self.t0
        new = self.done - self.start_done
        rate = new / elapsed if elapsed > 0 and new else 0.0
        eta = (self.total - self.done) / rate if rate else math.nan
        frac = self.done / self.total if self.total else 1.0
        bar = "#" * int(24 * frac) + "-" * (24 - int(24 * frac))
        eta_s = "?" if math.isnan(eta) else _hms(eta)
        fail = f", {self.failed} failed" if self.failed else ""
        line = (f"{self.label} [{bar}] {self.done}/{self.total} cases{fail}, "
                f"{rate:.2f} cases/s, elapsed {_hms(elapsed)}, ETA {eta_s}")
        self.stream.write(("\r" + line) if self.tty else line + "\n")
        self.stream.flush()

    def close(self) -> None:
        if self.enabled and self.tty:
            self.stream.write("\n")
            self.stream.flush()


def _hms(s: float) -> str:
    s = int(round(s))
    return f"{s // 3600}:{s // 60 % 60:02d}:{s % 60:02d}"


# ====================================================================== the result
@dataclass
class StudyResult:
    """What :func:`run_study` did.

    Attributes
    ----------
    study : Study
        The study run.
    out_dir : Path
        Its output folder.
    rows : list of dict
        The table (every finished case, in case order), as in ``results.csv``.
    computed, reused, lost : int
        Cases computed by this run, found finished in the folder, and lost with a worker
        (not recorded: rerun to compute them).
    elapsed_s : float
        Wall time of this run.
    summary : dict
        :func:`~adgt.studies.table.summarize` of the table.
    figures : list of Path
        Files drawn (if the study asks for figures).
    """

    study: Study
    out_dir: Path
    rows: list[dict]
    computed: int
    reused: int
    lost: int
    elapsed_s: float
    summary: dict
    figures: list[Path] = field(default_factory=list)

    @property
    def complete(self) -> bool:
        """Whether every case of the study is in the table."""
        return len({r["case_id"] for r in self.rows}) == self.study.num_cases

    def report(self) -> str:
        """A few human-readable lines about the run and the table."""
        s = self.summary
        nv = s["normalised_value"]
        lines = [
            f"study {self.study.name}: {s['cases']}/{self.study.num_cases} cases in "
            f"{self.out_dir} ({self.computed} computed now, {self.reused} reused, "
            f"{s['failed_cases']} failed, {self.lost} lost) in {self.elapsed_s:.1f} s",
            f"rows: {s['rows']}; at full ammo {s['trivial_cases']} trivial case(s) excluded "
            f"from the normalised statistics, {s['unconverged_cases']} unconverged",
        ]
        if nv.get("count"):
            lines.append(f"normalised value at full ammo: mean {nv['mean']:.4f}, median "
                         f"{nv['median']:.4f}, range [{nv['min']:.4f}, {nv['max']:.4f}] over "
                         f"{nv['count']} cases")
        for metric in ("security", "naive"):
            st = s.get(f"{metric}_normalised")
            if st and st.get("count"):
                lines.append(f"{metric} strategy, normalised cost: mean {st['mean']:.4f}, "
                             f"max {st['max']:.4f}")
        for f in self.figures:
            lines.append(f"figure: {f}")
        return "\n".join(lines)


# ====================================================================== the output folder
def _settings(study: Study) -> dict:
    return {"name": study.name, "per_ammo": study.per_ammo, "metrics": list(study.metrics),
            "solve": study.solve}


def _claim_folder(out: Path, study: Study) -> None:
    """Write ``study.json``; refuse a folder that holds a run with other settings."""
    meta = out / "study.json"
    if meta.exists():
        old = json.loads(meta.read_text(encoding="utf-8"))
        if old.get("settings") != _settings(study):
            raise OptionError(f"out: {out} holds a run of study {old.get('settings', {})!r} "
                              "with other settings; use another output folder")
    atomic_write(meta, json.dumps({"settings": _settings(study), "spec": study.spec},
                                  indent=2) + "\n")


def _load_done(out: Path, study: Study, retry_failed: bool) -> dict[str, list[dict]]:
    """Finished cases recorded in the journal (repairing a truncated last line)."""
    journal = out / "results.jsonl"
    if not journal.exists():
        return {}
    by_case: dict[str, list[dict]] = {}
    good_lines = []
    text = journal.read_text(encoding="utf-8")
    for line in text.splitlines():
        try:
            row = json.loads(line)
        except json.JSONDecodeError:
            continue  # a line cut by a kill
        if not isinstance(row, dict) or "case_id" not in row:
            continue
        if retry_failed and row.get("status") == FAILED:
            continue
        good_lines.append(line)
        by_case.setdefault(row["case_id"], []).append(row)
    expected = {c.case_id: study.expected_rows(c) for c in study.cases}
    done = {}
    for cid, rows in by_case.items():
        n = expected.get(cid)
        if n is None:
            continue  # a case of another version of the study: kept in the journal only
        if any(r.get("status") == FAILED for r in rows):
            done[cid] = rows[-1:]
        elif len(rows) == n:
            done[cid] = sorted(rows, key=lambda r: r.get("ammo") or 0)[-n:]
    keep = [ln for ln in good_lines
            if json.loads(ln)["case_id"] in done or json.loads(ln)["case_id"] not in expected]
    new_text = "".join(ln + "\n" for ln in keep)
    if new_text != text:
        atomic_write(journal, new_text)
    return done


def _ordered(study: Study, done: Mapping[str, list[dict]]) -> list[dict]:
    rows: list[dict] = []
    for c in study.cases:
        rows.extend(complete_row(r) for r in done.get(c.case_id, []))
    return rows


def _rewrite_csv(path: Path, rows: Sequence[Mapping]) -> None:
    """``results.csv`` with exactly these rows (drops a partial line of a killed run)."""
    buf = io.StringIO()
    write_csv(rows, buf, header=True)
    atomic_write(path, buf.getvalue())


class _Recorder:
    """Appends each finished case to the journal (flushed and fsynced) and to the CSV."""

    def __init__(self, out: Path, done: dict[str, list[dict]], bar: _Progress) -> None:
        self.done, self.bar = done, bar
        self.computed = 0
        self.journal = (out / "results.jsonl").open("a", encoding="utf-8")
        self.table = (out / "results.csv").open("a", newline="", encoding="utf-8")

    def __call__(self, rows: list[dict]) -> None:
        self.journal.write("".join(to_json(r) + "\n" for r in rows))
        self.journal.flush()
        os.fsync(self.journal.fileno())  # a finished case survives a kill or a power cut
        write_csv(rows, self.table, header=False)
        self.table.flush()
        self.done[rows[0]["case_id"]] = rows
        self.computed += 1
        self.bar.update(failed=rows[0]["status"] == FAILED)

    def close(self) -> None:
        self.journal.close()
        self.table.close()


# ====================================================================== executors
def _make_executor(executor: cf.Executor | None, scheduler: str | None,
                   workers: int | None) -> tuple[cf.Executor | None, Callable[[], None]]:
    """The executor to use and how to release it (``None``: run in this process)."""
    if executor is not None:
        return executor, lambda: None
    if scheduler is not None:
        try:
            from distributed import Client
        except ImportError:
            raise OptionError("scheduler: needs dask.distributed (pip install "
                              "'adgt[dask]')") from None
        try:
            client = Client(scheduler, timeout=30)
        except (OSError, TimeoutError) as exc:
            raise OptionError(f"scheduler: cannot connect to {scheduler!r} ({exc})") from None
        return client.get_executor(), client.close
    if workers is not None and (not _is_int(workers) or workers < 0):
        raise OptionError(f"workers: must be an integer >= 0 (0 = in this process), "
                          f"got {workers!r}")
    if workers == 0:
        return None, lambda: None
    pool = cf.ProcessPoolExecutor(max_workers=workers or os.cpu_count() or 1)
    return pool, lambda: pool.shutdown(wait=True, cancel_futures=True)


def _execute(todo: Sequence[Case], ex: cf.Executor | None,
             record: Callable[[list[dict]], None]) -> int:
    """Run the cases, recording each as it finishes; returns the number lost with a worker."""
    if ex is None:
        for case in todo:
            record(run_case(case))
        return 0
    lost = 0
    futures = {ex.submit(run_case, case): case for case in todo}
    try:
        for fut in cf.as_completed(futures):
            try:
                rows = fut.result()
            except Exception:  # noqa: BLE001 - the worker died, not the case
                lost += 1
                continue
            record(rows)
    except BaseException:  # Ctrl-C: what finished is recorded, the rest is cancelled
        for fut in futures:
            fut.cancel()
        raise
    return lost


# ====================================================================== the study
def run_study(study: Study | str | os.PathLike, out_dir: str | os.PathLike, *,
              executor: cf.Executor | None = None, scheduler: str | None = None,
              workers: int | None = None, progress: bool = True, retry_failed: bool = False,
              figures: bool = True, quick: bool = False,
              progress_stream: IO[str] | None = None) -> StudyResult:
    """Run (or resume) a study; write its table, summary and figures to ``out_dir``.

    Parameters
    ----------
    study : Study, or a path / name of a study file
        What to run (a name resolves with :func:`~adgt.studies.spec.find_study`).
    out_dir : path
        Output folder, created if needed. Finished cases already recorded there are reused.
    executor : concurrent.futures.Executor, optional
        Where cases run, e.g. ``dask.distributed.Client(...).get_executor()``; not shut down.
    scheduler : str, optional
        Address of a Dask scheduler (``tcp://host:8786``); the cases run on its cluster.
    workers : int, optional
        Size of the default process pool (default: the number of CPUs); ``0`` runs every case
        in this process.
    progress : bool
        Show a progress bar (case counter, rate, ETA) on ``progress_stream`` (stderr).
    retry_failed : bool
        Recompute cases recorded as failed.
    figures : bool
        Draw the study's figures (needs matplotlib) at the end.
    quick : bool
        With a path or name: load the study with its ``quick`` overrides.

    Returns
    -------
    StudyResult
        The table and counts. Interrupting (Ctrl-C) raises ``KeyboardInterrupt`` after every
        finished case has been written.

    Raises
    ------
    OptionError
        For bad executor options, or an output folder holding a run with other settings.
    """
    if not isinstance(study, Study):
        study = load_study(study, quick=quick)
    t0 = time.perf_counter()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    _claim_folder(out, study)
    done = _load_done(out, study, retry_failed)
    reused = len(done)
    todo = [c for c in study.cases if c.case_id not in done]
    _rewrite_csv(out / "results.csv", _ordered(study, done))
    bar = _Progress(study.num_cases, reused, enabled=progress, label=f"study {study.name}",
                    stream=progress_stream)
    record = _Recorder(out, done, bar)
    lost = 0
    try:
        if todo:
            ex, release = _make_executor(executor, scheduler, workers)
            try:
                lost = _execute(todo, ex, record)
            finally:
                bar.close()
                release()
    finally:
        record.close()
    rows = _ordered(study, done)
    _rewrite_csv(out / "results.csv", rows)
    result = StudyResult(study=study, out_dir=out, rows=rows, computed=record.computed,
                         reused=reused, lost=lost, elapsed_s=time.perf_counter() - t0,
                         summary=summarize(rows, study))
    if figures and study.figures and rows:
        from .figures import draw_figures

        result.figures = draw_figures(rows, study.figures, out)
    summary = dict(result.summary, computed=result.computed, reused=reused, lost=lost,
                   elapsed_s=round(result.elapsed_s, 3),
                   figures=[str(f.name) for f in result.figures])
    atomic_write(out / "summary.json", json.dumps(summary, indent=2) + "\n")
    return result
