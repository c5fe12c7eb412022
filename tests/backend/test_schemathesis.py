"""Property-based run over the OpenAPI spec (schemathesis): no input may produce a 5xx.

Runs against SQLite with a registered dataset, a campaign and a label, so that generated ids
hit real rows as well as missing ones. Authenticated as the admin (every route reachable).
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
import schemathesis
from hypothesis import HealthCheck, given, settings

from backend.core.config import Settings
from backend.db.migrate import upgrade
from backend.main import create_app
from tests.backend.conftest import ADMIN_TOKEN


@pytest.fixture(scope="module")
def api_schema(
    tmp_path_factory: pytest.TempPathFactory, demo_file: Path
) -> Iterator[schemathesis.BaseSchema]:
    root = tmp_path_factory.mktemp("schemathesis")
    url = f"sqlite:///{root / 'phirl.db'}"
    upgrade(url)
    app = create_app(Settings(data_dir=root / "data", database_url=url, admin_token=ADMIN_TOKEN))
    from fastapi.testclient import TestClient

    with TestClient(app) as c:
        c.headers["Authorization"] = f"Bearer {ADMIN_TOKEN}"
        ds = c.post("/api/datasets", json={"path": str(demo_file), "name": "s"}).json()
        camp = c.post("/api/campaigns", json={"name": "c", "dataset_id": ds["id"], "fraction": 0.5}).json()
        seg = c.get("/api/queue/next", params={"campaign_id": camp["id"]}).json()["segment"]["id"]
        c.post("/api/labels/progress", json={"segment_id": seg, "campaign_id": camp["id"], "value": 10})
    schema = schemathesis.openapi.from_asgi("/openapi.json", app)
    yield schema
    app.state.engine.dispose()


def test_no_server_errors(api_schema: schemathesis.BaseSchema) -> None:
    headers = {"Authorization": f"Bearer {ADMIN_TOKEN}"}
    server_errors: list[str] = []
    operations = 0
    for result in api_schema.get_all_operations():
        operation = result.ok()
        operations += 1

        @given(case=operation.as_strategy())
        @settings(max_examples=25, deadline=None, suppress_health_check=list(HealthCheck), database=None)
        def run(case: schemathesis.Case) -> None:
            try:
                response = case.call(headers=headers)
            except Exception as exc:  # the ASGI transport re-raises server errors
                server_errors.append(
                    f"{case.method} {case.formatted_path}: {type(exc).__name__}: {exc}"[:300]
                )
                return
            if response.status_code >= 500:
                server_errors.append(f"{case.method} {case.formatted_path} -> {response.status_code}")

        run()
    assert operations >= 15
    assert not server_errors, server_errors[:10]
