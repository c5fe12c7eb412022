"""Issue 17 (low): lists are paged (limit, the X-Next-After cursor) instead of served whole."""

from __future__ import annotations

from pathlib import Path

from fastapi.testclient import TestClient

from backend.api.deps import PAGE_MAX


def test_lists_are_paged_with_a_cursor(client: TestClient, demo_file: Path) -> None:
    ds = client.post("/api/datasets", json={"path": str(demo_file), "name": "p"}).json()["id"]
    seen, after, pages = [], None, 0
    while True:
        params = {"limit": 5, **({"after": after} if after is not None else {})}
        r = client.get(f"/api/datasets/{ds}/demos", params=params)
        assert r.status_code == 200 and len(r.json()) <= 5
        seen += [d["name"] for d in r.json()]
        pages += 1
        after = r.headers.get("x-next-after")
        if after is None:
            break
    assert pages == 3 and len(seen) == len(set(seen)) == 12
    assert [d["name"] for d in client.get(f"/api/datasets/{ds}/demos").json()] == seen  # one page by default

    # newest-first lists page backwards
    spec = {"kind": "render", "dataset_id": ds, "size": 32}
    ids = [client.post("/api/jobs", json=spec).json()["id"] for _ in range(3)]
    first = client.get("/api/jobs", params={"limit": 2})
    assert [j["id"] for j in first.json()] == ids[::-1][:2]
    rest = client.get("/api/jobs", params={"limit": 2, "after": first.headers["x-next-after"]})
    assert [j["id"] for j in rest.json()] == [ids[0]] and "x-next-after" not in rest.headers
    assert client.get("/api/jobs", params={"limit": PAGE_MAX + 1}).status_code == 422
    assert client.get("/api/jobs", params={"after": -1}).status_code == 422
