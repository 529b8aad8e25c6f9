"""Sensitivity studies: many games, one tidy table, in parallel, resumable.

A *study* is declarative (a ``*.study.yaml`` file in ``models/``, or the same mapping in
Python): base games (model files, or the random generator of :mod:`adgt.generators`) times a
grid of overrides times seeds. Each combination is a *case*; a case is one solve (plus, if
asked, the worst-case cost of blue's security and naive strategies) and gives one row of the
table, or one row per ammo level ``0..ammo`` with ``per_ammo: true`` (the layered solver
computes every lower ammo level anyway, and the sub-game with ammo ``a`` *is* the game with
ammo ``a``).

Study file keys::

    name: paper                     # required
    description: ...
    models: [two-branches.yaml]     # base model files (relative to the study file), or
    generator: {ammo: 6}            # fixed settings of adgt.generators.random_model
    seeds: 100                      # generator only: 100 -> 0..99, or a list, or {start, count}
    grid:                           # axes of the grid (every value a list)
      num_nodes: [4, 5, 6, 7, 8]    # generator settings: num_nodes, edge_probability, num_graphs
      robots: [1, 2, 3]             # model overrides: ammo, robots, discount, weight_scale,
                                    #   start_graph
    per_ammo: true                  # one row per ammo level of each solve
    metrics: [value, security, naive]
    sensitivity: true               # add the largest value gradients (adgt.sensitivity)
    solve: {method: layered, solver: clarabel, tol: 1.0e-7, max_iter: 10000}
    figures: [cost_by_nodes, ammo]  # drawn by adgt.study_plots after the run;
                                    # or {cost_by_nodes: {nodes: [5, 6, 7]}}
    quick: {seeds: 3, grid: {...}}  # replaces keys (one level deep) with --quick

Output folder: ``results.jsonl`` (the journal: one JSON object per row, appended and flushed as
each case finishes), ``results.csv`` (the same rows, appended as they come and rewritten in
case order when the run ends), ``summary.json`` and ``study.json`` (the resolved study;
rerunning into the same folder with other solve settings is refused). Rerunning the same study
into the same folder reads the journal and computes only the missing cases; a truncated last
line (a kill during a write) is dropped. A case whose computation raises is recorded with
``status = "failed"`` and its ``error`` and the study goes on; it is not retried unless
``retry_failed=True``. A case lost with its worker (a killed process) is not recorded: rerun.

Determinism: a case is a pure function of its parameters (seeded generator, deterministic
solvers), floats are written with ``repr`` (exact round trip) and the final table is in case
order, so the same study gives the same table bit for bit on a process pool, on Dask or
in-process; only the ``seconds`` column (wall time) differs between runs.

Normalised value (paper, Sec. V-B): :math:`(V - \\underline J)/(\\bar J - \\underline J)` at the
start state, equal to the value *per robot* :math:`V/M` normalised by the per-robot bounds;
``trivial`` rows (:math:`\\bar J - \\underline J \\le 10^{-6} \\bar J`) get no normalised value
and are counted in the summary.
"""

from __future__ import annotations

import concurrent.futures as cf
import csv
import io
import itertools
import json
import math
import numbers
import os
import sys
import time
import warnings
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

import numpy as np
import yaml

from .errors import AdgtError, ConvergenceWarning, ModelError, ModelWarning, OptionError
from .report import to_json

__all__ = [
    "Study",
    "StudyResult",
    "load_study",
    "find_study",
    "run_study",
    "run_case",
    "read_table",
    "summarize",
    "COLUMNS",
    "METRICS",
    "FIGURES",
    "OK",
    "FAILED",
    "TRIVIAL_REL",
]

OK = "ok"
FAILED = "failed"
#: Metrics a study may compute: the game value, and blue's security / naive strategies'
#: worst-case expected cost (red's best response).
METRICS = ("value", "security", "naive")
#: Figures a study may ask for (see :mod:`adgt.study_plots`).
FIGURES = ("cost_by_nodes", "ammo")
#: Bounds closer than this (relative to J_upper) make an instance trivial.
TRIVIAL_REL = 1e-6

_STUDY_KEYS = ("name", "description", "models", "generator", "seeds", "grid", "per_ammo",
               "metrics", "solve", "figures", "quick", "sensitivity")
_OVERRIDE_KEYS = ("ammo", "robots", "discount", "weight_scale", "start_graph")
_GENERATOR_ONLY = ("num_nodes", "edge_probability", "num_graphs", "weights")
_GENERATOR_KEYS = (*_GENERATOR_ONLY, "ammo", "robots", "discount")
_SOLVE_KEYS = ("method", "solver", "tol", "max_iter", "reduce")
_FIGURE_OPTIONS = {"cost_by_nodes": ("nodes", "ylim"), "ammo": ()}

#: Columns of the study table, in order.
COLUMNS = (
    "case", "case_id", "study", "source", "model", "num_nodes_max", "edge_probability",
    "num_graphs", "seed", "ammo_max", "ammo", "robots", "discount", "weight_scale",
    "start_graph", "nodes", "edges", "num_states", "status", "error", "value", "value_lower",
    "value_upper", "value_per_robot", "J_lower", "J_upper", "trivial", "normalised",
    "security_cost", "security_normalised", "naive_cost", "naive_normalised", "converged",
    "iterations", "seconds", "gradient_unique", "d_discount", "top_gradients",
)
#: Number of (edge, graph) gradients in ``top_gradients`` (with ``sensitivity: true``).
SENSITIVITY_TOP = 3
_INT_COLUMNS = {"case", "num_nodes_max", "num_graphs", "seed", "ammo_max", "ammo", "robots",
                "nodes", "edges", "num_states", "iterations"}
_BOOL_COLUMNS = {"trivial", "converged", "gradient_unique"}
_STR_COLUMNS = {"case_id", "study", "source", "model", "start_graph", "status", "error",
                "top_gradients"}


# ====================================================================== the study
@dataclass(frozen=True)
class Study:
    """A validated study: its settings and the list of its cases.

    Attributes
    ----------
    name, description : str
        Identification.
    cases : tuple of dict
        One picklable mapping per case (what :func:`run_case` takes), in table order.
    per_ammo : bool
        One row per ammo level of each solve.
    metrics : tuple of str
        Subset of :data:`METRICS`.
    solve : dict
        Keyword arguments of :func:`adgt.solve`.
    figures : tuple
        Names in :data:`FIGURES`, or one-key mappings ``{name: options}``.
    spec : dict
        The resolved specification (after ``quick``), as written to ``study.json``.
    sensitivity : bool
        Add the value's largest gradients to the full-ammo row of each case
        (:func:`adgt.sensitivity`: columns ``gradient_unique``, ``d_discount`` and
        ``top_gradients``, the :data:`SENSITIVITY_TOP` largest as ``u->v@graph=dV/dW``).
    """

    name: str
    description: str
    cases: tuple[dict, ...] = field(repr=False)
    per_ammo: bool
    metrics: tuple[str, ...]
    solve: dict
    figures: tuple[str | dict, ...]
    spec: dict = field(repr=False)
    sensitivity: bool = False

    @property
    def num_cases(self) -> int:
        """Number of cases."""
        return len(self.cases)

    def expected_rows(self, case: Mapping) -> int:
        """Rows a successful case contributes to the table."""
        return int(case["ammo"]) + 1 if self.per_ammo else 1

    @classmethod
    def from_dict(cls, spec: Mapping[str, Any], *, base_dir: str | os.PathLike | None = None,
                  quick: bool = False, source: str | None = None) -> Study:
        """Validate a study specification (the parsed YAML) and enumerate its cases.

        Parameters
        ----------
        spec : mapping
            The study (see the module docstring for the keys).
        base_dir : path, optional
            Folder that relative ``models`` paths are read from (default: the working folder).
        quick : bool
            Apply the spec's ``quick`` overrides.
        source : str, optional
            Where the spec came from, prefixed to error messages.

        Raises
        ------
        ModelError
            Listing every problem, one line each, naming its key (``grid.ammo: ...``).
        """
        problems: list[str] = []
        study = _build_study(spec, Path(base_dir or "."), quick, problems)
        if problems or study is None:  # one line per problem, not one per case
            raise ModelError(list(dict.fromkeys(problems)) or ["study: invalid"],
                             source=source)
        return study


def find_study(name_or_path: str | os.PathLike) -> Path:
    """Resolve a study given as a file or as a name of ``models/<name>.study.yaml``.

    Names are looked up in ``./models`` and in the ``models`` folder of the adgt checkout.

    Raises
    ------
    ModelError
        If no such file exists (the message lists the studies found).
    """
    p = Path(name_or_path)
    if p.is_file():
        return p
    folders = [Path.cwd() / "models", Path(__file__).resolve().parent.parent / "models"]
    for folder in folders:
        cand = folder / f"{name_or_path}.study.yaml"
        if cand.is_file():
            return cand
    known = sorted({f.name[: -len(".study.yaml")] for d in folders if d.is_dir()
                    for f in d.glob("*.study.yaml")})
    raise ModelError(f"study: no file {str(name_or_path)!r} and no models/{name_or_path}"
                     f".study.yaml (known studies: {', '.join(known) or 'none'})")


def load_study(path: str | os.PathLike, *, quick: bool = False) -> Study:
    """Read and validate a ``*.study.yaml`` file (or a study name, see :func:`find_study`).

    Examples
    --------
    >>> study = load_study("paper", quick=True)  # doctest: +SKIP
    >>> study.num_cases  # doctest: +SKIP
    """
    p = find_study(path)
    try:
        spec = yaml.safe_load(p.read_text(encoding="utf-8"))
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}: " if mark else ""
        raise ModelError(f"yaml: {where}{getattr(exc, 'problem', None) or exc}",
                         source=str(p)) from None
    return Study.from_dict(spec, base_dir=p.parent, quick=quick, source=str(p))


def _is_int(x: Any) -> bool:
    return isinstance(x, numbers.Integral) and not isinstance(x, bool)


def _axis_values(where: str, value: Any, problems: list[str]) -> list:
    if not isinstance(value, list) or not value:
        problems.append(f"{where}: must be a non-empty list of values, got {value!r}")
        return []
    return value


def _build_study(spec: Any, base_dir: Path, quick: bool,  # noqa: C901 - a linear checklist
                 problems: list[str]) -> Study | None:
    if not isinstance(spec, Mapping):
        problems.append(f"study: expected a mapping (name, models|generator, grid, ...), "
                        f"got {type(spec).__name__}")
        return None
    for key in spec:
        if key not in _STUDY_KEYS:
            problems.append(f"{key}: unknown key; allowed keys: {', '.join(_STUDY_KEYS)}")
    spec = dict(spec)
    q = spec.pop("quick", None)
    if q is not None and not isinstance(q, Mapping):
        problems.append(f"quick: must be a mapping of keys to replace, got {q!r}")
        q = None
    if quick and q:
        for key, value in q.items():
            if key not in _STUDY_KEYS or key == "quick":
                problems.append(f"quick.{key}: unknown key")
            elif isinstance(value, Mapping) and isinstance(spec.get(key), Mapping):
                spec[key] = {**spec[key], **value}
            else:
                spec[key] = value

    name = spec.get("name")
    if not isinstance(name, str) or not name.strip():
        problems.append(f"name: required, a non-empty string, got {name!r}")
        name = "study"
    description = spec.get("description") or ""
    if not isinstance(description, str):
        problems.append(f"description: must be a string, got {description!r}")

    models, generator = spec.get("models"), spec.get("generator")
    if (models is None) == (generator is None):
        problems.append("models/generator: give exactly one of 'models' (base model files) "
                        "or 'generator' (random_model settings)")
    gen_fixed: dict = {}
    bases: list[tuple[str, dict]] = []
    if models is not None:
        from .scenario import load_model

        if not isinstance(models, list) or not models:
            problems.append(f"models: must be a non-empty list of model files, got {models!r}")
            models = []
        for i, m in enumerate(models):
            if not isinstance(m, str):
                problems.append(f"models[{i}]: must be a file path, got {m!r}")
                continue
            path = Path(m) if Path(m).is_absolute() else base_dir / m
            try:
                bases.append((m, load_model(path).to_dict()))
            except ModelError as exc:
                problems.extend(f"models[{i}]: {line}" for line in exc.problems)
    if generator is not None:
        if not isinstance(generator, Mapping):
            problems.append(f"generator: must be a mapping of random_model settings, "
                            f"got {generator!r}")
            generator = {}
        for key, value in generator.items():
            if key not in _GENERATOR_KEYS:
                problems.append(f"generator.{key}: unknown setting; allowed: "
                                f"{', '.join(_GENERATOR_KEYS)}")
            else:
                gen_fixed[key] = list(value) if key == "weights" and isinstance(value, list) \
                    else value

    seeds_spec = spec.get("seeds")
    seeds: list[int] = [0]
    if seeds_spec is not None and generator is None:
        problems.append("seeds: only meaningful with a generator")
    elif generator is not None:
        if seeds_spec is None:
            seeds_spec = 1
        if _is_int(seeds_spec) and seeds_spec >= 1:
            seeds = list(range(seeds_spec))
        elif isinstance(seeds_spec, list) and seeds_spec and all(_is_int(s) and s >= 0
                                                                 for s in seeds_spec):
            seeds = list(seeds_spec)
            if len(set(seeds)) != len(seeds):
                problems.append("seeds: duplicate seeds")
        elif isinstance(seeds_spec, Mapping) and set(seeds_spec) == {"start", "count"} \
                and _is_int(seeds_spec["start"]) and _is_int(seeds_spec["count"]) \
                and seeds_spec["start"] >= 0 and seeds_spec["count"] >= 1:
            seeds = list(range(seeds_spec["start"], seeds_spec["start"] + seeds_spec["count"]))
        else:
            problems.append(f"seeds: expected a count >= 1, a list of integers >= 0 or "
                            f"{{start, count}}, got {seeds_spec!r}")

    grid = spec.get("grid") or {}
    axes: list[tuple[str, list]] = []
    if not isinstance(grid, Mapping):
        problems.append(f"grid: must be a mapping of axis -> list of values, got {grid!r}")
        grid = {}
    for key, values in grid.items():
        allowed = _OVERRIDE_KEYS + (_GENERATOR_ONLY if generator is not None else ())
        if key not in allowed:
            extra = (f" ({key} needs a generator)" if key in _GENERATOR_ONLY else "")
            problems.append(f"grid.{key}: unknown axis{extra}; allowed: {', '.join(allowed)}")
            continue
        if key in gen_fixed:
            problems.append(f"grid.{key}: also fixed in generator; give it in one place")
        axes.append((key, _axis_values(f"grid.{key}", values, problems)))

    per_ammo = spec.get("per_ammo", False)
    if not isinstance(per_ammo, bool):
        problems.append(f"per_ammo: must be true or false, got {per_ammo!r}")
        per_ammo = False
    metrics = spec.get("metrics", ["value"])
    if not isinstance(metrics, list) or "value" not in metrics \
            or any(m not in METRICS for m in metrics):
        problems.append(f"metrics: must be a list of {', '.join(METRICS)} including 'value', "
                        f"got {metrics!r}")
        metrics = ["value"]
    sens = spec.get("sensitivity", False)
    if not isinstance(sens, bool):
        problems.append(f"sensitivity: must be true or false, got {sens!r}")
        sens = False
    solve_opts = spec.get("solve") or {}
    if not isinstance(solve_opts, Mapping) or any(k not in _SOLVE_KEYS for k in solve_opts):
        problems.append(f"solve: must be a mapping with keys among {', '.join(_SOLVE_KEYS)}, "
                        f"got {solve_opts!r}")
        solve_opts = {}
    from .matrix_games import SOLVERS
    from .shapley import METHODS

    if solve_opts.get("method", "layered") not in METHODS:
        problems.append(f"solve.method: unknown method {solve_opts['method']!r}; choose one of "
                        f"{', '.join(METHODS)}")
    if solve_opts.get("solver", "clarabel") not in SOLVERS:
        problems.append(f"solve.solver: unknown solver {solve_opts['solver']!r}; choose one of "
                        f"{', '.join(SOLVERS)}")
    figures = spec.get("figures", [])
    if not isinstance(figures, list):
        problems.append(f"figures: must be a list of {', '.join(FIGURES)}, got {figures!r}")
        figures = []
    for i, fig in enumerate(figures):
        if isinstance(fig, Mapping) and len(fig) == 1:
            fname, fopts = next(iter(fig.items()))
            allowed = _FIGURE_OPTIONS.get(fname)
            if allowed is None:
                problems.append(f"figures[{i}]: unknown figure {fname!r}; choose among "
                                f"{', '.join(FIGURES)}")
            elif not isinstance(fopts, Mapping) or any(k not in allowed for k in fopts):
                problems.append(f"figures[{i}].{fname}: options must be a mapping with keys "
                                f"among {', '.join(allowed) or '(none)'}, got {fopts!r}")
        elif fig not in FIGURES:
            problems.append(f"figures[{i}]: unknown figure {fig!r}; choose among "
                            f"{', '.join(FIGURES)} (or {{name: {{options}}}})")
    if problems:
        return None

    # enumerate: base x grid (file order, last axis fastest) x seeds
    cases: list[dict] = []
    names = [k for k, _ in axes]
    combos = list(itertools.product(*[v for _, v in axes])) if axes else [()]
    gen_bases = [("random", {})] if generator is not None else bases
    for source, base_spec in gen_bases:
        for combo in combos:
            params = dict(zip(names, combo, strict=True))
            for seed in (seeds if generator is not None else [None]):
                case = _make_case(name, source, base_spec, gen_fixed if generator is not None
                                  else None, params, seed, problems)
                if case is not None:
                    case.update(index=len(cases), per_ammo=per_ammo, metrics=list(metrics),
                                solve=dict(solve_opts), sensitivity=sens)
                    cases.append(case)
    ids = [c["case_id"] for c in cases]
    if len(set(ids)) != len(ids):
        problems.append("grid: two cases have the same parameters (duplicate axis values?)")
    if problems:
        return None
    resolved = {k: v for k, v in spec.items() if k != "quick"}
    resolved["quick"] = bool(quick and q)
    return Study(name=name, description=description, cases=tuple(cases), per_ammo=per_ammo,
                 metrics=tuple(metrics), solve=dict(solve_opts), figures=tuple(figures),
                 spec=json.loads(json.dumps(resolved, default=str)), sensitivity=sens)


def _make_case(study: str, source: str, base_spec: dict, gen: dict | None, params: dict,
               seed: int | None, problems: list[str]) -> dict | None:
    """One case: parameters, a stable id and what the worker needs to build the model."""
    from .generators import random_spec
    from .model import Model

    overrides = {k: v for k, v in params.items() if k in _OVERRIDE_KEYS}
    try:
        if gen is not None:
            settings = {**gen, **{k: v for k, v in params.items() if k in _GENERATOR_KEYS}}
            num_nodes = settings.pop("num_nodes", None)
            if num_nodes is None:
                problems.append("generator.num_nodes: required (in generator or grid)")
                return None
            base_spec = random_spec(num_nodes, seed=seed, **settings)
            model = Model.from_dict(base_spec)
            overrides = {k: v for k, v in overrides.items() if k not in _GENERATOR_KEYS}
        else:
            model = Model.from_dict(base_spec)
        if overrides:
            model = model.with_(**overrides)
    except AdgtError as exc:  # an impossible grid point is an error of the study file
        where = ", ".join(f"{k}={v}" for k, v in params.items())
        problems.extend(f"grid ({where}): {line}" for line in str(exc).splitlines())
        return None
    except TypeError as exc:
        problems.append(f"generator: {exc}")
        return None
    parts = [source] + [f"{k}={params[k]}" for k in params] + \
        ([f"seed={seed}"] if seed is not None else [])
    if gen is not None:
        parts[1:1] = [f"{k}={gen[k]}" for k in gen]
    return {
        "case_id": ":".join(parts),
        "study": study,
        "source": source,
        "spec": model.to_dict(),
        "seed": seed,
        "num_nodes_max": (params.get("num_nodes", gen.get("num_nodes")) if gen is not None
                          else None),
        "edge_probability": (params.get("edge_probability", gen.get("edge_probability", 0.5))
                             if gen is not None else None),
        "num_graphs": model.num_graphs,
        "ammo": model.ammo,
        "robots": model.robots,
        "discount": model.discount,
        "weight_scale": params.get("weight_scale", 1.0),
        "start_graph": str(model.graphs[model.start_graph]),
    }


# ====================================================================== one case
def _normalise(x: float, lo: float, up: float) -> float:
    if not math.isfinite(x) or up - lo <= TRIVIAL_REL * max(1.0, abs(up)):
        return math.nan
    return (x - lo) / (up - lo)


def run_case(case: Mapping[str, Any]) -> list[dict]:
    """Compute one case: its table rows (one, or one per ammo level with ``per_ammo``).

    This is the function the executor runs; it takes and returns plain picklable data.

    Parameters
    ----------
    case : mapping
        One of :attr:`Study.cases` (model specification, parameters, solve options).

    Returns
    -------
    list of dict
        Rows with every key of :data:`COLUMNS` (missing values are ``None``). A problem of the
        case itself never raises: it gives a single row with ``status = "failed"`` and the
        exception in ``error``.
    """
    from .model import Model
    from .shapley import solve

    t0 = time.perf_counter()
    base = {k: case.get(k) for k in ("case_id", "study", "source", "seed", "num_nodes_max",
                                     "edge_probability", "num_graphs", "robots", "discount",
                                     "weight_scale", "start_graph")}
    base["case"] = case["index"]
    base["ammo_max"] = case["ammo"]
    try:
        model = Model.from_dict(case["spec"])
        base.update(model=model.name, nodes=model.num_nodes,
                    edges=int(len(model.edges)))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ConvergenceWarning)
            warnings.simplefilter("ignore", ModelWarning)
            sol = solve(model, **case.get("solve", {}))
            game = sol.game
            a0, k0, p0 = game.start_state
            levels = range(a0 + 1) if case.get("per_ammo") else [a0]
            costs: dict[str, list[float]] = {}
            for metric in case.get("metrics", ["value"]):
                if metric != "value":
                    costs[metric] = _strategy_costs(game, metric, levels, k0, p0)
            grads = _top_gradients(sol) if case.get("sensitivity") and sol.converged else {}
        M = model.robots
        rows = []
        for i, a in enumerate(levels):
            lo, up = float(sol.v_lower[a, k0, p0]), float(sol.v_upper[a, k0, p0])
            v = 0.5 * (lo + up)
            jl, ju = float(sol.bound_lower[a, k0, p0]), float(sol.bound_upper[a, k0, p0])
            trivial = ju - jl <= TRIVIAL_REL * max(1.0, abs(ju))
            row = {**base, "ammo": int(a), "num_states": int(game.num_ammo * game.num_graphs
                                                              * game.num_positions),
                   "status": OK, "error": "", "value": v, "value_lower": lo,
                   "value_upper": up, "value_per_robot": v / M, "J_lower": jl, "J_upper": ju,
                   "trivial": bool(trivial), "normalised": _normalise(v, jl, ju),
                   "converged": bool(sol.converged), "iterations": int(sol.num_iter)}
            for metric in ("security", "naive"):
                c = costs[metric][i] if metric in costs else math.nan
                row[f"{metric}_cost"] = c
                row[f"{metric}_normalised"] = _normalise(c, jl, ju)
            if a == a0:
                row.update(grads)
            rows.append(row)
    except Exception as exc:  # noqa: BLE001 - a failed case is data, the study goes on
        msg = " ".join(str(exc).split()) or "(no message)"
        rows = [{**base, "ammo": case["ammo"], "status": FAILED,
                 "error": f"{type(exc).__name__}: {msg}"[:500]}]
    seconds = time.perf_counter() - t0
    return [_complete_row(dict(r, seconds=seconds)) for r in rows]


def _top_gradients(sol: Any) -> dict:
    """The sensitivity columns of a case's full-ammo row."""
    from .sensitivity import sensitivity

    sens = sensitivity(sol, directional=False)
    top = "; ".join(f"{d['from']}->{d['to']}@{d['graph']}={d['dvalue']:.6g}"
                    for d in sens.top(SENSITIVITY_TOP))
    return {"gradient_unique": sens.unique, "d_discount": sens.d_discount,
            "top_gradients": top}


def _strategy_costs(game, metric: str, levels: Iterable[int], k: int, p: int) -> list[float]:
    """Worst-case expected cost (red's best response) of a blue baseline at each ammo level."""
    from .evaluation import red_best_response
    from .policy import naive_policy, security_policy

    blue = security_policy(game) if metric == "security" else naive_policy(game)
    br = red_best_response(game, blue)
    return [float(br.value(("index", a, k, p))) for a in levels]


def _complete_row(row: dict) -> dict:
    out = {}
    for c in COLUMNS:
        v = row.get(c)
        if isinstance(v, np.generic):
            v = v.item()
        if isinstance(v, float) and math.isnan(v):
            v = None
        out[c] = v
    return out


# ====================================================================== storage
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


def _write_csv(rows: Iterable[Mapping], fh: IO[str], header: bool) -> None:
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


def _atomic_write(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, path)


# ====================================================================== summary
def _stats(xs: Sequence[float]) -> dict:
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
    for metric in ("security", "naive"):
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


# ====================================================================== running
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
        :func:`summarize` of the table.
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
    expected = {c["case_id"]: study.expected_rows(c) for c in study.cases}
    done = {}
    for cid, rows in by_case.items():
        n = expected.get(cid)
        if n is None:
            continue  # a case of another version of the study: kept in the journal only
        if any(r.get("status") == FAILED for r in rows) or len(rows) == n:
            done[cid] = sorted(rows, key=lambda r: r.get("ammo") or 0)[-n:] \
                if not any(r.get("status") == FAILED for r in rows) else rows[-1:]
    keep = [ln for ln in good_lines
            if json.loads(ln)["case_id"] in done or json.loads(ln)["case_id"] not in expected]
    new_text = "".join(ln + "\n" for ln in keep)
    if new_text != text:
        _atomic_write(journal, new_text)
    return done


def _settings(study: Study) -> dict:
    return {"name": study.name, "per_ammo": study.per_ammo, "metrics": list(study.metrics),
            "solve": study.solve}


def _make_executor(executor: cf.Executor | None, scheduler: str | None,
                   workers: int | None) -> tuple[cf.Executor | None, Callable[[], None]]:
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


def run_study(study: Study | str | os.PathLike, out_dir: str | os.PathLike, *,
              executor: cf.Executor | None = None, scheduler: str | None = None,
              workers: int | None = None, progress: bool = True, retry_failed: bool = False,
              figures: bool = True, quick: bool = False,
              progress_stream: IO[str] | None = None) -> StudyResult:
    """Run (or resume) a study; write its table, summary and figures to ``out_dir``.

    Parameters
    ----------
    study : Study, or a path / name of a study file
        What to run (a name resolves with :func:`find_study`).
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
    meta = out / "study.json"
    if meta.exists():
        old = json.loads(meta.read_text(encoding="utf-8"))
        if old.get("settings") != _settings(study):
            raise OptionError(f"out: {out} holds a run of study {old.get('settings', {})!r} "
                              "with other settings; use another output folder")
    _atomic_write(meta, json.dumps({"settings": _settings(study), "spec": study.spec},
                                   indent=2) + "\n")
    done = _load_done(out, study, retry_failed)
    reused = len(done)
    todo = [c for c in study.cases if c["case_id"] not in done]
    csv_path = out / "results.csv"
    buf = io.StringIO()
    _write_csv(_ordered(study, done), buf, header=True)  # drop any partial line
    _atomic_write(csv_path, buf.getvalue())
    bar = _Progress(study.num_cases, reused, enabled=progress, label=f"study {study.name}",
                    stream=progress_stream)
    lost = 0
    computed = 0

    with (out / "results.jsonl").open("a", encoding="utf-8") as journal, \
            csv_path.open("a", newline="", encoding="utf-8") as table:

        def record(rows: list[dict]) -> None:
            nonlocal computed
            journal.write("".join(to_json(r) + "\n" for r in rows))
            journal.flush()
            os.fsync(journal.fileno())
            _write_csv(rows, table, header=False)
            table.flush()
            done[rows[0]["case_id"]] = rows
            computed += 1
            bar.update(failed=rows[0]["status"] == FAILED)

        if todo:
            ex, close = _make_executor(executor, scheduler, workers)
            try:
                if ex is None:
                    for case in todo:
                        record(run_case(case))
                else:
                    futures = {ex.submit(run_case, case): case for case in todo}
                    try:
                        for fut in cf.as_completed(futures):
                            try:
                                rows = fut.result()
                            except Exception:  # noqa: BLE001 - the worker died, not the case
                                lost += 1
                                continue
                            record(rows)
                    except BaseException:
                        for fut in futures:
                            fut.cancel()
                        raise
            finally:
                bar.close()
                close()
    rows = _ordered(study, done)
    buf = io.StringIO()
    _write_csv(rows, buf, header=True)
    _atomic_write(csv_path, buf.getvalue())
    summary = summarize(rows, study)
    result = StudyResult(study=study, out_dir=out, rows=rows, computed=computed, reused=reused,
                         lost=lost, elapsed_s=time.perf_counter() - t0, summary=summary)
    if figures and study.figures and rows:
        from .study_plots import draw_figures

        result.figures = draw_figures(rows, study.figures, out)
    summary = dict(summary, computed=computed, reused=reused, lost=lost,
                   elapsed_s=round(result.elapsed_s, 3),
                   figures=[str(f.name) for f in result.figures])
    _atomic_write(out / "summary.json", json.dumps(summary, indent=2) + "\n")
    return result


def _ordered(study: Study, done: Mapping[str, list[dict]]) -> list[dict]:
    rows: list[dict] = []
    for c in study.cases:
        rows.extend(_complete_row(r) for r in done.get(c["case_id"], []))
    return rows
