"""The cases of a study: base games × grid × seeds, each a frozen :class:`Case`.

A validated :class:`~adgt.studies.spec.StudySpec` expands into its cases in table order: base
models in file order, then the grid's combinations (the last axis varies fastest), then the
seeds. A case is plain picklable data (what a process pool or a Dask worker receives): the
model's specification after the grid's overrides, its parameters and the solve options, with
a stable ``case_id`` that names it in the journal (``random:ammo=6:num_nodes=5:robots=2:seed=7``).
A grid point the model refuses (``ammo: -1``) is a problem of the study file, reported with
the point (``grid (ammo=-1): red.ammo ...``).
"""

from __future__ import annotations

import itertools
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..errors import AdgtError, ModelError
from .spec import GENERATOR_KEYS, OVERRIDE_KEYS, StudySpec, find_study, parse_spec, read_study_file

__all__ = ["Case", "Study", "expand_cases", "load_study"]


@dataclass(frozen=True, kw_only=True)
class Case:
    """One case of a study: one model to solve, and the parameters that made it.

    Attributes
    ----------
    index : int
        Position in the study's table (the ``case`` column).
    case_id : str
        Stable name, e.g. ``two-branches.yaml:robots=2`` or ``random:ammo=6:num_nodes=5:seed=7``.
    study, source : str
        The study's name; the base model file, or ``"random"`` for the generator.
    spec : dict
        The model's specification (:meth:`adgt.model.Model.to_dict`), overrides applied.
    seed : int or None
        Generator seed (``None`` for a model file).
    num_nodes_max, edge_probability : int, float or None
        The generator's ``num_nodes`` and ``edge_probability`` (``None`` for a model file).
    num_graphs, ammo, robots : int
        K, red's ammo (the ``ammo_max`` column) and M.
    discount, weight_scale : float
        gamma, and the factor applied to every weight (1 if not on the grid).
    start_graph : str
        Label of the start graph.
    per_ammo, sensitivity : bool
        One row per ammo level ``0..ammo``; add the value gradients to the full-ammo row.
    metrics : tuple of str
        What to compute (:data:`adgt.studies.spec.METRICS`).
    solve : dict
        Keyword arguments of :func:`adgt.solve`.
    """

    index: int
    case_id: str
    study: str
    source: str
    spec: dict = field(repr=False, hash=False)
    seed: int | None
    num_nodes_max: int | None
    edge_probability: float | None
    num_graphs: int
    ammo: int
    robots: int
    discount: float
    weight_scale: float
    start_graph: str
    per_ammo: bool = False
    metrics: tuple[str, ...] = ("value",)
    solve: dict = field(default_factory=dict, hash=False)
    sensitivity: bool = False

    @property
    def num_rows(self) -> int:
        """Rows the case contributes to the table when it succeeds."""
        return self.ammo + 1 if self.per_ammo else 1


@dataclass(frozen=True)
class Study:
    """A validated study: its settings and the list of its cases.

    Attributes
    ----------
    name, description : str
        Identification.
    cases : tuple of Case
        One per case (what :func:`~adgt.studies.run.run_case` takes), in table order.
    per_ammo : bool
        One row per ammo level of each solve.
    metrics : tuple of str
        Subset of :data:`~adgt.studies.spec.METRICS`.
    solve : dict
        Keyword arguments of :func:`adgt.solve`.
    figures : tuple
        Names in :data:`~adgt.studies.spec.FIGURES`, or one-key mappings ``{name: options}``.
    spec : dict
        The resolved specification (after ``quick``), as written to ``study.json``.
    sensitivity : bool
        Add the value's largest gradients to the full-ammo row of each case
        (:func:`adgt.sensitivity`: columns ``gradient_unique``, ``d_discount`` and
        ``top_gradients``, the :data:`~adgt.studies.table.SENSITIVITY_TOP` largest as
        ``u->v@graph=dV/dW``).

    Examples
    --------
    >>> study = Study.from_dict({"name": "tb", "models": ["two-branches.yaml"],
    ...                          "grid": {"robots": [1, 2]}}, base_dir="models")
    >>> [c.case_id for c in study.cases]
    ['two-branches.yaml:robots=1', 'two-branches.yaml:robots=2']
    """

    name: str
    description: str
    cases: tuple[Case, ...] = field(repr=False)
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

    def expected_rows(self, case: Case) -> int:
        """Rows a successful case contributes to the table (:attr:`Case.num_rows`)."""
        return case.num_rows

    @classmethod
    def from_dict(cls, spec: Mapping[str, Any], *, base_dir: str | os.PathLike | None = None,
                  quick: bool = False, source: str | None = None) -> Study:
        """Validate a study specification (the parsed YAML) and enumerate its cases.

        Parameters
        ----------
        spec : mapping
            The study (see :mod:`adgt.studies.spec` for the keys).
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
        parsed = parse_spec(spec, Path(base_dir or "."), quick, problems)
        cases = expand_cases(parsed, problems) if parsed is not None else ()
        if problems or parsed is None:  # one line per problem, not one per case
            raise ModelError(list(dict.fromkeys(problems)) or ["study: invalid"],
                             source=source)
        return cls(name=parsed.name, description=parsed.description, cases=cases,
                   per_ammo=parsed.per_ammo, metrics=parsed.metrics, solve=dict(parsed.solve),
                   figures=parsed.figures, spec=parsed.resolved,
                   sensitivity=parsed.sensitivity)


def load_study(path: str | os.PathLike, *, quick: bool = False) -> Study:
    """Read and validate a ``*.study.yaml`` file (or a study name, see :func:`find_study`).

    The file is read as model files are (:func:`~adgt.studies.spec.read_study_file`: no
    aliases, no duplicate keys).

    Raises
    ------
    ModelError
        For a missing file, invalid YAML or an invalid study (one line per problem).

    Examples
    --------
    >>> study = load_study("paper", quick=True)
    >>> study.num_cases
    80
    """
    p = find_study(path)
    return Study.from_dict(read_study_file(p), base_dir=p.parent, quick=quick, source=str(p))


def expand_cases(spec: StudySpec, problems: list[str]) -> tuple[Case, ...]:
    """Enumerate a study's cases: bases × grid (last axis fastest) × seeds.

    Parameters
    ----------
    spec : StudySpec
        The checked study.
    problems : list of str
        Receives a line per grid point the model refuses, and one if two cases coincide.

    Returns
    -------
    tuple of Case
        In table order (``Case.index`` = position).
    """
    names = [k for k, _ in spec.axes]
    combos = list(itertools.product(*[v for _, v in spec.axes])) if spec.axes else [()]
    cases: list[Case] = []
    for source, base_spec in spec.bases:
        for combo in combos:
            params = dict(zip(names, combo, strict=True))
            for seed in spec.seeds:
                case = _make_case(spec, len(cases), source, base_spec, params, seed, problems)
                if case is not None:
                    cases.append(case)
    ids = [c.case_id for c in cases]
    if len(set(ids)) != len(ids):
        problems.append("grid: two cases have the same parameters (duplicate axis values?)")
    return tuple(cases)


def _case_model(base_spec: dict, gen: dict | None, params: dict, seed: int | None,
                problems: list[str]) -> Any:
    """The model of one grid point: generated (with ``seed``) or a base file, then overridden."""
    from ..generators import random_spec
    from ..model import Model

    overrides = {k: v for k, v in params.items() if k in OVERRIDE_KEYS}
    if gen is not None:
        settings = {**gen, **{k: v for k, v in params.items() if k in GENERATOR_KEYS}}
        num_nodes = settings.pop("num_nodes", None)
        if num_nodes is None:
            problems.append("generator.num_nodes: required (in generator or grid)")
            return None
        base_spec = random_spec(num_nodes, seed=seed, **settings)
        overrides = {k: v for k, v in overrides.items() if k not in GENERATOR_KEYS}
    model = Model.from_dict(base_spec)
    return model.with_(**overrides) if overrides else model


def _make_case(spec: StudySpec, index: int, source: str, base_spec: dict, params: dict,
               seed: int | None, problems: list[str]) -> Case | None:
    """One case: parameters, a stable id and what the worker needs to build the model."""
    gen = spec.generator
    try:
        model = _case_model(base_spec, gen, params, seed, problems)
    except AdgtError as exc:  # an impossible grid point is an error of the study file
        where = ", ".join(f"{k}={v}" for k, v in params.items())
        problems.extend(f"grid ({where}): {line}" for line in str(exc).splitlines())
        return None
    except TypeError as exc:
        problems.append(f"generator: {exc}")
        return None
    if model is None:
        return None
    parts = [source] + [f"{k}={params[k]}" for k in params] + \
        ([f"seed={seed}"] if seed is not None else [])
    if gen is not None:
        parts[1:1] = [f"{k}={gen[k]}" for k in gen]
    return Case(
        index=index, case_id=":".join(parts), study=spec.name, source=source,
        spec=model.to_dict(), seed=seed,
        num_nodes_max=params.get("num_nodes", gen.get("num_nodes")) if gen is not None
        else None,
        edge_probability=params.get("edge_probability", gen.get("edge_probability", 0.5))
        if gen is not None else None,
        num_graphs=model.num_graphs, ammo=model.ammo, robots=model.robots,
        discount=model.discount, weight_scale=params.get("weight_scale", 1.0),
        start_graph=str(model.graphs[model.start_graph]), per_ammo=spec.per_ammo,
        metrics=spec.metrics, solve=dict(spec.solve), sensitivity=spec.sensitivity)
