"""Headless Chromium driven by Selenium, for the tests that open pages in a real browser.

Needs Debian's ``chromium`` and ``chromium-driver`` (``apt-get install -y chromium
chromium-driver``) and the ``selenium`` package (in the ``test`` extra); without them the tests
are skipped with that message, or fail when ``ADGT_REQUIRE_BROWSER=1`` (``.ci/run`` sets it once
the browser is installed). Chromium runs offline: no network, a fresh profile. The ``browser``
fixture of ``tests/conftest.py`` starts one per test module.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import pytest

INSTALL = ("install headless Chromium with: apt-get install -y chromium chromium-driver, and "
           "pip install selenium (or pip install -e '.[test]')")
#: Flags of an offline, throw-away browser (the profile directory is added per run).
CHROMIUM_FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
                  "--no-first-run", "--disable-background-networking",
                  "--disable-component-update", "--disable-sync", "--window-size=1400,1000")


def _executable(names: tuple[str, ...], env: str) -> str | None:
    if os.environ.get(env):
        return os.environ[env] if os.access(os.environ[env], os.X_OK) else None
    return next((p for p in map(shutil.which, names) if p), None)


def _missing(why: str) -> None:
    """Skip, or fail where the browser is required (``ADGT_REQUIRE_BROWSER=1``, set by CI)."""
    if os.environ.get("ADGT_REQUIRE_BROWSER") == "1":
        pytest.fail(f"{why}; {INSTALL}")
    pytest.skip(f"{why}; {INSTALL}")


@contextmanager
def headless_chromium() -> Iterator[Any]:
    """A Selenium driver of a fresh headless Chromium that keeps the browser's console log.

    The binary and the driver are found on ``PATH`` or named by ``ADGT_CHROMIUM`` and
    ``ADGT_CHROMEDRIVER``; the profile directory is removed afterwards.
    """
    try:
        from selenium import webdriver
        from selenium.webdriver.chrome.service import Service
    except ImportError:
        _missing("selenium is not installed")
    binary = _executable(("chromium", "chromium-browser"), "ADGT_CHROMIUM")
    driver_path = _executable(("chromedriver",), "ADGT_CHROMEDRIVER")
    if binary is None or driver_path is None:
        _missing("chromium or chromedriver not found")
    profile = tempfile.mkdtemp(prefix="adgt-chromium-")
    options = webdriver.ChromeOptions()
    options.binary_location = binary
    for flag in (*CHROMIUM_FLAGS, f"--user-data-dir={profile}"):
        options.add_argument(flag)
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    driver = webdriver.Chrome(options=options, service=Service(driver_path))
    try:
        yield driver
    finally:
        driver.quit()
        shutil.rmtree(profile, ignore_errors=True)


def console_errors(driver: Any) -> list[str]:
    """The console's SEVERE messages since the last call (reading the log empties it)."""
    return [e["message"] for e in driver.get_log("browser") if e["level"] == "SEVERE"]
