"""Issue 17 (low): a label import cannot put labels in another person's name (was: any account,
even "admin"); new names become import accounts, and the importer is recorded."""

from __future__ import annotations

from pathlib import Path

from fastapi.testclient import TestClient
from sqlalchemy import create_engine, select

from backend.db.models import Annotator, ProgressLabelEdit
from tests.backend.conftest import add_user

SEGMENTS = [{"start_step": 0, "end_step": 50, "start_progress": 0, "end_progress": 40}]


def test_imports_go_to_the_caller_or_a_new_import_account(
    client: TestClient, demo_file: Path, db_url: str
) -> None:
    ds = client.post("/api/datasets", json={"path": str(demo_file), "name": "a"}).json()["id"]
    researcher_id, researcher = add_user(client, "res", role="researcher")
    add_user(client, "alice")
    body = {"labels": {"demo_0": SEGMENTS}}
    for person in ("admin", "alice"):
        r = client.post(
            f"/api/datasets/{ds}/labels/import", json={**body, "annotator_name": person}, headers=researcher
        )
        assert r.status_code == 403 and "person's account" in r.json()["detail"], r.text
    r = client.post(
        f"/api/datasets/{ds}/labels/import", json={**body, "annotator_name": "ref-2024"}, headers=researcher
    )
    assert r.status_code == 201
    imported_to = r.json()["annotator_id"]
    # the same import account can take more (it has no token: no person behind it)
    r = client.post(
        f"/api/datasets/{ds}/labels/import",
        json={"labels": {"demo_1": SEGMENTS}, "annotator_name": "ref-2024"},
        headers=researcher,
    )
    assert r.status_code == 201 and r.json()["annotator_id"] == imported_to
    engine = create_engine(db_url)
    with engine.connect() as conn:
        by = set(conn.scalars(select(ProgressLabelEdit.by_id)))
        names = set(conn.scalars(select(Annotator.name)))
    engine.dispose()
    assert by == {researcher_id}  # every imported label's history says who imported it
    assert names == {"admin", "res", "alice", "ref-2024"}
    exported = client.get(f"/api/datasets/{ds}/labels/export", params={"format": "json"})
    assert exported.status_code == 200 and sorted(exported.json()) == ["demo_0", "demo_1"]
