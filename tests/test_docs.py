"""The docs' sources: the tutorial's code runs, snippets quote real files, nav and references.

The built site is tested in ``tests/test_docs_site.py``.
"""

from __future__ import annotations

import re
import shlex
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


def _nav_pages(entries: list) -> list[str]:
    """The pages mkdocs.yml's ``nav`` names, in order, a page named twice listed twice."""
    out: list[str] = []
    for entry in entries:
        value = next(iter(entry.values())) if isinstance(entry, dict) else entry
        if isinstance(value, list):
            out += _nav_pages(value)
        elif "://" not in value:  # an external link is not a page
            out.append(value)
    return out


@pytest.fixture(scope="module")
def mkdocs_config():
    config = pytest.importorskip("mkdocs.config")
    return config.load_config(str(ROOT / "mkdocs.yml"))


def test_nav_pages_exist(mkdocs_config) -> None:
    pages = _nav_pages(mkdocs_config["nav"])
    for page in pages:
        assert (DOCS / page).is_file(), f"mkdocs.yml nav: {page} missing"
    for page in ("models.md", "performance.md", "reproducing-the-paper.md", "theory.md",
                 "cli.md", "api.md", "tutorial.md", "index.md"):
        assert page in pages


def test_nav_names_every_page_once(mkdocs_config) -> None:
    from mkdocs.structure.files import get_files

    named = _nav_pages(mkdocs_config["nav"])
    twice = sorted({page for page in named if named.count(page) > 1})
    assert twice == [], f"mkdocs.yml nav names {twice} more than once"
    # the pages mkdocs builds: docs/'s Markdown files less those exclude_docs leaves out
    built = {f.src_uri for f in get_files(mkdocs_config).documentation_pages()}
    missing = sorted(built - set(named))
    assert missing == [], (f"mkdocs.yml nav misses {missing}: add them to nav, or to "
                           "exclude_docs if they are not pages")


#: A formula cited by the paper's LaTeX label ("eq. expectedOutcome") instead of its number.
LABEL_CITATION = re.compile(r"\beqs?\.\s+[A-Za-z]")


def test_equations_are_cited_by_the_paper_numbers() -> None:
    for path in sorted([*DOCS.rglob("*.md"), *(ROOT / "adgt").rglob("*.py")]):
        for i, line in enumerate(path.read_text().splitlines(), 1):
            assert not LABEL_CITATION.search(line), (
                f"{path.relative_to(ROOT)}:{i}: cite the paper's equation by number, "
                f"eq. (N), as theory.md does: {line.strip()}")


def test_theory_anchors_every_equation_it_cites() -> None:
    text = (DOCS / "theory.md").read_text()
    cited = set(re.findall(r"eq\. \((\d+)\)", text))
    assert cited >= {"1", "3", "4", "5", "6", "7", "10"}
    for n in sorted(cited, key=int):
        assert f'<a id="eq-{n}"></a>' in text, f"theory.md cites eq. ({n}) with no anchor eq-{n}"
        assert f"\\tag{{{n}}}" in text, f"theory.md does not number its eq. ({n})"
