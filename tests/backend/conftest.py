"""Service fixtures: a migrated database (SQLite file, or a fresh Postgres schema), the app, clients.

Every API test runs twice, against SQLite and against the machine's Postgres (marker
``postgres``). Without a reachable Postgres those runs skip locally and fail under ``CI=true``.
"""

from __future__ import annotations

import os
import uuid
from collections.abc import Iterator
from pathlib import Path

import pytest
from fastapi.testclient import TestClient
from sqlalchemy import create_engine, text

from backend.core.config import Settings
from backend.db.migrate import upgrade
from backend.main import create_app
from phirl.demos.generate import generate_fastlift
from phirl.demos.hdf5 import write_dataset

POSTGRES = os.environ.get("PHIRL_TEST_POSTGRES", "postgresql+psycopg://postgres@127.0.0.1:5432/test")
ADMIN_TOKEN = "phirl_test-admin-token"


def postgres_schema_url() -> Iterator[str]:
    """A fresh schema on the machine's Postgres (dropped afterwards); skips locally without one."""
    schema = f"t_{uuid.uuid4().hex[:12]}"
    engine = create_engine(POSTGRES)
    try:
        with engine.begin() as conn:
            conn.execute(text(f'CREATE SCHEMA "{schema}"'))
    except Exception as exc:
        engine.dispose()
        if os.environ.get("CI"):
            raise
        pytest.skip(f"Postgres not reachable at {POSTGRES}: {exc}")
    try:
        yield f"{POSTGRES}?options=-csearch_path%3D{schema}"
    finally:
        with engine.begin() as conn:
            conn.execute(text(f'DROP SCHEMA "{schema}" CASCADE'))
        engine.dispose()


@pytest.fixture(params=["sqlite", pytest.param("postgres", marks=pytest.mark.postgres)])
def db_url(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[str]:
    """An empty database URL of each kind."""
    if request.param == "sqlite":
        yield f"sqlite:///{tmp_path / 'phirl.db'}"
    else:
        yield from postgres_schema_url()


@pytest.fixture
def settings(db_url: str, tmp_path: Path) -> Settings:
    """Settings on a migrated database with a bootstrap admin token."""
    upgrade(db_url)
    return Settings(data_dir=tmp_path / "data", database_url=db_url, admin_token=ADMIN_TOKEN, max_upload_mb=1)


@pytest.fixture
def client(settings: Settings) -> Iterator[TestClient]:
    """An httpx-based client of the app, authenticated as the bootstrap admin."""
    app = create_app(settings)
    with TestClient(app) as c:
        c.headers["Authorization"] = f"Bearer {ADMIN_TOKEN}"
        yield c
    app.state.engine.dispose()


@pytest.fixture(scope="session")
def demo_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A small fastlift dataset: 12 mixed-skill demos of 100 steps (names demo_0..demo_11)."""
    path = tmp_path_factory.mktemp("datasets") / "fl12.hdf5"
    write_dataset(path, generate_fastlift("mh", 12, seed=0, full_horizon=True))
    return path


@pytest.fixture(scope="session")
def lift_names_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A dataset with demo_0..demo_199 (100 steps each), to take robomimic Lift-PH label names."""
    path = tmp_path_factory.mktemp("datasets") / "names200.hdf5"
    write_dataset(path, generate_fastlift("ph", 200, seed=0, full_horizon=True))
    return path


def add_user(client: TestClient, name: str, role: str = "annotator") -> tuple[int, dict[str, str]]:
    """Create an account as admin; returns its id and auth headers."""
    r = client.post("/api/annotators", json={"name": name, "role": role})
    assert r.status_code == 201, r.text
    return r.json()["id"], {"Authorization": f"Bearer {r.json()['token']}"}
