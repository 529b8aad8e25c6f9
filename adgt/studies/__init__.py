"""Sensitivity studies: many games, one tidy table, in parallel, resumable.

A *study* is declarative (a ``*.study.yaml`` file in ``models/``, or the same mapping in
Python): base games (model files, or the random generator of :mod:`adgt.generators`) times a
grid of overrides times seeds. Each combination is a *case*; a case is one solve (plus, if
asked, the worst-case cost of blue's security and naive strategies) and gives one row of the
table, or one row per ammo level with ``per_ammo: true``.

One module per stage, each using only those before it:

* :mod:`adgt.studies.spec`: the study file's schema and validation (read with the model
  files' safe YAML loader);
* :mod:`adgt.studies.cases`: :class:`Case` (frozen) and :class:`Study`, the expansion of
  bases × grid × seeds;
* :mod:`adgt.studies.table`: the tidy table's columns, storage (CSV, JSON lines) and
  statistics (:func:`summarize`, the tables behind the figures);
* :mod:`adgt.studies.claims`: the paper's claims checked on a table;
* :mod:`adgt.studies.figures`: the paper's statistical figures;
* :mod:`adgt.studies.run`: :func:`run_case`, the executors (process pool, Dask, in-process),
  the journal, resuming and progress.

Output folder: ``results.jsonl`` (the journal), ``results.csv``, ``summary.json``,
``study.json``, and the figures with ``claims.md``/``claims.json``.

Examples
--------
>>> from adgt.studies import Study, run_study
>>> study = Study.from_dict({"name": "tb", "models": ["two-branches.yaml"],
...                          "grid": {"robots": [1, 2]}}, base_dir="models")
>>> study.num_cases
2
"""

from .cases import Case, Study, load_study
from .run import StudyResult, run_case, run_study
from .spec import FIGURES, METRICS, find_study
from .table import COLUMNS, FAILED, OK, TRIVIAL_REL, read_table, summarize

__all__ = [
    "Study",
    "StudyResult",
    "Case",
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
