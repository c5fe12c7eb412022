"""Clips and posters: linking a rendered folder, serving by id with range requests."""

from __future__ import annotations

import json
from pathlib import Path

from fastapi.testclient import TestClient


def _fake_render(out: Path, demos: list[dict], segments_of: dict[str, list[dict]]) -> None:
    """A folder shaped like `phirl demos render` output (bytes stand in for video)."""
    manifest = {"demos": {}}
    for demo in demos:
        segs = []
        for i, s in enumerate(segments_of[demo["name"]]):
            (out / demo["name"]).mkdir(parents=True, exist_ok=True)
            clip, poster = f"{demo['name']}/seg_{i:02d}.mp4", f"{demo['name']}/seg_{i:02d}.jpg"
            (out / clip).write_bytes(bytes(range(256)) * 4)
            (out / poster).write_bytes(b"\xff\xd8jpeg")
            segs.append(
                {"start_frame": s["start_frame"], "end_frame": s["end_frame"], "clip": clip, "poster": poster}
            )
        manifest["demos"][demo["name"]] = {"frames": demo["length"], "segments": segs}
    (out / "manifest.json").write_text(json.dumps(manifest))


def test_clips_are_served_by_id_with_ranges(client: TestClient, demo_file: Path, tmp_path: Path) -> None:
    ds = client.post("/api/datasets", json={"path": str(demo_file), "name": "m"}).json()
    demos = client.get(f"/api/datasets/{ds['id']}/demos").json()[:2]
    segments_of = {d["name"]: client.get(f"/api/demos/{d['id']}/segments").json() for d in demos}
    seg = segments_of[demos[0]["name"]][0]["id"]
    assert client.get(f"/api/segments/{seg}/clip").status_code == 404  # not rendered yet
    out = tmp_path / "clips"
    _fake_render(out, demos, segments_of)
    r = client.post(f"/api/datasets/{ds['id']}/clips", json={"dir": str(out)})
    assert r.status_code == 200 and r.json() == {"linked": 20}
    full = client.get(f"/api/segments/{seg}/clip")
    assert full.status_code == 200 and full.headers["content-type"] == "video/mp4"
    assert full.headers["accept-ranges"] == "bytes" and "max-age" in full.headers["cache-control"]
    assert len(full.content) == 1024 and "etag" in full.headers
    part = client.get(f"/api/segments/{seg}/clip", headers={"Range": "bytes=100-199"})
    assert part.status_code == 206 and part.content == (bytes(range(256)) * 4)[100:200]
    assert part.headers["content-range"] == "bytes 100-199/1024"
    poster = client.get(f"/api/segments/{seg}/poster")
    assert poster.status_code == 200 and poster.headers["content-type"] == "image/jpeg"
    assert client.get("/api/segments/999999/clip").status_code == 404
    # A manifest whose files are missing is refused and links nothing new.
    (out / demos[1]["name"] / "seg_03.mp4").unlink()
    r = client.post(f"/api/datasets/{ds['id']}/clips", json={"dir": str(out)})
    assert r.status_code == 400 and "missing file" in r.json()["detail"]
    assert client.post(f"/api/datasets/{ds['id']}/clips", json={"dir": str(tmp_path)}).status_code == 400
