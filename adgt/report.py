"""Machine-readable reports: strict JSON (RFC 8259) for the CLI and the exports.

JSON has no infinity and no NaN. ``json.dumps`` would write ``Infinity``/``NaN``, which
``jq``, JavaScript's ``JSON.parse`` and strict parsers reject, so every report goes through
:func:`json_safe`: a non-finite number becomes ``null`` and, inside an object, a sibling key
``"<key>_note"`` says what it was (``"infinite"``, ``"-infinite"`` or ``"not a number"``).
"""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np

__all__ = ["json_safe", "to_json"]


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
