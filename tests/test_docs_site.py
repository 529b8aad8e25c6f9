"""The built documentation site as a reader sees it, in a real browser and with no network.

The site is built once per module with the docs' one command (``mkdocs build --strict``) into a
temporary folder and served from there on localhost; headless Chromium (the ``browser``
fixture, ``tests/chromium.py``) opens every page: no console error, no request outside the
site, every image loads, every formula typeset by the KaTeX copy in ``docs/assets/katex/``, and
the search finds what the pages say.
"""

from __future__ import annotations

import contextlib
import functools
import http.server
import os
import subprocess
import sys
import threading
from collections.abc import Iterator
from pathlib import Path

import pytest
from chromium import console_errors

ROOT = Path(__file__).resolve().parents[1]

pytestmark = pytest.mark.slow

#: The requests a page made (itself and every resource timing entry).
REQUESTS_JS = """return [location.href, ...performance.getEntriesByType("resource")
                         .map(e => e.name)];"""
#: Images that did not load, or loaded nothing.
BROKEN_IMAGES_JS = """return Array.from(document.images)
    .filter(img => !(img.complete && img.naturalWidth > 0)).map(img => img.src);"""
#: What arithmatex marked as a formula, and how many of those KaTeX typeset.
FORMULAS_JS = """const marked = document.querySelectorAll(".arithmatex");
return [marked.length, Array.from(marked).filter(el => el.querySelector(".katex")).length];"""
#: TeX left in the visible text (outside code, and outside KaTeX's hidden MathML copy): the
#: delimiters \( \) \[ \] and commands such as \sum, which markdown's escapes would otherwise
#: leave bare, as in "[ C(s, a) = \sum ... ]"; and the docstrings' Sphinx roles (":func:"), which
#: the build's hook (docs/sphinx_roles.py) renders.
RAW_TEX_JS = r"""const skip = "pre, code, script, style, .katex-mathml";
const walker = document.createTreeWalker(document.body, NodeFilter.SHOW_TEXT);
const raw = [];
while (walker.nextNode()) {
  const node = walker.currentNode;
  if (node.parentElement.closest(skip) || !node.parentElement.getClientRects().length) continue;
  raw.push(...(node.data.match(/\\(?:[A-Za-z]+|[()[\]])|:(?:math|func|class|meth|mod|data|attr):/g)
              || []));
}
return raw;"""


class _QuietHandler(http.server.SimpleHTTPRequestHandler):
    def log_message(self, format: str, *args: object) -> None:  # noqa: A002 - the base's name
        pass


@pytest.fixture(scope="module")
def site(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The site, built as the docs say: ``mkdocs build --strict``."""
    pytest.importorskip("mkdocs")
    pytest.importorskip("mkdocstrings")
    pytest.importorskip("material")
    out = tmp_path_factory.mktemp("docs") / "site"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(out)],
        cwd=ROOT, capture_output=True, text=True, env=env, timeout=300)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    return out


@pytest.fixture(scope="module")
def served(site: Path) -> Iterator[str]:
    """The site's address on a local HTTP server (search needs http, not file://)."""
    handler = functools.partial(_QuietHandler, directory=str(site))
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        yield f"http://127.0.0.1:{server.server_address[1]}/"
    finally:
        server.shutdown()
        server.server_close()
        thread.join()


def _pages(site: Path) -> list[str]:
    """The site's pages as URL paths relative to its root ('' is the home page)."""
    folders = (p.parent.relative_to(site).as_posix() for p in site.rglob("index.html"))
    return sorted("" if folder == "." else folder + "/" for folder in folders)


def _open(driver, url: str) -> None:
    """Open a page and wait until it has loaded and KaTeX has typeset what it marks."""
    from selenium.common.exceptions import TimeoutException
    from selenium.webdriver.support.ui import WebDriverWait

    driver.get(url)
    with contextlib.suppress(TimeoutException):  # the assertions below say what is missing
        WebDriverWait(driver, 20).until(lambda d: d.execute_script(
            "return document.readyState === 'complete'") and
            len(set(d.execute_script(FORMULAS_JS))) == 1)


def test_mkdocs_build_strict(site: Path) -> None:
    assert (site / "tutorial" / "index.html").is_file()
    api = (site / "api" / "index.html").read_text()
    assert "adgt.shapley.solve" in api


def test_every_page_loads_from_the_site_alone(browser, site: Path, served: str) -> None:
    pages = _pages(site)
    assert {"", "theory/", "tutorial/", "api/", "export/"} <= set(pages)
    console_errors(browser)  # start from an empty log
    problems: dict[str, list[str]] = {}
    images = 0
    for page in pages:
        _open(browser, served + page)
        found = [f"console: {m}" for m in console_errors(browser)]
        # data: and blob: URLs are made by the page itself, not fetched
        found += [f"request outside the site: {u}" for u in browser.execute_script(REQUESTS_JS)
                  if not u.startswith((served, "data:", "blob:"))]
        found += [f"image did not load: {u}" for u in browser.execute_script(BROKEN_IMAGES_JS)]
        marked, typeset = browser.execute_script(FORMULAS_JS)
        if typeset < marked:
            found.append(f"{marked - typeset} of {marked} formulas not typeset")
        found += [f"raw TeX in the text: {t}" for t in browser.execute_script(RAW_TEX_JS)]
        images += browser.execute_script("return document.images.length;")
        if found:
            problems[page or "(home)"] = found
    assert problems == {}
    assert images >= 15  # the tutorial's and the library's figures are among them


def test_theory_formulas_are_typeset_with_the_paper_numbers(browser, served: str) -> None:
    _open(browser, served + "theory/")
    marked, typeset = browser.execute_script(FORMULAS_JS)
    raw = browser.execute_script(RAW_TEX_JS)
    assert (marked, len(raw)) == (typeset, 0), raw[:10]
    assert marked > 250
    displays = browser.find_elements("css selector", ".arithmatex .katex-display")
    assert len(displays) == len(browser.find_elements("css selector", "div.arithmatex")) >= 14
    # the paper's numbers, shown beside the equations, each with an anchor other pages link to
    tags = [t.text for t in browser.find_elements("css selector", ".katex-display .katex-tag")]
    assert {"(1)", "(3)", "(4)", "(5)", "(6)", "(7)", "(10)"} <= set(tags)
    for tag in tags:
        anchor = f"eq-{tag.strip('()')}"
        assert browser.find_elements("id", anchor), f"theory.md numbers {tag} with no #{anchor}"
    assert console_errors(browser) == []


def test_theory_typesets_when_opened_from_disk(browser, site: Path) -> None:
    """A reader who opens the built files with no server and no network sees the formulas."""
    _open(browser, (site / "theory" / "index.html").as_uri())
    marked, typeset = browser.execute_script(FORMULAS_JS)
    assert marked == typeset > 250
    assert browser.execute_script(RAW_TEX_JS) == []
    loaded = browser.execute_script("""return Array.from(document.fonts)
        .filter(f => f.status === "loaded").map(f => f.family);""")
    assert {"KaTeX_Main", "KaTeX_Math"} <= set(loaded)
    assert console_errors(browser) == []


def test_search_finds_ammo(browser, served: str) -> None:
    from selenium.webdriver.support.ui import WebDriverWait

    _open(browser, served)
    box = browser.find_element("css selector", "input[data-md-component='search-query']")
    box.click()
    box.send_keys("ammo")
    WebDriverWait(browser, 20).until(lambda d: d.find_elements(
        "css selector", ".md-search-result__item"))
    links = [a.get_attribute("href") for a in
             browser.find_elements("css selector", ".md-search-result__item > a")]
    assert links and all(u.startswith(served) for u in links)
    assert any("/theory/" in u for u in links) and any("/tutorial/" in u for u in links)
    assert console_errors(browser) == []
