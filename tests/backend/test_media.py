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


def test_demo_clip_and_campaign_labels_are_for_researchers(client: TestClient, tmp_path: Path) -> None:
    from phirl.demos.generate import generate_fastlift
    from phirl.demos.hdf5 import write_dataset
    from phirl.render.clips import RenderSpec, render_dataset

    demos = tmp_path / "fl1.hdf5"
    write_dataset(demos, generate_fastlift("better", 1, seed=0))
    render_dataset(demos, tmp_path / "clips", RenderSpec(size=32))
    ds = client.post("/api/datasets", json={"path": str(demos), "name": "one"}).json()
    demo = client.get(f"/api/datasets/{ds['id']}/demos").json()[0]
    assert client.get(f"/api/demos/{demo['id']}/clip").status_code == 404  # not linked yet
    client.post(f"/api/datasets/{ds['id']}/clips", json={"dir": str(tmp_path / "clips")}).raise_for_status()
    r = client.get(f"/api/demos/{demo['id']}/clip", headers={"Range": "bytes=0-99"})
    assert r.status_code == 206 and len(r.content) == 100 and r.headers["content-type"] == "video/mp4"
    assert client.get("/api/demos/999999/clip").status_code == 404
    who = client.post("/api/annotators", json={"name": "a", "role": "annotator"}).json()
    ann = {"Authorization": f"Bearer {who['token']}"}
    assert client.get(f"/api/demos/{demo['id']}/clip", headers=ann).status_code == 403
    camp = client.post(
        "/api/campaigns",
        json={"name": "c", "dataset_id": ds["id"], "fraction": 1.0, "members": [who["id"]]},
    ).json()
    # a member of a campaign over the demo may play it whole (the annotator's lead-in playback)
    assert client.get(f"/api/demos/{demo['id']}/clip", headers=ann).status_code == 200
    seg = client.get("/api/queue/next", params={"campaign_id": camp["id"]}, headers=ann).json()["segment"]
    body = {"segment_id": seg["id"], "campaign_id": camp["id"], "value": 55}
    assert client.post("/api/labels/progress", json=body, headers=ann).status_code == 201
    got = client.get(f"/api/campaigns/{camp['id']}/labels").json()
    assert [(x["segment_id"], x["value"]) for x in got] == [(seg["id"], 55.0)]
    assert client.get(f"/api/campaigns/{camp['id']}/labels", headers=ann).status_code == 403
