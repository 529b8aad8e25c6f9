"""Per-state results as a tidy table: one row per game state :math:`s = (p, k, \\alpha)`.

:func:`state_table` returns the columns as plain lists (no dependency);
:meth:`SolveResult.to_frame <adgt.result.SolveResult.to_frame>` wraps them in a
``pandas.DataFrame`` (the optional extra ``pandas``) and :func:`write_states` writes them as
CSV (standard library) or Parquet (pandas and pyarrow), as ``adgt solve --states FILE`` does.
The columns are documented in ``docs/library.md`` (:data:`COLUMNS` lists them in order).
"""

from __future__ import annotations

import csv
import json
import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from .errors import OptionError
from .result import SolveResult
from .state_space import STRATEGY_CUTOFF

__all__ = ["COLUMNS", "state_table", "to_frame", "write_states", "STATE_FORMATS"]

#: The columns of :func:`state_table`, in order.
COLUMNS = ("ammo", "graph", "positions", "start", "terminal", "reach_probability", "lower",
           "upper", "value", "bound_lower", "bound_upper", "blue_top", "blue_top_probability",
           "blue_support", "blue_strategy", "red_top", "red_top_probability", "red_support",
           "red_strategy")
#: File suffixes :func:`write_states` understands.
STATE_FORMATS = (".csv", ".parquet")



def _labels(sol: SolveResult) -> list[str]:
    """Each joint position as JSON text of its node labels (one per robot)."""
    nodes = sol.model.nodes
    return [json.dumps([nodes[i] for i in row]) for row in sol.game.positions.tolist()]


def state_table(sol: SolveResult, *, top: int = 3, reach: bool = True) -> dict[str, list]:
    """Every state of a solution as columns of equal length (see :data:`COLUMNS`).

    Parameters
    ----------
    sol : SolveResult
        A solution of :func:`adgt.solve`.
    top : int
        How many of each player's most probable moves ``blue_strategy`` / ``red_strategy``
        list (the ``*_support`` columns count them all).
    reach : bool
        Compute ``reach_probability``: the probability that the play from the start state
        visits the state when both players use the returned (equilibrium) strategies, exact
        (:func:`adgt.evaluation.reach_probabilities`); NaN when False.

    Returns
    -------
    dict of str to list
        Rows in the order of the value arrays, ``[alpha, k, p]`` (ammo, graph, position).
    """
    if isinstance(top, bool) or not isinstance(top, int) or top < 1:
        raise OptionError(f"top: must be an integer >= 1, got {top!r}")
    game, model = sol.game, sol.model
    A1, K, P = game.num_ammo, game.num_graphs, game.num_positions
    labels = _labels(sol)
    if reach:
        from .evaluation import reach_probabilities
        from .policy import equilibrium_policies

        blue, red = equilibrium_policies(sol)
        R = reach_probabilities(game, blue, red)
    else:
        R = np.full((A1, K, P), np.nan)
    cols: dict[str, list] = {c: [] for c in COLUMNS}
    start = game.start_state
    for a in range(A1):
        for k in range(K):
            for p in range(P):
                lo, up = float(sol.v_lower[a, k, p]), float(sol.v_upper[a, k, p])
                acts, probs = sol.blue_strategy(a, k, p)
                order = np.argsort(-probs, kind="stable")
                blue_entries = [(labels[int(game.act_next[acts[i]])], float(probs[i]))
                                for i in order if probs[i] >= STRATEGY_CUTOFF]
                red_entries = [(e["graph"], e["probability"]) for e in sorted(
                    game.label_red(sol.red.at(a, k, p)), key=lambda e: -e["probability"])]
                row = {
                    "ammo": a, "graph": model.graphs[k], "positions": labels[p],
                    "start": (a, k, p) == start, "terminal": p == game.terminal,
                    "reach_probability": float(R[a, k, p]), "lower": lo, "upper": up,
                    "value": 0.5 * (lo + up) if sol.converged else math.nan,
                    "bound_lower": float(sol.bound_lower[a, k, p]),
                    "bound_upper": float(sol.bound_upper[a, k, p]),
                    "blue_top": blue_entries[0][0] if blue_entries else "",
                    "blue_top_probability": blue_entries[0][1] if blue_entries else math.nan,
                    "blue_support": len(blue_entries),
                    "blue_strategy": json.dumps([{"next": json.loads(n), "probability": q}
                                                 for n, q in blue_entries[:top]]),
                    "red_top": red_entries[0][0] if red_entries else "",
                    "red_top_probability": red_entries[0][1] if red_entries else math.nan,
                    "red_support": len(red_entries),
                    "red_strategy": json.dumps([{"graph": g, "probability": q}
                                                for g, q in red_entries[:top]]),
                }
                for c in COLUMNS:
                    cols[c].append(row[c])
    return cols


def to_frame(sol: SolveResult, *, top: int = 3, reach: bool = True) -> Any:
    """:func:`state_table` as a ``pandas.DataFrame`` (needs the optional extra ``pandas``)."""
    try:
        import pandas as pd
    except ImportError:  # pragma: no cover - pandas is installed in the test environment
        raise OptionError("to_frame: needs pandas (pip install 'adgt[pandas]')") from None
    return pd.DataFrame(state_table(sol, top=top, reach=reach), columns=list(COLUMNS))


def write_states(sol: SolveResult, path: str | os.PathLike[str], *, top: int = 3) -> Path:
    """Write the state table to ``path``: ``.csv`` (no dependency) or ``.parquet`` (pandas).

    Raises
    ------
    OptionError
        For another suffix, a missing pandas/pyarrow for Parquet, or a file that cannot be
        written (the message names ``path``).
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in STATE_FORMATS:
        raise OptionError(f"path: expected a file name ending in .csv or .parquet, "
                          f"got {str(path)!r}")
    if suffix == ".parquet":
        try:
            import pandas  # noqa: F401
            import pyarrow  # noqa: F401
        except ImportError:
            raise OptionError("path: writing Parquet needs pandas and pyarrow "
                              "(pip install 'adgt[pandas]'); or write a .csv") from None
    cols = state_table(sol, top=top)
    try:
        if suffix == ".csv":
            with path.open("w", newline="", encoding="utf-8") as fh:
                w = csv.writer(fh)
                w.writerow(COLUMNS)
                w.writerows(zip(*(cols[c] for c in COLUMNS), strict=True))
        else:
            import pandas as pd

            pd.DataFrame(cols, columns=list(COLUMNS)).to_parquet(path, index=False)
    except OSError as exc:
        raise OptionError(f"path: cannot write {str(path)!r} ({exc.strerror})") from None
    return path
