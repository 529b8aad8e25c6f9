"""The study file: its schema, its validation and the safe YAML reading it shares with models.

A study file (``models/<name>.study.yaml``, or the same mapping in Python) has these keys::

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
    figures: [cost_by_nodes, ammo]  # drawn by adgt.studies.figures after the run;
                                    # or {cost_by_nodes: {nodes: [5, 6, 7]}}
    quick: {seeds: 3, grid: {...}}  # replaces keys (one level deep) with --quick

The file is read with the loader of model files (:mod:`adgt.scenario`): ``yaml.safe_load``
semantics, no aliases, no duplicate keys, at most :data:`adgt.scenario.MAX_MODEL_BYTES` bytes.
:func:`parse_spec` checks the schema (what a valid study is) and collects every problem, one
line each, naming its key (``grid.ammo: ...``); the cases it describes are enumerated by
:mod:`adgt.studies.cases`.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .._values import is_int as _is_int
from ..errors import ModelError
from ..scenario import MAX_MODEL_BYTES, parse_yaml

__all__ = [
    "StudySpec",
    "parse_spec",
    "find_study",
    "read_study_file",
    "METRICS",
    "FIGURES",
    "FIGURE_OPTIONS",
    "STUDY_KEYS",
    "OVERRIDE_KEYS",
    "GENERATOR_ONLY",
    "GENERATOR_KEYS",
    "SOLVE_KEYS",
]

#: Metrics a study may compute: the game value, and blue's security / naive strategies'
#: worst-case expected cost (red's best response).
METRICS = ("value", "security", "naive")
#: Figures a study may ask for (see :mod:`adgt.studies.figures`).
FIGURES = ("cost_by_nodes", "ammo")
#: Options each figure accepts in ``{name: {options}}``.
FIGURE_OPTIONS = {"cost_by_nodes": ("nodes", "ylim"), "ammo": ()}
#: Top-level keys of a study file.
STUDY_KEYS = ("name", "description", "models", "generator", "seeds", "grid", "per_ammo",
              "metrics", "solve", "figures", "quick", "sensitivity")
#: Grid axes that override a model (:meth:`adgt.model.Model.with_`).
OVERRIDE_KEYS = ("ammo", "robots", "discount", "weight_scale", "start_graph")
#: Grid axes that only the generator has.
GENERATOR_ONLY = ("num_nodes", "edge_probability", "num_graphs", "weights")
#: Settings of ``generator:`` (:func:`adgt.generators.random_spec`).
GENERATOR_KEYS = (*GENERATOR_ONLY, "ammo", "robots", "discount")
#: Keys of ``solve:`` (keyword arguments of :func:`adgt.solve`).
SOLVE_KEYS = ("method", "solver", "tol", "max_iter", "reduce")


@dataclass(frozen=True, kw_only=True)
class StudySpec:
    """A study file that passed the schema checks (before its cases are enumerated).

    Attributes
    ----------
    name, description : str
        Identification.
    bases : tuple of (str, dict)
        ``(source, model specification)`` per base model file; ``(("random", {}),)`` for a
        generator study.
    generator : dict or None
        Fixed settings of the generator (``None`` for a study of model files).
    axes : tuple of (str, list)
        The grid's axes in file order (the last one varies fastest).
    seeds : tuple of int or None
        Generator seeds; ``(None,)`` for a study of model files.
    per_ammo, sensitivity : bool
        One row per ammo level; add the value gradients.
    metrics : tuple of str
        Subset of :data:`METRICS`, with ``"value"``.
    solve : dict
        Keyword arguments of :func:`adgt.solve`.
    figures : tuple
        Names in :data:`FIGURES`, or one-key mappings ``{name: options}``.
    resolved : dict
        The specification after ``quick``, JSON-ready (written to ``study.json``).
    """

    name: str
    description: str
    bases: tuple[tuple[str, dict], ...] = field(repr=False)
    generator: dict | None
    axes: tuple[tuple[str, list], ...]
    seeds: tuple[int | None, ...]
    per_ammo: bool
    metrics: tuple[str, ...]
    sensitivity: bool
    solve: dict
    figures: tuple[str | dict, ...]
    resolved: dict = field(repr=False)


# ---------------------------------------------------------------------- reading files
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
    folders = [Path.cwd() / "models", Path(__file__).resolve().parents[2] / "models"]
    for folder in folders:
        cand = folder / f"{name_or_path}.study.yaml"
        if cand.is_file():
            return cand
    known = sorted({f.name[: -len(".study.yaml")] for d in folders if d.is_dir()
                    for f in d.glob("*.study.yaml")})
    raise ModelError(f"study: no file {str(name_or_path)!r} and no models/{name_or_path}"
                     f".study.yaml (known studies: {', '.join(known) or 'none'})")


def read_study_file(path: str | os.PathLike) -> Any:
    """Parse a study file with the model files' safe YAML loader.

    Parameters
    ----------
    path : path
        The ``*.study.yaml`` file.

    Returns
    -------
    object
        The one YAML document of the file (a mapping, for a valid study).

    Raises
    ------
    ModelError
        One line naming the problem: unreadable or too large a file, not UTF-8, invalid
        YAML, an alias, a duplicate key, or not exactly one document.
    """
    p, source = Path(path), str(path)
    try:
        size = p.stat().st_size
        data = p.read_bytes() if size <= MAX_MODEL_BYTES else b""
    except OSError as exc:
        raise ModelError(f"file: cannot read ({exc.strerror})", source=source) from None
    if size > MAX_MODEL_BYTES:
        raise ModelError(f"file: {size} bytes is larger than the {MAX_MODEL_BYTES}-byte limit",
                         source=source)
    return parse_yaml(data, source=source)


# ---------------------------------------------------------------------- the schema
def parse_spec(spec: Any, base_dir: Path, quick: bool, problems: list[str]) -> StudySpec | None:
    """Check a study specification against the schema.

    Parameters
    ----------
    spec : object
        The parsed YAML (see the module docstring for the keys).
    base_dir : Path
        Folder that relative ``models`` paths are read from.
    quick : bool
        Apply the spec's ``quick`` overrides.
    problems : list of str
        Receives one line per problem, each naming its key.

    Returns
    -------
    StudySpec or None
        ``None`` if any problem was found.
    """
    if not isinstance(spec, Mapping):
        problems.append(f"study: expected a mapping (name, models|generator, grid, ...), "
                        f"got {type(spec).__name__}")
        return None
    for key in spec:
        if key not in STUDY_KEYS:
            problems.append(f"{key}: unknown key; allowed keys: {', '.join(STUDY_KEYS)}")
    spec, quick_applied = _apply_quick(dict(spec), quick, problems)
    name, description = _parse_identity(spec, problems)
    models, generator = spec.get("models"), spec.get("generator")
    if (models is None) == (generator is None):
        problems.append("models/generator: give exactly one of 'models' (base model files) "
                        "or 'generator' (random_model settings)")
    bases = _parse_bases(models, base_dir, problems) if models is not None else []
    gen_fixed = _parse_generator(generator, problems) if generator is not None else None
    seeds = _parse_seeds(spec.get("seeds"), generator is not None, problems)
    axes = _parse_grid(spec.get("grid") or {}, gen_fixed, problems)
    per_ammo = _parse_flag(spec, "per_ammo", problems)
    metrics = _parse_metrics(spec.get("metrics", ["value"]), problems)
    sensitivity = _parse_flag(spec, "sensitivity", problems)
    solve = _parse_solve(spec.get("solve") or {}, problems)
    figures = _parse_figures(spec.get("figures", []), problems)
    if problems:
        return None
    resolved = {k: v for k, v in spec.items() if k != "quick"}
    resolved["quick"] = quick_applied
    return StudySpec(
        name=name, description=description,
        bases=tuple(bases) if gen_fixed is None else (("random", {}),),
        generator=gen_fixed, axes=tuple(axes), seeds=tuple(seeds), per_ammo=per_ammo,
        metrics=tuple(metrics), sensitivity=sensitivity, solve=solve, figures=tuple(figures),
        resolved=json.loads(json.dumps(resolved, default=str)))


def _apply_quick(spec: dict, quick: bool, problems: list[str]) -> tuple[dict, bool]:
    """Replace keys (one level deep) by those of ``quick`` if asked; drop ``quick``."""
    q = spec.pop("quick", None)
    if q is not None and not isinstance(q, Mapping):
        problems.append(f"quick: must be a mapping of keys to replace, got {q!r}")
        q = None
    if quick and q:
        for key, value in q.items():
            if key not in STUDY_KEYS or key == "quick":
                problems.append(f"quick.{key}: unknown key")
            elif isinstance(value, Mapping) and isinstance(spec.get(key), Mapping):
                spec[key] = {**spec[key], **value}
            else:
                spec[key] = value
    return spec, bool(quick and q)


def _parse_identity(spec: Mapping, problems: list[str]) -> tuple[str, str]:
    name = spec.get("name")
    if not isinstance(name, str) or not name.strip():
        problems.append(f"name: required, a non-empty string, got {name!r}")
        name = "study"
    description = spec.get("description") or ""
    if not isinstance(description, str):
        problems.append(f"description: must be a string, got {description!r}")
    return name, description


def _parse_bases(models: Any, base_dir: Path, problems: list[str]) -> list[tuple[str, dict]]:
    """Load every base model file (each through :func:`adgt.load_model`)."""
    from ..scenario import load_model

    if not isinstance(models, list) or not models:
        problems.append(f"models: must be a non-empty list of model files, got {models!r}")
        return []
    bases = []
    for i, m in enumerate(models):
        if not isinstance(m, str):
            problems.append(f"models[{i}]: must be a file path, got {m!r}")
            continue
        path = Path(m) if Path(m).is_absolute() else base_dir / m
        try:
            bases.append((m, load_model(path).to_dict()))
        except ModelError as exc:
            problems.extend(f"models[{i}]: {line}" for line in exc.problems)
    return bases


def _parse_generator(generator: Any, problems: list[str]) -> dict:
    if not isinstance(generator, Mapping):
        problems.append(f"generator: must be a mapping of random_model settings, "
                        f"got {generator!r}")
        return {}
    fixed = {}
    for key, value in generator.items():
        if key not in GENERATOR_KEYS:
            problems.append(f"generator.{key}: unknown setting; allowed: "
                            f"{', '.join(GENERATOR_KEYS)}")
        else:
            fixed[key] = list(value) if key == "weights" and isinstance(value, list) else value
    return fixed


def _parse_seeds(seeds: Any, has_generator: bool, problems: list[str]) -> list[int | None]:
    """``n`` (0..n-1), a list of distinct integers >= 0 or ``{start, count}``."""
    if not has_generator:
        if seeds is not None:
            problems.append("seeds: only meaningful with a generator")
        return [None]
    if seeds is None:
        seeds = 1
    if _is_int(seeds) and seeds >= 1:
        return list(range(seeds))
    if isinstance(seeds, list) and seeds and all(_is_int(s) and s >= 0 for s in seeds):
        if len(set(seeds)) != len(seeds):
            problems.append("seeds: duplicate seeds")
        return list(seeds)
    if isinstance(seeds, Mapping) and set(seeds) == {"start", "count"} \
            and _is_int(seeds["start"]) and _is_int(seeds["count"]) \
            and seeds["start"] >= 0 and seeds["count"] >= 1:
        return list(range(seeds["start"], seeds["start"] + seeds["count"]))
    problems.append(f"seeds: expected a count >= 1, a list of integers >= 0 or "
                    f"{{start, count}}, got {seeds!r}")
    return [0]


def _parse_grid(grid: Any, gen_fixed: dict | None,
                problems: list[str]) -> list[tuple[str, list]]:
    if not isinstance(grid, Mapping):
        problems.append(f"grid: must be a mapping of axis -> list of values, got {grid!r}")
        return []
    allowed = OVERRIDE_KEYS + (GENERATOR_ONLY if gen_fixed is not None else ())
    axes = []
    for key, values in grid.items():
        if key not in allowed:
            extra = f" ({key} needs a generator)" if key in GENERATOR_ONLY else ""
            problems.append(f"grid.{key}: unknown axis{extra}; allowed: {', '.join(allowed)}")
            continue
        if gen_fixed and key in gen_fixed:
            problems.append(f"grid.{key}: also fixed in generator; give it in one place")
        if not isinstance(values, list) or not values:
            problems.append(f"grid.{key}: must be a non-empty list of values, got {values!r}")
            values = []
        axes.append((key, values))
    return axes


def _parse_flag(spec: Mapping, key: str, problems: list[str]) -> bool:
    value = spec.get(key, False)
    if not isinstance(value, bool):
        problems.append(f"{key}: must be true or false, got {value!r}")
        return False
    return value


def _parse_metrics(metrics: Any, problems: list[str]) -> list[str]:
    if not isinstance(metrics, list) or "value" not in metrics \
            or any(m not in METRICS for m in metrics):
        problems.append(f"metrics: must be a list of {', '.join(METRICS)} including 'value', "
                        f"got {metrics!r}")
        return ["value"]
    return metrics


def _parse_solve(solve: Any, problems: list[str]) -> dict:
    from ..matrix_games import SOLVERS
    from ..shapley import METHODS

    if not isinstance(solve, Mapping) or any(k not in SOLVE_KEYS for k in solve):
        problems.append(f"solve: must be a mapping with keys among {', '.join(SOLVE_KEYS)}, "
                        f"got {solve!r}")
        return {}
    if solve.get("method", "layered") not in METHODS:
        problems.append(f"solve.method: unknown method {solve['method']!r}; choose one of "
                        f"{', '.join(METHODS)}")
    if solve.get("solver", "clarabel") not in SOLVERS:
        problems.append(f"solve.solver: unknown solver {solve['solver']!r}; choose one of "
                        f"{', '.join(SOLVERS)}")
    return dict(solve)


def _parse_figures(figures: Any, problems: list[str]) -> list:
    if not isinstance(figures, list):
        problems.append(f"figures: must be a list of {', '.join(FIGURES)}, got {figures!r}")
        return []
    for i, fig in enumerate(figures):
        if isinstance(fig, Mapping) and len(fig) == 1:
            fname, fopts = next(iter(fig.items()))
            allowed = FIGURE_OPTIONS.get(fname)
            if allowed is None:
                problems.append(f"figures[{i}]: unknown figure {fname!r}; choose among "
                                f"{', '.join(FIGURES)}")
            elif not isinstance(fopts, Mapping) or any(k not in allowed for k in fopts):
                problems.append(f"figures[{i}].{fname}: options must be a mapping with keys "
                                f"among {', '.join(allowed) or '(none)'}, got {fopts!r}")
        elif fig not in FIGURES:
            problems.append(f"figures[{i}]: unknown figure {fig!r}; choose among "
                            f"{', '.join(FIGURES)} (or {{name: {{options}}}})")
    return figures
