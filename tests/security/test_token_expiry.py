"""Issue 17 (low): tokens may expire; an expired one signs in nowhere (routes, guard, label writer)."""

from __future__ import annotations

from datetime import timedelta
from pathlib import Path

from fastapi.testclient import TestClient
from sqlalchemy import create_engine, update

from backend.db.models import Token, utcnow
from tests.backend.conftest import add_user


def test_an_expired_token_signs_in_nowhere(client: TestClient, demo_file: Path, db_url: str) -> None:
    ds = client.post("/api/datasets", json={"path": str(demo_file), "name": "t"}).json()["id"]
    who, _old = add_user(client, "temp")
    made = client.post(f"/api/annotators/{who}/tokens", json={"expires_in_days": 1})
    assert made.status_code == 201 and made.json()["expires_at"] is not None
    headers = {"Authorization": f"Bearer {made.json()['token']}"}
    camp = client.post(
        "/api/campaigns", json={"name": "t", "dataset_id": ds, "fraction": 0.2, "members": [who]}
    ).json()
    assert client.get("/api/me", headers=headers).status_code == 200
    item = client.get("/api/queue/next", params={"campaign_id": camp["id"]}, headers=headers).json()
    body = {"segment_id": item["segment"]["id"], "campaign_id": camp["id"], "value": 10.0}
    assert client.post("/api/labels/progress", json=body, headers=headers).status_code == 201
    assert client.post(f"/api/annotators/{who}/tokens", json={"expires_in_days": 0}).status_code == 422

    engine = create_engine(db_url)
    with engine.begin() as conn:  # time passes
        conn.execute(
            update(Token)
            .where(Token.expires_at.is_not(None))
            .values(expires_at=utcnow() - timedelta(seconds=1))
        )
    engine.dispose()
    assert client.get("/api/me", headers=headers).status_code == 401
    body["segment_id"] = client.get(f"/api/demos/{item['segment']['demo_id']}/segments").json()[1]["id"]
    assert client.post("/api/labels/progress", json=body, headers=headers).status_code == 401
    assert (
        client.post("/api/jobs", json={"kind": "render", "dataset_id": ds}, headers=headers).status_code
        == 401
    )
    assert client.get("/api/me", headers=_old).status_code == 200  # the account's other token still works
