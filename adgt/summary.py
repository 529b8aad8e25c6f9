"""Text summaries of results: strict JSON (RFC 8259) and the readable text of the CLI.

The result objects build plain dictionaries (``SolveResult.to_dict``, ``Evaluation.to_dict``,
...); this module turns them into text: :func:`to_json` for machines, :func:`summary_text`
(``adgt solve``) and :func:`evaluation_text` (``adgt evaluate``) for people. It imports
nothing else of adgt, so every layer may use it.

JSON has no infinity and no NaN. ``json.dumps`` would write ``Infinity``/``NaN``, which
``jq``, JavaScript's ``JSON.parse`` and strict parsers reject, so every JSON output goes through
:func:`json_safe`: a non-finite number becomes ``null`` and, inside an object, a sibling key
``"<key>_note"`` says what it was (``"infinite"``, ``"-infinite"`` or ``"not a number"``).
"""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np

__all__ = ["evaluation_text", "json_safe", "summary_text", "to_json"]


def _note(x: float) -> str:
    return "not a number" if math.isnan(x) else ("infinite" if x > 0 else "-infinite")


def json_safe(obj: Any) -> Any:
    """A copy of ``obj`` with numpy scalars as Python numbers and non-finite floats as None.

    Examples
    --------
    >>> json_safe({"exploitability": float("inf"), "values": [1.0, float("nan")]})
    {'exploitability': None, 'exploitability_note': 'infinite', 'values': [1.0, None]}
    """
    if isinstance(obj, dict):
        out: dict = {}
        for key, value in obj.items():
            if isinstance(value, float | np.floating) and not math.isfinite(value):
                out[key] = None
                out[f"{key}_note"] = _note(float(value))
            else:
                out[key] = json_safe(value)
        return out
    if isinstance(obj, list | tuple):
        return [json_safe(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return json_safe(obj.tolist())
    if isinstance(obj, np.bool_):
        return bool(obj)
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, float | np.floating):
        return float(obj) if math.isfinite(obj) else None
    return obj


def to_json(obj: Any, *, indent: int | None = None) -> str:
    """Strict JSON text of ``obj`` (:func:`json_safe` first; never ``Infinity`` or ``NaN``)."""
    return json.dumps(json_safe(obj), indent=indent, allow_nan=False)


def _num(x: float | None) -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "n/a"
    return f"{x:.10g}"


def _rel(lo: float, up: float) -> float:
    return 0.0 if up - lo <= 0 else (up - lo) / max(abs(up), 1e-300)


def _strategy_lines(blue: list[dict], red: list[dict], blue_title: str, red_title: str
                    ) -> list[str]:
    lines = [blue_title]
    lines += [f"  {e['probability']:.6f}  " + ", ".join(f"{u}->{v}" for u, v in e["moves"])
              for e in blue]
    lines.append(red_title)
    lines += [f"  {e['probability']:.6f}  {e['graph']}" for e in red]
    return lines


def summary_text(d: dict, description: str | None = None) -> str:
    """The readable summary of ``adgt solve``, from ``SolveResult.to_dict()``.

    ``description`` is the model's description (its first line is shown).
    """
    lo, up = d["value_interval"]
    lines = [f"model:           {d['model']}"]
    if description:
        lines.append(f"description:     {description.strip().splitlines()[0]}")
    lines += [
        f"start:           positions {d['start']['positions']}, graph "
        f"{d['start']['graph']}, ammo {d['start']['ammo']}",
        f"robots:          {d['robots']}",
        f"discount:        {_num(d['discount'])}",
    ]
    if d["value"] is not None:
        lines.append(f"value:           {_num(d['value'])}")
        lines.append(f"value per robot: {_num(d['value_per_robot'])}")
    else:
        lines.append("value:           NOT CONVERGED (bracket below did not close)")
    lines += [
        f"certified:       [{lo!r}, {up!r}]  (relative width {_rel(lo, up):.2g})",
        f"bounds:          J_lower = {_num(d['bounds']['lower'])}, "
        f"J_upper = {_num(d['bounds']['upper'])}",
    ]
    lines += _strategy_lines(d["policy"]["blue"], d["policy"]["red"], "blue strategy:",
                             "red strategy (next graph):")
    s = d["solver"]
    lines.append(f"solver:          {s['method']} / {s['backend']}, {s['iterations']} sweeps, "
                 f"{s['states']} states, {s['joint_actions']} joint actions, "
                 f"{s['seconds']:.3f} s")
    return "\n".join(lines)


def evaluation_text(d: dict, cost: float, robots: int) -> str:
    """The readable report of ``adgt evaluate``, from ``Evaluation.to_dict()`` with the
    strategies at the start state added as ``blue_strategy`` and ``red_strategy``; ``cost``
    is the expected cost at the start (``Evaluation.value()``, possibly infinite)."""
    s = d["start"]
    lines = [f"model:            {d['model']}",
             f"start:            positions {s['positions']}, graph {s['graph']}, "
             f"ammo {s['ammo']}",
             f"blue:             {d['blue']}",
             f"red:              {d['red']}",
             f"expected cost:    {cost:.10g}",
             f"cost per robot:   {cost / robots:.10g}",
             f"goal probability: {d['goal_probability']:.12g}"]
    lines += _strategy_lines(d["blue_strategy"], d["red_strategy"],
                             "blue strategy at the start state:",
                             "red strategy at the start state (next graph):")
    return "\n".join(lines)
