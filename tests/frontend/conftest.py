"""A live server (real uvicorn in a thread) seeded with a small rendered dataset, and a browser.

Chromium is Debian's (``apt-get install chromium``; ``playwright install`` cannot download here).
Without it the browser tests skip locally and fail under ``CI=true``.
"""

from __future__ import annotations

import os
import shutil
import socket
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import httpx
import pytest
import uvicorn

from backend.core.config import Settings
from backend.db.migrate import upgrade
from backend.main import create_app
from phirl.demos.generate import generate_fastlift
from phirl.demos.hdf5 import write_dataset
from phirl.render.clips import RenderSpec, render_dataset

CHROMIUM = os.environ.get("PHIRL_CHROMIUM", "/usr/bin/chromium")
ADMIN = "phirl_browser-admin"


@dataclass
class LiveServer:
    """The server's base URL, the admin's client, and the seeded campaign and annotator."""

    url: str
    admin: httpx.Client
    campaign_id: int
    annotator_token: str
    annotator_id: int

    def as_annotator(self) -> httpx.Client:
        """An API client with the annotator's token."""
        return httpx.Client(base_url=self.url, headers={"Authorization": f"Bearer {self.annotator_token}"})


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture(scope="session")
def rendered(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """Two fast-task demos (10 segments each) and their clips at 96 px."""
    root = tmp_path_factory.mktemp("rendered")
    demos = root / "fl2.hdf5"
    write_dataset(demos, generate_fastlift("mh", 2, seed=0))
    render_dataset(demos, root / "clips", RenderSpec(size=96))
    return demos, root / "clips"


@pytest.fixture
def live_server(tmp_path: Path, rendered: tuple[Path, Path]) -> Iterator[LiveServer]:
    """A fresh SQLite database behind a real uvicorn; one progress campaign over one demo."""
    url = f"sqlite:///{tmp_path / 'phirl.db'}"
    upgrade(url)
    settings = Settings(data_dir=tmp_path / "data", database_url=url, admin_token=ADMIN)
    port = _free_port()
    server = uvicorn.Server(
        uvicorn.Config(create_app(settings), host="127.0.0.1", port=port, log_level="warning")
    )
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    base = f"http://127.0.0.1:{port}"
    for _ in range(100):
        if server.started:
            break
        time.sleep(0.05)
    demos, clips = rendered
    admin = httpx.Client(base_url=base, headers={"Authorization": f"Bearer {ADMIN}"}, timeout=30)
    ds = admin.post("/api/datasets", json={"path": str(demos), "name": "fl2"}).raise_for_status().json()
    admin.post(f"/api/datasets/{ds['id']}/clips", json={"dir": str(clips)}).raise_for_status()
    who = admin.post("/api/annotators", json={"name": "ann", "role": "annotator"}).raise_for_status().json()
    body = {"name": "Lift progress", "dataset_id": ds["id"], "demo_names": ["demo_0"], "members": [who["id"]]}
    camp = admin.post("/api/campaigns", json=body).raise_for_status().json()
    try:
        yield LiveServer(base, admin, camp["id"], who["token"], who["id"])
    finally:
        admin.close()
        server.should_exit = True
        thread.join(timeout=10)


@pytest.fixture(scope="session")
def browser() -> Iterator[object]:
    """Headless Debian Chromium through Playwright."""
    if not shutil.which(CHROMIUM) and not Path(CHROMIUM).exists():
        if os.environ.get("CI"):
            pytest.fail(f"Chromium not found at {CHROMIUM} (CI installs it: apt-get install chromium)")
        pytest.skip(f"Chromium not found at {CHROMIUM}")
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        b = p.chromium.launch(
            executable_path=CHROMIUM,
            headless=True,
            args=["--no-sandbox", "--disable-gpu", "--disable-background-networking"],
        )
        yield b
        b.close()


@pytest.fixture
def page(browser: object) -> Iterator[object]:
    """A fresh page at 1280x800."""
    context = browser.new_context(viewport={"width": 1280, "height": 800})  # type: ignore[attr-defined]
    pg = context.new_page()
    yield pg
    context.close()
