"""Fixtures of the report tests: a skull-hypothesis-like set of runs (made here, no simulation) and a
headless Chromium (Debian's /usr/bin/chromium driven by playwright; the tests skip, saying so, without it)."""
from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest
import xarray as xr
from folding_data import folding_runs

CHROMIUM = os.environ.get("FOLDFRAME_CHROMIUM", "/usr/bin/chromium")
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync", "--no-first-run",
                 "--enable-unsafe-swiftshader"]  # WebGL on the CPU (SwiftShader) with the GPU disabled


@pytest.fixture(scope="session")
def skull_like() -> xr.Dataset:
    return folding_runs()


@pytest.fixture(scope="session")
def browser():
    """A headless Chromium, or a skip naming what is missing (a failure where the environment says
    the browser must be there: ``FOLDFRAME_REQUIRE_BROWSER=1``, set by .ci/run once it installed it)."""
    if not (Path(CHROMIUM).exists() or shutil.which(CHROMIUM)):
        missing = f"no Chromium at {CHROMIUM}: install it (apt-get install -y chromium) to run the browser tests"
        if os.environ.get("FOLDFRAME_REQUIRE_BROWSER") == "1":
            pytest.fail(missing)
        pytest.skip(missing)
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        pytest.skip("the playwright package is not installed (pip install -e '.[test]')")
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        yield browser
        browser.close()
