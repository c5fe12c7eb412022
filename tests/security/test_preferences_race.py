"""Issue 17, 8: one answer per (pair, annotator), however many identical submits race.

Was: 16 concurrent identical submits without an Idempotency-Key stored 6 answers (7 on Postgres).
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import httpx
from fastapi.testclient import TestClient
from sqlalchemy import create_engine, func, select

from backend.db.models import PreferenceLabel
from tests.backend.conftest import add_user
from tests.security.conftest import Served


def test_sixteen_identical_submits_store_one_answer(
    served: Served, client: TestClient, demo_file: Path, db_url: str
) -> None:
    ds = client.post("/api/datasets", json={"path": str(demo_file), "name": "p"}).json()
    who, headers = add_user(client, "racer")
    body = {"name": "p", "dataset_id": ds["id"], "mode": "preference", "demo_names": ["demo_0", "demo_1"]}
    camp = client.post("/api/campaigns", json={**body, "members": [who], "pairs": 2}).json()
    pair = client.get("/api/queue/next-pair", params={"campaign_id": camp["id"]}, headers=headers).json()
    answer = {"pair_id": pair["pair_id"], "choice": "left"}

    def submit(_i: int) -> httpx.Response:
        with httpx.Client(base_url=f"http://{served.host}:{served.port}", headers=headers) as c:
            return c.post("/api/labels/preference", json=answer)

    with ThreadPoolExecutor(16) as pool:
        answers = list(pool.map(submit, range(16)))
    assert sorted(a.status_code for a in answers) == [201] + [409] * 15
    stored = next(a.json() for a in answers if a.status_code == 201)
    engine = create_engine(db_url)
    with engine.connect() as conn:
        live = conn.scalar(
            select(func.count()).select_from(PreferenceLabel).where(PreferenceLabel.deleted_at.is_(None))
        )
    engine.dispose()
    assert live == 1
    assert len(client.get(f"/api/campaigns/{camp['id']}/preferences").json()["pairs"]) == 1
    # undo makes room for a new answer (an edit), and for one only
    assert client.delete(f"/api/labels/preference/{stored['id']}", headers=headers).status_code == 200
    again = client.post("/api/labels/preference", json={**answer, "choice": "right"}, headers=headers)
    assert again.status_code == 201
    assert client.post("/api/labels/preference", json=answer, headers=headers).status_code == 409
    exported = client.get(f"/api/campaigns/{camp['id']}/preferences").json()["pairs"]
    assert len(exported) == 1
