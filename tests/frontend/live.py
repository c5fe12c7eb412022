"""A live phirl server for browser tests and the latency benchmark: real uvicorn in a thread on
a fresh SQLite database, seeded with rendered fast-task demos, a progress campaign and an annotator.
"""

from __future__ import annotations

import socket
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import httpx
import uvicorn

from backend.core.config import Settings
from backend.db.migrate import upgrade
from backend.main import create_app
from phirl.demos.generate import generate_fastlift
from phirl.demos.hdf5 import write_dataset
from phirl.render.clips import RenderSpec, render_dataset

ADMIN = "phirl_browser-admin"
#: Debian's Chromium and the flags it needs in containers.
CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking"]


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

    def label_one(self, value: float = 40.0) -> None:
        """The annotator labels the seeded campaign's next segment (a job needs labels to take)."""
        with self.as_annotator() as client:
            item = client.get("/api/queue/next", params={"campaign_id": self.campaign_id}).json()
            body = {"segment_id": item["segment"]["id"], "campaign_id": self.campaign_id, "value": value}
            client.post("/api/labels/progress", json=body).raise_for_status()


def free_port() -> int:
    """A TCP port nobody listens on now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def render_demos(root: Path, num: int = 2, size: int = 96) -> tuple[Path, Path]:
    """``num`` fast-task demos (10 segments each) and their clips under ``root``."""
    demos = root / f"fl{num}.hdf5"
    write_dataset(demos, generate_fastlift("mh", num, seed=0))
    render_dataset(demos, root / "clips", RenderSpec(size=size))
    return demos, root / "clips"


@contextmanager
def live_server(root: Path, demos: Path, clips: Path, campaign_demos: list[str]) -> Iterator[LiveServer]:
    """Serve a fresh database under ``root``; one progress campaign over ``campaign_demos``."""
    url = f"sqlite:///{root / 'phirl.db'}"
    upgrade(url)
    settings = Settings(data_dir=root / "data", database_url=url, admin_token=ADMIN)
    port = free_port()
    server = uvicorn.Server(
        uvicorn.Config(create_app(settings), host="127.0.0.1", port=port, log_level="warning")
    )
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    base = f"http://127.0.0.1:{port}"
    for _ in range(200):
        if server.started:
            break
        time.sleep(0.05)
    if not server.started:
        raise RuntimeError(f"uvicorn did not start on port {port} within 10 s")
    admin = httpx.Client(base_url=base, headers={"Authorization": f"Bearer {ADMIN}"}, timeout=30)
    try:
        ds = (
            admin.post("/api/datasets", json={"path": str(demos), "name": demos.stem})
            .raise_for_status()
            .json()
        )
        admin.post(f"/api/datasets/{ds['id']}/clips", json={"dir": str(clips)}).raise_for_status()
        who = (
            admin.post("/api/annotators", json={"name": "ann", "role": "annotator"}).raise_for_status().json()
        )
        body = {
            "name": "Lift progress",
            "dataset_id": ds["id"],
            "demo_names": campaign_demos,
            "members": [who["id"]],
        }
        camp = admin.post("/api/campaigns", json=body).raise_for_status().json()
        yield LiveServer(base, admin, camp["id"], who["token"], who["id"])
    finally:
        admin.close()
        server.should_exit = True
        thread.join(timeout=10)


def tab_through(page: object, limit: int = 120) -> list[tuple[str, str]]:
    """Press Tab from the top of the page until focus leaves it: (name, outline style) per stop.

    The name is the focused element's aria-label, form name or text.
    """
    page.locator(".brand").click()  # type: ignore[attr-defined]  # the sequential-focus start
    stops = []
    for _ in range(limit):
        page.keyboard.press("Tab")  # type: ignore[attr-defined]
        focused = page.evaluate(  # type: ignore[attr-defined]
            "(e => e === document.body ? null : [e.getAttribute('aria-label') || e.name || "
            "e.textContent.trim().slice(0, 30), getComputedStyle(e).outlineStyle])(document.activeElement)"
        )
        if focused is None:
            break
        stops.append((focused[0], focused[1]))
    return stops
