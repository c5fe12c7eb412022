"""Issue 17 (contract): the OpenAPI spec says what the service does (schemathesis's findings)."""

from __future__ import annotations

from datetime import datetime
from pathlib import Path

from fastapi.testclient import TestClient


def _times(value: object) -> list[str]:
    if isinstance(value, dict):
        return [
            t
            for k, v in value.items()
            for t in ([v] if (k == "at" or k.endswith("_at")) and isinstance(v, str) else _times(v))
        ]
    if isinstance(value, list):
        return [t for v in value for t in _times(v)]
    return []


def test_times_carry_their_zone_and_the_spec_documents_every_answer(
    client: TestClient, demo_file: Path
) -> None:
    ds = client.post("/api/datasets", json={"path": str(demo_file), "name": "c"}).json()
    camp = client.post("/api/campaigns", json={"name": "c", "dataset_id": ds["id"], "fraction": 0.2}).json()
    item = client.get("/api/queue/next", params={"campaign_id": camp["id"]}).json()
    label = client.post(
        "/api/labels/progress",
        json={"segment_id": item["segment"]["id"], "campaign_id": camp["id"], "value": 5},
    )
    job = client.post("/api/jobs", json={"kind": "render", "dataset_id": ds["id"], "size": 32}).json()
    answers = [
        client.get("/api/datasets").json(),
        client.get("/api/annotators").json(),
        client.get(f"/api/campaigns/{camp['id']}").json(),
        label.json(),
        client.get(f"/api/jobs/{job['id']}").json(),
    ]
    times = _times(answers)
    assert len(times) >= 5
    for t in times:  # was "2026-12-18T07:00:00.123" on SQLite: no zone
        assert datetime.fromisoformat(t).utcoffset() is not None, t

    spec = client.get("/openapi.json").json()
    for path, ops in spec["paths"].items():
        for method, op in ops.items():
            takes_input = bool(op.get("parameters") or op.get("requestBody"))
            assert {"401", "413", *(["422"] if takes_input else [])} <= set(op["responses"]), (method, path)
    export = spec["paths"]["/api/datasets/{dataset_id}/labels/export"]["get"]["responses"]["200"]["content"]
    assert {"application/json", "text/csv"} <= set(export)
    csv = client.get(f"/api/datasets/{ds['id']}/labels/export", params={"format": "csv"})
    assert csv.headers["content-type"].startswith("text/csv")
