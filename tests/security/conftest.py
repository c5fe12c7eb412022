"""Fixtures of the security suite: the service fixtures, and the app behind a real uvicorn.

Refusals "before the body is read" can only be seen over a socket (an in-process client hands the
app the whole body at once), so those tests talk raw HTTP/1.1 to :func:`served`.
"""

from __future__ import annotations

import asyncio
import socket
import threading
import time
from collections.abc import Coroutine, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any, TypeVar

import pytest
import uvicorn
from fastapi import FastAPI

from tests.backend.conftest import client, db_url, demo_file, settings  # noqa: F401  (fixtures)
from tests.frontend.live import free_port

T = TypeVar("T")


def run_async(coro: Coroutine[Any, Any, T]) -> T:
    """``asyncio.run(coro)`` in a thread of its own.

    The browser tests' session-wide Playwright (sync API) keeps an event loop running in the main
    thread for the rest of the session, where ``asyncio.run`` refuses to start another.
    """
    box: list[Any] = []

    def run() -> None:
        try:
            box.append(("ok", asyncio.run(coro)))
        except BaseException as exc:  # handed back to the test's thread
            box.append(("error", exc))

    thread = threading.Thread(target=run)
    thread.start()
    thread.join()
    kind, value = box[0]
    if kind == "error":
        raise value
    return value  # type: ignore[no-any-return]


@dataclass
class Served:
    """A running server: where it listens."""

    host: str
    port: int

    def connect(self, timeout: float = 10.0) -> socket.socket:
        """A new TCP connection to it."""
        return socket.create_connection((self.host, self.port), timeout=timeout)


@contextmanager
def serve(app: FastAPI) -> Iterator[Served]:
    """``app`` on a free port in a thread, until the block ends."""
    port = free_port()
    # lifespan off: the app's start-up and shut-down belong to whoever built it (a TestClient)
    config = uvicorn.Config(app, host="127.0.0.1", port=port, log_level="warning", lifespan="off")
    server = uvicorn.Server(config)
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    end = time.monotonic() + 10
    while not server.started:
        if time.monotonic() > end:
            raise RuntimeError("uvicorn did not start within 10 s")
        time.sleep(0.02)
    try:
        yield Served("127.0.0.1", port)
    finally:
        server.should_exit = True
        thread.join(timeout=10)


@pytest.fixture
def served(client) -> Iterator[Served]:  # type: ignore[no-untyped-def]  # noqa: F811
    """The ``client`` fixture's app (same database and admin) behind a real uvicorn."""
    with serve(client.app) as s:
        yield s
