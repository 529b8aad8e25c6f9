"""Notebook display: the HTML that Jupyter shows for a :class:`~adgt.model.Model` or a
:class:`~adgt.result.SolveResult` (their ``_repr_html_``).

A summary table, and a small picture (:func:`adgt.plots.draw_model` /
:func:`adgt.plots.draw_policy`, as an inline PNG) when matplotlib is installed and the model
has at most :data:`MAX_DRAWN_NODES` nodes; text only otherwise.
"""

from __future__ import annotations

import base64
import html
import io
from typing import Any

__all__ = ["model_html", "result_html", "MAX_DRAWN_NODES"]

#: Models with more nodes are shown without a picture (drawing them is slow and unreadable).
MAX_DRAWN_NODES = 40


def _table(rows: list[tuple[str, Any]]) -> str:
    body = "".join(f"<tr><th style='text-align:left'>{html.escape(str(k))}</th>"
                   f"<td style='text-align:left'>{html.escape(str(v))}</td></tr>"
                   for k, v in rows)
    return f"<table>{body}</table>"


def _picture(make) -> str:
    """An inline PNG of the figure ``make()`` returns; empty without matplotlib."""
    import importlib.util

    if importlib.util.find_spec("matplotlib") is None:
        return ""
    fig = make()  # adgt.plots picks Agg unless the user chose a backend
    import matplotlib.pyplot as plt

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=60, bbox_inches="tight")
    plt.close(fig)
    data = base64.b64encode(buf.getvalue()).decode("ascii")
    return f"<img src='data:image/png;base64,{data}' style='max-width:640px'/>"


def _model_rows(model) -> list[tuple[str, Any]]:
    start = [model.nodes[i] for i in model.start_positions]
    rows = [("model", model.name)]
    if model.description.strip():
        rows.append(("description", model.description.strip().splitlines()[0]))
    rows += [("nodes", f"{model.num_nodes} (goal {model.nodes[model.goal]!r})"),
             ("edges", f"{len(model.edges)} (loops included)"),
             ("graphs", ", ".join(map(str, model.graphs))),
             ("robots", f"{model.robots}, starting at {start}"),
             ("red ammo", model.ammo), ("discount", f"{model.discount:.10g}")]
    rows += [("note", n) for n in model.load_notes()]
    return rows


def model_html(model, *, picture: bool = True) -> str:
    """HTML summary of a model (``Model._repr_html_``)."""
    img = ""
    if picture and model.num_nodes <= MAX_DRAWN_NODES:
        from .plots import draw_model

        img = _picture(lambda: draw_model(model))
    return f"<div><b>adgt Model</b>{_table(_model_rows(model))}{img}</div>"


def result_html(sol, *, picture: bool = True) -> str:
    """HTML summary of a solution at its start state (``SolveResult._repr_html_``)."""
    d = sol.to_dict()
    lo, up = d["value_interval"]
    rows = [("model", d["model"]),
            ("value", "not converged" if d["value"] is None else f"{d['value']:.10g}"),
            ("certified bracket", f"[{lo:.12g}, {up:.12g}]"),
            ("bounds", f"J_lower = {d['bounds']['lower']:.10g}, "
                       f"J_upper = {d['bounds']['upper']:.10g}"),
            ("start", f"positions {d['start']['positions']}, graph {d['start']['graph']}, "
                      f"ammo {d['start']['ammo']}")]
    rows += [("blue", f"{e['probability']:.4f}  "
                      + ", ".join(f"{u}->{v}" for u, v in e["moves"]))
             for e in d["policy"]["blue"][:5]]
    rows += [("red", f"{e['probability']:.4f}  next graph {e['graph']}")
             for e in d["policy"]["red"]]
    s = d["solver"]
    rows.append(("solver", f"{s['method']} / {s['backend']}, {s['iterations']} sweeps, "
                           f"{s['states']} states, {s['seconds']:.3f} s"))
    img = ""
    if picture and sol.converged and sol.model.num_nodes <= MAX_DRAWN_NODES:
        from .plots import draw_policy

        img = _picture(lambda: draw_policy(sol))
    return f"<div><b>adgt SolveResult</b>{_table(rows)}{img}</div>"
