"""The tidy table of a study, how it is stored, and the statistics drawn from it.

One row per (case, ammo level) with the columns :data:`COLUMNS`. Floats are written with
``repr`` (an exact round trip), so the same rows give the same file bit for bit. A study's
output folder holds the table twice: ``results.jsonl`` (the journal: one JSON object per row,
appended as each case finishes) and ``results.csv``; :func:`read_table` reads either back,
typed.

Normalised value (paper, Sec. V-B): :math:`(V - \\underline J)/(\\bar J - \\underline J)` at the
start state, equal to the value *per robot* :math:`V/M` normalised by the per-robot bounds;
``trivial`` rows (:math:`\\bar J - \\underline J \\le 10^{-6} \\bar J`, :data:`TRIVIAL_REL`) get no
normalised value and are counted, not averaged, by :func:`summarize`, :func:`cost_by_nodes_table`
(Fig. statsCostByNodes) and :func:`ammo_table` (Fig. statsAmmo).
"""

from __future__ import annotations

import csv
import math
import os
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:  # pragma: no cover
    from .cases import Study

__all__ = [
    "COLUMNS",
    "OK",
    "FAILED",
    "TRIVIAL_REL",
    "SENSITIVITY_TOP",
    "normalise",
    "complete_row",
    "write_csv",
    "read_table",
    "atomic_write",
    "summarize",
    "full_ammo_rows",
    "trivial_cases",
    "box_series",
    "cost_by_nodes_table",
    "ammo_table",
]

OK = "ok"
FAILED = "failed"
#: Bounds closer than this (relative to J_upper) make an instance trivial.
TRIVIAL_REL = 1e-6
#: Number of (edge, graph) gradients in ``top_gradients`` (with ``sensitivity: true``).
SENSITIVITY_TOP = 3

#: Columns of the study table, in order.
COLUMNS = (
    "case", "case_id", "study", "source", "model", "num_nodes_max", "edge_probability",
    "num_graphs", "seed", "ammo_max", "ammo", "robots", "discount", "weight_scale",
    "start_graph", "nodes", "edges", "num_states", "status", "error", "value", "value_lower",
    "value_upper", "value_per_robot", "J_lower", "J_upper", "trivial", "normalised",
    "security_cost", "security_normalised", "naive_cost", "naive_normalised", "converged",
    "iterations", "seconds", "gradient_unique", "d_discount", "top_gradients",
)
_INT_COLUMNS = {"case", "num_nodes_max", "num_graphs", "seed", "ammo_max", "ammo", "robots",
                "nodes", "edges", "num_states", "iterations"}
_BOOL_COLUMNS = {"trivial", "converged", "gradient_unique"}
_STR_COLUMNS = {"case_id", "study", "source", "model", "start_graph", "status", "error",
                "top_gradients"}
_SECURITY, _NAIVE = "security", "naive"


# ---------------------------------------------------------------------- rows
def normalise(x: float, lo: float, up: float) -> float:
    """``(x - lo) / (up - lo)``, or NaN for a trivial instance or a non-finite ``x``."""
    if not math.isfinite(x) or up - lo <= TRIVIAL_REL * max(1.0, abs(up)):
        return math.nan
    return (x - lo) / (up - lo)


def complete_row(row: Mapping) -> dict:
    """The row with every column of :data:`COLUMNS`, in order; NaN and missing are ``None``."""
    out = {}
    for c in COLUMNS:
        v = row.get(c)
        if isinstance(v, np.generic):
            v = v.item()
        if isinstance(v, float) and math.isnan(v):
            v = None
        out[c] = v
    return out


# ---------------------------------------------------------------------- storage
def _csv_cell(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return repr(v)
    return str(v)


def _parse_cell(col: str, text: str) -> Any:
    if text == "":
        return "" if col in ("error",) else None
    if col in _STR_COLUMNS:
        return text
    if col in _BOOL_COLUMNS:
        return text == "true"
    if col in _INT_COLUMNS:
        return int(text)
    return float(text)


def write_csv(rows: Iterable[Mapping], fh: IO[str], header: bool) -> None:
    """Write rows as CSV lines (floats with ``repr``, booleans ``true``/``false``)."""
    w = csv.writer(fh, lineterminator="\n")
    if header:
        w.writerow(COLUMNS)
    for r in rows:
        w.writerow([_csv_cell(r.get(c)) for c in COLUMNS])


def read_table(path: str | os.PathLike) -> list[dict]:
    """Read a study table: ``results.csv`` (typed back) or ``results.jsonl``.

    Parameters
    ----------
    path : path
        A ``.csv`` or ``.jsonl`` file, or a study output folder (reads its ``results.csv``).

    Returns
    -------
    list of dict
        One dict per row, keyed by :data:`COLUMNS`; empty cells are ``None`` (``""`` for
        ``error``). A truncated last line of a journal (a kill while writing) is skipped.
    """
    import json

    p = Path(path)
    if p.is_dir():
        p = p / "results.csv"
    if p.suffix == ".jsonl":
        rows = []
        for line in p.read_text(encoding="utf-8").splitlines():
            try:
                rows.append(json.loads(line))
            except json.JSONDecodeError:
                continue
        return rows
    with p.open(newline="", encoding="utf-8") as fh:
        reader = csv.DictReader(fh)
        return [{c: _parse_cell(c, r.get(c) or "") for c in COLUMNS} for r in reader
                if r.get("case_id")]


def atomic_write(path: Path, text: str) -> None:
    """Replace ``path`` by ``text`` at once (a kill leaves the old file or the new one)."""
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, path)


# ---------------------------------------------------------------------- summary
def _stats(xs: Sequence[float | None]) -> dict:
    a = np.asarray([x for x in xs if x is not None], dtype=float)
    if a.size == 0:
        return {"count": 0}
    return {"count": int(a.size), "mean": float(a.mean()), "median": float(np.median(a)),
            "min": float(a.min()), "max": float(a.max())}


def summarize(rows: Sequence[Mapping], study: Study | None = None) -> dict:
    """Counts and normalised-value statistics of a study table.

    Parameters
    ----------
    rows : sequence of mapping
        The table.
    study : Study, optional
        Adds the study's name and its number of cases.

    Statistics are over each case's row at its full ammo (``ammo == ammo_max``); trivial
    cases (``J_lower == J_upper``) are excluded from them and counted (``trivial_cases``).

    Returns
    -------
    dict
        JSON-ready: counts (``cases``, ``failed_cases``, ``trivial_cases``, ...) and
        ``count/mean/median/min/max`` of the normalised value and strategy costs.
    """
    ok = [r for r in rows if r.get("status") == OK]
    failed = [r for r in rows if r.get("status") == FAILED]
    full = [r for r in ok if r.get("ammo") == r.get("ammo_max")]
    nontrivial = [r for r in full if not r.get("trivial")]
    out: dict[str, Any] = {
        "rows": len(rows),
        "cases": len({r["case_id"] for r in rows}),
        "failed_cases": len({r["case_id"] for r in failed}),
        "ok_cases": len(full),
        "trivial_cases": len(full) - len(nontrivial),
        "unconverged_cases": sum(1 for r in full if not r.get("converged")),
        "normalised_value": _stats([r.get("normalised") for r in nontrivial]),
    }
    if study is not None:
        out["study"] = study.name
        out["expected_cases"] = study.num_cases
    for metric in (_SECURITY, _NAIVE):
        vals = [r.get(f"{metric}_normalised") for r in nontrivial]
        if any(v is not None for v in vals):
            out[f"{metric}_normalised"] = _stats(vals)
    checks = [r for r in nontrivial if r.get("normalised") is not None]
    if checks:
        out["value_within_bounds"] = sum(
            1 for r in checks if r["J_lower"] - 1e-6 * abs(r["J_lower"]) <= r["value"]
            <= r["J_upper"] * (1 + 1e-6))
        out["value_within_bounds_of"] = len(checks)
    if failed:
        out["errors"] = sorted({r["error"] for r in failed})[:10]
    return out


# ---------------------------------------------------------------------- the figures' tables
def trivial_cases(rows: Sequence[Mapping]) -> dict[str, bool]:
    """Triviality of each case at its full ammo (the paper's exclusion rule)."""
    out: dict[str, bool] = {}
    for r in rows:
        if r.get("status") == OK and r.get("ammo") == r.get("ammo_max"):
            out[r["case_id"]] = bool(r.get("trivial"))
    return out


def full_ammo_rows(rows: Sequence[Mapping]) -> list[Mapping]:
    """The successful rows at their case's full ammo (one per case)."""
    return [r for r in rows if r.get("status") == OK and r.get("ammo") == r.get("ammo_max")]


def _box_stats(values: Sequence[float]) -> dict[str, Any]:
    a = np.sort(np.asarray(values, dtype=float))
    if a.size == 0:
        return {"count": 0}
    q1, med, q3 = (float(x) for x in np.percentile(a, [25, 50, 75]))
    iqr = q3 - q1
    inside = a[(a >= q1 - 1.5 * iqr) & (a <= q3 + 1.5 * iqr)]
    return {"count": int(a.size), "mean": float(a.mean()), "median": med, "q1": q1, "q3": q3,
            "whisker_low": float(inside.min()), "whisker_high": float(inside.max()),
            "min": float(a[0]), "max": float(a[-1]),
            "outliers": int(a.size - inside.size)}


def box_series(rows: Sequence[Mapping]) -> list[tuple[str, str, int | None]]:
    """(label, column, robots) of each box group: NE per M, then the two strategies.

    The strategy boxes use the rows with the fewest robots (their cost per robot does not
    depend on M: every robot follows the same single-robot rule).
    """
    ok = full_ammo_rows(rows)
    robots = sorted({int(r["robots"]) for r in ok})
    out: list[tuple[str, str, int | None]] = [(f"NE, M = {m}", "normalised", m) for m in robots]
    m0 = robots[0] if robots else None
    for metric in (_SECURITY, _NAIVE):
        if any(r.get(f"{metric}_normalised") is not None for r in ok):
            out.append((f"{metric} strategy", f"{metric}_normalised", m0))
    return out


def cost_by_nodes_table(rows: Sequence[Mapping], *,
                        nodes: Sequence[int] | None = None) -> list[dict]:
    """The statistics behind Fig. statsCostByNodes: one row per (nodes, series).

    Parameters
    ----------
    rows : sequence of mapping
        A study table (:func:`read_table`).
    nodes : sequence of int, optional
        Node counts N to show; default every N with at least 3 non-trivial single-M graphs.

    Returns
    -------
    list of dict
        Keys ``nodes, series, robots, count, trivial_excluded, mean, median, q1, q3,
        whisker_low, whisker_high, min, max, outliers``.
    """
    ok = full_ammo_rows(rows)
    series = box_series(rows)
    if nodes is None:
        m0 = series[0][2] if series else None
        counts: dict[int, int] = {}
        for r in ok:
            if r["robots"] == m0 and not r.get("trivial"):
                counts[int(r["nodes"])] = counts.get(int(r["nodes"]), 0) + 1
        nodes = sorted(n for n, c in counts.items() if c >= 3) or sorted(counts)
    table = []
    for n in nodes:
        for label, col, m in series:
            sel = [r for r in ok if r["nodes"] == n and r["robots"] == m]
            vals = [r[col] for r in sel if not r.get("trivial") and r.get(col) is not None]
            table.append({"nodes": int(n), "series": label, "robots": m,
                          "trivial_excluded": sum(1 for r in sel if r.get("trivial")),
                          **_box_stats(vals)})
    return table


def ammo_table(rows: Sequence[Mapping]) -> list[dict]:
    """The statistics behind Fig. statsAmmo: one row per (robots, ammo).

    Cases trivial at their full ammo are excluded at every ammo level, so each curve averages
    the same graphs. Keys ``robots, ammo, count, trivial_excluded, mean, sem, median``.
    """
    trivial = trivial_cases(rows)
    ok = [r for r in rows if r.get("status") == OK and r["case_id"] in trivial]
    table = []
    for m in sorted({int(r["robots"]) for r in ok}):
        for a in sorted({int(r["ammo"]) for r in ok if r["robots"] == m}):
            sel = [r for r in ok if r["robots"] == m and r["ammo"] == a]
            vals = np.asarray([r["normalised"] for r in sel if not trivial[r["case_id"]]
                               and r.get("normalised") is not None], dtype=float)
            n = int(vals.size)
            table.append({
                "robots": m, "ammo": a, "count": n,
                "trivial_excluded": sum(1 for r in sel if trivial[r["case_id"]]),
                "mean": float(vals.mean()) if n else None,
                "sem": float(vals.std(ddof=1) / math.sqrt(n)) if n > 1 else None,
                "median": float(np.median(vals)) if n else None,
            })
    return table
