"""Browser-test fixtures: a live server (``tests/frontend/live.py``) and headless Chromium.

Chromium is Debian's (``apt-get install chromium``; ``playwright install`` cannot download here).
Without it the browser tests skip locally and fail under ``CI=true``.
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Iterator
from pathlib import Path

import pytest

from tests.frontend.live import CHROMIUM_ARGS, LiveServer, render_demos
from tests.frontend.live import live_server as serve
from tests.frontend.screen import record_what_the_page_says

CHROMIUM = os.environ.get("PHIRL_CHROMIUM", "/usr/bin/chromium")


@pytest.fixture(scope="session")
def rendered(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """Two fast-task demos (10 segments each) and their clips at 96 px."""
    return render_demos(tmp_path_factory.mktemp("rendered"))


@pytest.fixture
def live_server(tmp_path: Path, rendered: tuple[Path, Path]) -> Iterator[LiveServer]:
    """A fresh SQLite database behind a real uvicorn; one progress campaign over demo_0."""
    with serve(tmp_path, *rendered, campaign_demos=["demo_0"]) as server:
        yield server


@pytest.fixture(scope="session")
def browser() -> Iterator[object]:
    """Headless Debian Chromium through Playwright."""
    if not shutil.which(CHROMIUM) and not Path(CHROMIUM).exists():
        if os.environ.get("CI"):
            pytest.fail(f"Chromium not found at {CHROMIUM} (CI installs it: apt-get install chromium)")
        pytest.skip(f"Chromium not found at {CHROMIUM}")
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, headless=True, args=CHROMIUM_ARGS)
        yield b
        b.close()


@pytest.fixture
def page(browser: object) -> Iterator[object]:
    """A fresh page at 1280x800.

    ``bypass_csp``: Playwright's string predicates (``wait_for_function("...")``) are evaluated
    with ``eval``, which the app's policy forbids; ``test_security_headers`` runs the screens under
    the real policy (``strict_page``).
    """
    context = browser.new_context(viewport={"width": 1280, "height": 800}, bypass_csp=True)  # type: ignore[attr-defined]
    pg = context.new_page()
    record_what_the_page_says(pg)
    yield pg
    context.close()


@pytest.fixture
def strict_page(browser: object) -> Iterator[object]:
    """A fresh page that obeys the pages' Content-Security-Policy."""
    context = browser.new_context(viewport={"width": 1280, "height": 800})  # type: ignore[attr-defined]
    pg = context.new_page()
    yield pg
    context.close()
