"""Issue 17 (low): concurrent edits of one label each record the value they replaced.

Was: 16 concurrent PATCHes of one label, 15 history entries with the same old value.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import httpx
from fastapi.testclient import TestClient

from tests.backend.conftest import add_user
from tests.security.conftest import Served


def test_sixteen_concurrent_edits_form_one_chain(served: Served, client: TestClient, demo_file: Path) -> None:
    ds = client.post("/api/datasets", json={"path": str(demo_file), "name": "e"}).json()
    who, headers = add_user(client, "editor")
    camp = client.post(
        "/api/campaigns", json={"name": "e", "dataset_id": ds["id"], "fraction": 0.2, "members": [who]}
    ).json()
    item = client.get("/api/queue/next", params={"campaign_id": camp["id"]}, headers=headers).json()
    body = {"segment_id": item["segment"]["id"], "campaign_id": camp["id"], "value": 0.0}
    label = client.post("/api/labels/progress", json=body, headers=headers).json()

    def edit(value: int) -> int:
        with httpx.Client(base_url=f"http://{served.host}:{served.port}", headers=headers) as c:
            return c.patch(f"/api/labels/progress/{label['id']}", json={"value": float(value)}).status_code

    with ThreadPoolExecutor(16) as pool:
        codes = list(pool.map(edit, range(1, 17)))
    assert codes == [200] * 16
    history = client.get(f"/api/labels/progress/{label['id']}", headers=headers).json()["history"]
    edits = [h for h in history if h["action"] == "edited"]
    assert len(edits) == 16
    # a chain: each edit replaced the value the previous one set, starting from 0
    olds = [e["old_value"] for e in edits]
    news = [e["new_value"] for e in edits]
    assert olds[0] == 0.0 and olds[1:] == news[:-1]
    assert sorted(news) == [float(v) for v in range(1, 17)]
    assert client.get(f"/api/labels/progress/{label['id']}", headers=headers).json()["value"] == news[-1]
