"""The docs: the tutorial's code runs, snippets quote real files, the site builds strictly."""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import pytest  # noqa: E402
import yaml  # noqa: E402

from adgt.cli import build_parser  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
FENCE = re.compile(r"^```python\n(.*?)^```", re.S | re.M)
SNIPPET = re.compile(r'^--8<-- "([^"]+)"', re.M)
IMAGE = re.compile(r"!\[[^\]]*\]\(([^)]+)\)")


def python_blocks(page: Path) -> list[str]:
    return FENCE.findall(page.read_text())


@pytest.mark.slow
def test_tutorial_blocks_run_in_order(monkeypatch) -> None:
    blocks = python_blocks(DOCS / "tutorial.md")
    assert len(blocks) >= 8
    monkeypatch.chdir(ROOT)
    namespace: dict = {"__name__": "tutorial"}
    try:
        for i, block in enumerate(blocks):
            code = compile(block, f"docs/tutorial.md[block {i}]", "exec")
            exec(code, namespace)  # noqa: S102 - the docs' own examples
    finally:
        plt.close("all")
    for name in ("bridge-and-road-model", "bridge-and-road-policy",
                 "bridge-and-road-trajectory", "coordination-sensitivity"):
        assert (ROOT / "out" / f"{name}.png").stat().st_size > 1000


def test_python_blocks_of_the_other_pages_run(monkeypatch) -> None:
    monkeypatch.chdir(ROOT)
    for name in ("index.md", "library.md", "theory.md", "cli.md", "api.md", "results.md"):
        page = DOCS / name
        namespace: dict = {"__name__": page.stem}
        for i, block in enumerate(python_blocks(page)):
            exec(compile(block, f"docs/{page.name}[block {i}]", "exec"), namespace)  # noqa: S102
    plt.close("all")


def test_snippets_quote_real_models() -> None:
    quoted = []
    for page in DOCS.glob("*.md"):
        for path in SNIPPET.findall(page.read_text()):
            target = ROOT / path
            assert target.is_file(), f"{page.name}: snippet {path} does not exist"
            quoted.append(path)
            if path.endswith(".yaml"):
                yaml.safe_load(target.read_text())
    assert "models/bridge-and-road.yaml" in quoted
    library = {p for p in quoted if p.startswith("models/")}
    models = {f"models/{p.name}" for p in (ROOT / "models").glob("*.yaml")
              if not p.name.endswith(".study.yaml")}
    assert models <= library, f"library.md should quote {sorted(models - library)}"


def test_images_exist() -> None:
    for page in DOCS.glob("*.md"):
        for src in IMAGE.findall(page.read_text()):
            if src.startswith("http"):
                continue
            assert (page.parent / src).is_file(), f"{page.name}: missing image {src}"


def test_cli_reference_covers_every_command_and_option() -> None:
    text = (DOCS / "cli.md").read_text()
    parser = build_parser()
    sub = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction")
    for name, p in sub.choices.items():
        assert f"## adgt {name}" in text, f"cli.md: no section for adgt {name}"
        section = text.split(f"## adgt {name}", 1)[1].split("\n## ", 1)[0]
        for action in p._actions:
            for opt in action.option_strings:
                if opt.startswith("--") and opt != "--help":
                    assert f"`{opt}" in section, f"cli.md: adgt {name} does not document {opt}"


BASH = re.compile(r"^```bash\n(.*?)^```", re.S | re.M)
MY_PAGES = ("index.md", "tutorial.md", "library.md", "cli.md", "theory.md", "api.md",
            "results.md", "models.md")


def test_cli_examples_parse() -> None:
    parser = build_parser()
    seen = 0
    for name in MY_PAGES:
        for block in BASH.findall((DOCS / name).read_text()):
            for line in block.splitlines():
                line = line.split(" #", 1)[0].strip()
                if line.startswith("#"):
                    continue
                for part in line.split("&&"):
                    words = shlex.split(part)
                    if words[:1] == ["adgt"]:
                        try:
                            parser.parse_args(words[1:])
                        except SystemExit as exc:  # argparse refused the example
                            raise AssertionError(f"{name}: {part.strip()!r}") from exc
                        seen += 1
    assert seen >= 15


def test_nav_pages_exist() -> None:
    config = yaml.safe_load((ROOT / "mkdocs.yml").read_text().replace("!!python", "#"))

    def flatten(entries) -> list[str]:
        out = []
        for entry in entries:
            value = next(iter(entry.values())) if isinstance(entry, dict) else entry
            out += flatten(value) if isinstance(value, list) else [value]
        return out

    pages = flatten(config["nav"])
    for page in pages:
        assert (DOCS / page).is_file(), f"mkdocs.yml nav: {page} missing"
    for page in ("models.md", "performance.md", "reproducing-the-paper.md", "theory.md",
                 "cli.md", "api.md", "tutorial.md", "index.md"):
        assert page in pages


@pytest.mark.slow
def test_mkdocs_build_strict(tmp_path) -> None:
    pytest.importorskip("mkdocs")
    pytest.importorskip("mkdocstrings")
    pytest.importorskip("material")
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(tmp_path / "site")],
        cwd=ROOT, capture_output=True, text=True, env=env, timeout=300)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert (tmp_path / "site" / "tutorial" / "index.html").is_file()
    api = (tmp_path / "site" / "api" / "index.html").read_text()
    assert "adgt.shapley.solve" in api
