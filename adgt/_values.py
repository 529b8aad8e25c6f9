"""Predicates and message formatting for the values of YAML specifications.

Shared by the model schema (:mod:`adgt.model`) and the study files (:mod:`adgt.studies`), so
that both say "must be an integer" about the same values and quote them the same way. YAML
gives Python values: ``bool`` is a subclass of ``int`` and must not pass for a count, huge
integers overflow a float, and a number written without a dot in the exponent is text.
"""

from __future__ import annotations

import difflib
import math
import numbers
from collections.abc import Mapping, Sequence
from typing import Any

__all__ = ["is_int", "is_real", "is_label", "finite", "num_hint", "fmt", "key_name",
           "unknown_keys"]


def is_int(x: Any) -> bool:
    """An integer that is not a ``bool`` (YAML ``true`` is not a count)."""
    return isinstance(x, numbers.Integral) and not isinstance(x, bool)


def is_real(x: Any) -> bool:
    """A real number that is not a ``bool``."""
    return isinstance(x, numbers.Real) and not isinstance(x, bool)


def is_label(x: Any) -> bool:
    """A node or graph label: a string or an integer."""
    return isinstance(x, str) or is_int(x)


def finite(x: Any) -> bool:
    """A real number that is finite as a float (huge YAML integers overflow: not finite)."""
    try:
        return is_real(x) and math.isfinite(x)
    except OverflowError:
        return False


def num_hint(x: Any) -> str:
    """Explain a number that YAML read as text (YAML 1.1 needs a dot in ``1.0e6``)."""
    if isinstance(x, str):
        try:
            float(x)
        except ValueError:
            return ""
        return " (YAML read this as text: write numbers with a dot and a signed exponent, " \
               "e.g. 1.0e+6)"
    return ""


def fmt(x: Any) -> str:
    """A value quoted in a message: its ``repr``, cut to 40 characters."""
    try:
        s = repr(x)
    except RecursionError:  # a hostile, deeply nested Python value (YAML caps the depth)
        return f"a deeply nested {type(x).__name__}"
    return s if len(s) <= 40 else s[:37] + "..."


def key_name(key: Any) -> str:
    """A mapping key as part of a field name: plain when it is a simple name, else quoted."""
    if isinstance(key, str) and key.isidentifier() or is_int(key):
        return str(key)
    return fmt(key)


def unknown_keys(where: str, got: Mapping, allowed: Sequence[str], problems: list[str]) -> None:
    """Append one problem per key of ``got`` not in ``allowed``, with a "did you mean"."""
    for key in got:
        if key not in allowed:
            close = difflib.get_close_matches(str(key), allowed, n=1)
            hint = f" (did you mean '{close[0]}'?)" if close else ""
            place = f"{where}.{key_name(key)}" if where else key_name(key)
            problems.append(f"{place}: unknown key{hint}; allowed keys: {', '.join(allowed)}")
