"""The paper's statistical figures, drawn from a study table.

* ``cost_by_nodes`` (paper, Fig. statsCostByNodes): box plots of the normalised value per robot
  (lower bound 0, upper bound 1) against the number of nodes N, one box per number of robots M
  plus blue's security and naive strategies; ``+`` marks the mean, the line the median, the box
  the middle 50 %, whiskers the furthest non-outliers (1.5 IQR), circles the outliers, and
  outliers beyond the axis are annotated with their value. Rows at the case's full ammo.
  The strategy boxes use the rows with the fewest robots (their cost per robot does not depend
  on M: every robot follows the same single-robot rule).
* ``ammo`` (paper, Fig. statsAmmo): mean normalised value against red's ammo, one line per M,
  with a band of one standard error. It needs ``per_ammo: true`` (or ammo as a grid axis).

The statistics behind each figure are :func:`~adgt.studies.table.cost_by_nodes_table` and
:func:`~adgt.studies.table.ammo_table`; :func:`draw_figures` also writes the paper's claims
checked on the same table (:mod:`adgt.studies.claims`: ``claims.md`` and ``claims.json``).

Trivial instances (:math:`\\underline J = \\bar J` at the case's full ammo) are left out of both,
as in the paper, and counted in the tables. Each figure is written as PNG and SVG next to the
CSV table it is drawn from (``<name>.png``, ``<name>.svg``, ``<name>.csv``).
matplotlib is imported when a figure is drawn, by the same helper as :mod:`adgt.plots` (the Agg
backend unless another one was chosen); without it, drawing raises
:class:`~adgt.errors.AdgtError` ("plots need matplotlib").
"""

from __future__ import annotations

import csv
import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from ..errors import OptionError
from .claims import paper_claims, write_claims
from .table import ammo_table, box_series, cost_by_nodes_table, full_ammo_rows

__all__ = ["draw_figures", "plot_cost_by_nodes", "plot_ammo", "FIGURE_FORMATS"]

#: File formats every figure is saved in.
FIGURE_FORMATS = ("png", "svg")


def _pyplot():
    """matplotlib.pyplot, imported by :mod:`adgt.plots`' helper (one error for a missing one)."""
    from ..plots import _plt

    return _plt()


def _write_table(table: Sequence[Mapping], path: Path) -> None:
    keys: list[str] = []
    for row in table:
        keys.extend(k for k in row if k not in keys)
    with path.open("w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(keys)
        for row in table:
            w.writerow(["" if row.get(k) is None else
                        (repr(row[k]) if isinstance(row.get(k), float) else row[k])
                        for k in keys])


def _save(fig, stem: Path) -> list[Path]:
    paths = []
    for fmt in FIGURE_FORMATS:
        p = stem.with_suffix(f".{fmt}")
        fig.savefig(p, dpi=150, bbox_inches="tight", metadata={"Date": None}
                    if fmt == "svg" else None)
        paths.append(p)
    return paths


def _draw_boxes(ax, rows: Sequence[Mapping], shown: Sequence[int],
                ylim: tuple[float, float], colors: Sequence) -> list[tuple]:
    """One group of boxes per series at each N; returns the legend's (handle, label)."""
    series = box_series(rows)
    ok = full_ammo_rows(rows)
    width = 0.8 / max(1, len(series))
    handles = []
    for j, (label, col, m) in enumerate(series):
        data, pos = [], []
        for i, n in enumerate(shown):
            vals = [r[col] for r in ok if r["nodes"] == n and r["robots"] == m
                    and not r.get("trivial") and r.get(col) is not None]
            if vals:
                data.append(vals)
                pos.append(i + (j - (len(series) - 1) / 2) * width)
        if not data:
            continue
        color = colors[j % len(colors)]
        bp = ax.boxplot(data, positions=pos, widths=width * 0.85, showmeans=True,
                        patch_artist=True, manage_ticks=False,
                        meanprops={"marker": "+", "markeredgecolor": "black", "markersize": 8},
                        medianprops={"color": "black"},
                        flierprops={"marker": "o", "markersize": 3, "markerfacecolor": "none",
                                    "markeredgecolor": color},
                        boxprops={"facecolor": color, "alpha": 0.55})
        handles.append((bp["boxes"][0], label))
        for p, vals in zip(pos, data, strict=True):
            _mark_outliers_above(ax, p, vals, ylim[1], color)
    return handles


def _mark_outliers_above(ax, p: float, vals: Sequence[float], top: float, color) -> None:
    """Annotate the (at most three largest) values above the axis at its top edge."""
    high = [v for v in vals if v > top]
    for h, v in enumerate(sorted(high, reverse=True)[:3]):
        ax.annotate(f"{v:.2f}", (p, top), xytext=(5, -6 - 8 * h),
                    textcoords="offset points", ha="left", fontsize=6,
                    bbox={"boxstyle": "square,pad=0.1", "fc": "white", "ec": "none",
                          "alpha": 0.8})
    if high:
        ax.plot([p], [top], marker="^", color=color, markersize=5, clip_on=False)


def plot_cost_by_nodes(rows: Sequence[Mapping], stem: str | os.PathLike, *,
                       nodes: Sequence[int] | None = None,
                       ylim: tuple[float, float] = (-0.05, 1.5)) -> list[Path]:
    """Draw the statsCostByNodes figure and write the table behind it.

    Parameters
    ----------
    rows : sequence of mapping
        A study table.
    stem : path
        Output path without suffix: writes ``stem.png``, ``stem.svg`` and ``stem.csv``.
    nodes : sequence of int, optional
        Node counts to show (see :func:`~adgt.studies.table.cost_by_nodes_table`).
    ylim : (float, float)
        Axis range; outliers above it are drawn at the edge and annotated with their value.

    Returns
    -------
    list of Path
        The files written.

    Raises
    ------
    AdgtError
        If matplotlib is not installed.
    """
    plt = _pyplot()
    stem = Path(stem)
    table = cost_by_nodes_table(rows, nodes=nodes)
    _write_table(table, stem.with_suffix(".csv"))
    series = box_series(rows)
    shown = sorted({t["nodes"] for t in table})
    fig, ax = plt.subplots(figsize=(7.5, 4.2))
    handles = _draw_boxes(ax, rows, shown, ylim, plt.get_cmap("tab10").colors)
    ax.axhline(0.0, color="grey", lw=0.8, ls="--")
    ax.axhline(1.0, color="grey", lw=0.8, ls="--")
    ax.set_xticks(range(len(shown)), [str(n) for n in shown])
    ax.set_xlim(-0.6, len(shown) - 0.4)
    ax.set_ylim(*ylim)
    ax.set_xlabel("number of nodes N")
    ax.set_ylabel("normalised value per robot\n(0 = lower bound, 1 = upper bound)")
    counts = ", ".join(f"N={t['nodes']}: {t['count']}" for t in table
                       if t["series"] == (series[0][0] if series else None))
    ax.set_title(f"Normalised cost by number of nodes (graphs per N: {counts})", fontsize=9)
    if handles:
        ax.legend([h for h, _ in handles], [lab for _, lab in handles], fontsize=7,
                  loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=len(handles),
                  frameon=False)
    paths = _save(fig, stem)
    plt.close(fig)
    return [*paths, stem.with_suffix(".csv")]


def plot_ammo(rows: Sequence[Mapping], stem: str | os.PathLike) -> list[Path]:
    """Draw the statsAmmo figure (mean normalised value against ammo) and its table.

    Writes ``stem.png``, ``stem.svg`` and ``stem.csv``; returns the paths.

    Raises
    ------
    AdgtError
        If matplotlib is not installed.
    """
    plt = _pyplot()
    stem = Path(stem)
    table = ammo_table(rows)
    _write_table(table, stem.with_suffix(".csv"))
    fig, ax = plt.subplots(figsize=(6, 3.8))
    for m in sorted({t["robots"] for t in table}):
        pts = [t for t in table if t["robots"] == m and t["mean"] is not None]
        if not pts:
            continue
        a = np.array([t["ammo"] for t in pts])
        mu = np.array([t["mean"] for t in pts])
        se = np.array([t["sem"] if t["sem"] is not None else 0.0 for t in pts])
        (line,) = ax.plot(a, mu, marker="o", label=f"M = {m} (n = {pts[-1]['count']})")
        ax.fill_between(a, mu - se, mu + se, color=line.get_color(), alpha=0.2, lw=0)
    ax.axhline(0.0, color="grey", lw=0.8, ls="--")
    ax.axhline(1.0, color="grey", lw=0.8, ls="--")
    ax.set_ylim(-0.05, 1.05)
    ax.set_xlabel("red's ammo")
    ax.set_ylabel("mean normalised value\n(0 = lower bound, 1 = upper bound)")
    ax.set_title("Mean normalised value against ammo (band: one standard error)", fontsize=9)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=8, loc="lower right")
    if table:
        ax.set_xticks(sorted({t["ammo"] for t in table}))
    paths = _save(fig, stem)
    plt.close(fig)
    return [*paths, stem.with_suffix(".csv")]


def draw_figures(rows: Sequence[Mapping], figures: Sequence[str | Mapping],
                 out_dir: str | os.PathLike) -> list[Path]:
    """Draw the named figures of a study table into ``out_dir``, then the paper's claims.

    Parameters
    ----------
    rows : sequence of mapping
        The table.
    figures : sequence
        Names among ``cost_by_nodes`` and ``ammo``, or one-key mappings ``{name: options}``
        whose options are passed on (``nodes``/``ylim`` for ``cost_by_nodes``).
    out_dir : path
        Output folder.

    Returns
    -------
    list of Path
        Every file written (with ``claims.md`` and ``claims.json`` if a figure was drawn).

    Raises
    ------
    OptionError
        For an unknown figure name.
    AdgtError
        If matplotlib is not installed.
    """
    out = Path(out_dir)
    paths: list[Path] = []
    for fig in figures:
        name, opts = (fig, {}) if isinstance(fig, str) else next(iter(fig.items()))
        if name == "cost_by_nodes":
            opts = dict(opts or {})
            if "ylim" in opts:
                opts["ylim"] = tuple(opts["ylim"])
            paths += plot_cost_by_nodes(rows, out / "cost_by_nodes", **opts)
        elif name == "ammo":
            paths += plot_ammo(rows, out / "ammo")
        else:
            raise OptionError(f"figures: unknown figure {name!r}; choose cost_by_nodes or ammo")
    if paths:
        nodes = next((dict(f[n] or {}).get("nodes") for f in figures if isinstance(f, Mapping)
                      for n in f if n == "cost_by_nodes"), None)
        paths += write_claims(paper_claims(rows, nodes=nodes), out)
    return paths
