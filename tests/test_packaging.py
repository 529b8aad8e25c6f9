"""The distribution: ``python -m build`` gives a wheel and an sdist that install into a fresh
virtual environment, and ``adgt report`` runs from the wheel with the explorer's assets.

The fresh environments get adgt with ``--no-deps``; its dependencies come from the running
environment (a ``.pth`` file naming its site-packages), so the test needs no network beyond
the build's own isolated environment (setuptools from the package index).
"""

from __future__ import annotations

import os
import subprocess
import sys
import venv
from pathlib import Path

import pytest

import adgt

ROOT = Path(__file__).resolve().parents[1]

pytestmark = pytest.mark.slow


def _run(cmd: list[str | Path], cwd: Path, timeout: int = 600) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")}
    proc = subprocess.run([str(c) for c in cmd], cwd=cwd, env=env, capture_output=True,
                          text=True, timeout=timeout)
    assert proc.returncode == 0, f"{cmd} failed:\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}"
    return proc


def _fresh_env(path: Path) -> Path:
    """A virtual environment without adgt that sees the running environment's packages."""
    venv.EnvBuilder(with_pip=False).create(path)
    python = path / "bin" / "python"
    site = Path(_run([python, "-c", "import sysconfig; print(sysconfig.get_path('purelib'))"],
                     cwd=path).stdout.strip())
    outer = [p for p in sys.path if Path(p).name in ("site-packages", "dist-packages")]
    (site / "outer_env.pth").write_text("\n".join(outer) + "\n")
    return python


def _install(python: Path, dist: Path, cwd: Path) -> None:
    """pip-install ``dist`` alone (an sdist is built in pip's isolated environment)."""
    offline = ["--no-index"] if dist.suffix == ".whl" else []
    _run([sys.executable, "-m", "pip", "--python", python, "install", "--no-deps", *offline,
          dist], cwd=cwd)


@pytest.fixture(scope="module")
def dists(tmp_path_factory) -> dict[str, Path]:
    out = tmp_path_factory.mktemp("dist")
    _run([sys.executable, "-m", "build", "--outdir", out, ROOT], cwd=out)
    found = {"wheel": list(out.glob("adgt-*.whl")), "sdist": list(out.glob("adgt-*.tar.gz"))}
    assert all(len(v) == 1 for v in found.values()), found
    return {k: v[0] for k, v in found.items()}


def test_the_version_is_adgts(dists):
    for path in dists.values():
        assert path.name.startswith(f"adgt-{adgt.__version__}"), path.name


def test_report_runs_from_the_wheel(dists, tmp_path):
    python = _fresh_env(tmp_path / "env")
    _install(python, dists["wheel"], tmp_path)
    where = _run([python, "-c", "import adgt; print(adgt.__file__, adgt.__version__)"],
                 cwd=tmp_path).stdout.split()
    assert Path(where[0]).is_relative_to(tmp_path / "env") and where[1] == adgt.__version__
    page = tmp_path / "two.html"
    _run([tmp_path / "env" / "bin" / "adgt", "report", ROOT / "models" / "two-branches.yaml",
          "--out", page], cwd=tmp_path)
    text = page.read_text(encoding="utf-8")
    for ext in ("css", "js"):  # the page inlines the explorer's style and script
        asset = (ROOT / "adgt" / f"explorer.{ext}").read_text(encoding="utf-8")
        line = next(s.strip() for s in asset.splitlines() if len(s.strip()) > 20)
        assert line in text, ext


def test_the_sdist_installs(dists, tmp_path):
    python = _fresh_env(tmp_path / "env")
    _install(python, dists["sdist"], tmp_path)
    out = _run([tmp_path / "env" / "bin" / "adgt", "--version"], cwd=tmp_path).stdout
    assert out.strip() == f"adgt {adgt.__version__}"
