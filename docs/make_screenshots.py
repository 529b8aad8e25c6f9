"""Screenshots of the equilibrium explorer for docs/images/ (run from the repository root).

    python docs/make_screenshots.py

Writes the explorer page of bundled models (:func:`adgt.explorer.write_html`, as
``adgt report``) to a temporary folder and photographs it with the headless Chromium of the
browser test (Debian: ``apt-get install -y chromium``), offline and with a fresh profile. A
``#play=I&t=T`` link opens step T of the page's play I (sampled plays first, by seed).
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import adgt

OUT = Path("docs/images")
#: The browser test's flags (tests/test_explorer_browser.py), plus a fixed window.
FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--hide-scrollbars", "--virtual-time-budget=3000")
#: (model, link into the page, window size): the page at the start state, and mid-play.
SHOTS = (("ten-nodes", "play=1&t=2", (1400, 1080)),
         ("bridge-and-road", "", (1400, 960)))


def screenshot(html: Path, png: Path, *, fragment: str = "", size=(1400, 1000)) -> None:
    """Photograph ``html`` (opened from disk, at ``#fragment``) into ``png``."""
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    if chromium is None:
        sys.exit("chromium not found: apt-get install -y chromium")
    url = html.resolve().as_uri() + (f"#{fragment}" if fragment else "")
    with tempfile.TemporaryDirectory(prefix="adgt-chromium-") as profile:
        subprocess.run([chromium, *FLAGS, f"--user-data-dir={profile}",
                        f"--window-size={size[0]},{size[1]}", f"--screenshot={png.resolve()}",
                        url], check=True, capture_output=True, timeout=120)


def main() -> None:
    """Write every screenshot the docs show."""
    OUT.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        for name, fragment, size in SHOTS:
            sol = adgt.solve(adgt.load_model(f"models/{name}.yaml"))
            html = sol.to_html(Path(tmp) / f"{name}.html", seeds=[0, 1, 2])
            png = OUT / f"{name}-explorer.png"
            screenshot(html, png, fragment=fragment, size=size)
            print(f"{png}: {png.stat().st_size // 1024} KiB")


if __name__ == "__main__":
    main()
