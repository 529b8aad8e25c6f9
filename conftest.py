"""pytest setup shared by the test suite and the doctests of ``adgt/``.

``pyproject.toml`` runs the docstrings' examples with ``--doctest-modules``; they load the
bundled models by relative path (``models/two-branches.yaml``), as a user in the repository
would, so each doctest runs in the repository root whatever the directory pytest started in.
"""

from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent


@pytest.fixture(autouse=True)
def _doctests_run_in_the_repository_root(request: pytest.FixtureRequest,
                                         monkeypatch: pytest.MonkeyPatch) -> None:
    if isinstance(request.node, pytest.DoctestItem):
        monkeypatch.chdir(ROOT)
