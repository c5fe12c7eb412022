"""Issue 17 (low): a clips manifest cannot link files outside its folder (refused at link time)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from tests.backend.test_media import _fake_render


@pytest.mark.parametrize("how", ["dotdot", "absolute", "symlink", "symlinked-dir"])
def test_a_manifest_pointing_outside_its_folder_links_nothing(
    client: TestClient, demo_file: Path, tmp_path: Path, how: str
) -> None:
    ds = client.post("/api/datasets", json={"path": str(demo_file), "name": "c"}).json()
    demos = client.get(f"/api/datasets/{ds['id']}/demos").json()[:1]
    segments_of = {d["name"]: client.get(f"/api/demos/{d['id']}/segments").json() for d in demos}
    out = tmp_path / "clips"
    _fake_render(out, demos, segments_of)
    secret = tmp_path / "secret.mp4"
    secret.write_bytes(b"not yours")
    manifest = json.loads((out / "manifest.json").read_text())
    first = manifest["demos"][demos[0]["name"]]["segments"][0]
    if how == "dotdot":
        first["clip"] = "../secret.mp4"
    elif how == "absolute":
        first["clip"] = str(secret)
    elif how == "symlink":
        (out / "link.mp4").symlink_to(secret)
        first["clip"] = "link.mp4"
    else:
        (out / "elsewhere").symlink_to(tmp_path, target_is_directory=True)
        first["clip"] = "elsewhere/secret.mp4"
    (out / "manifest.json").write_text(json.dumps(manifest))
    r = client.post(f"/api/datasets/{ds['id']}/clips", json={"dir": str(out)})
    assert r.status_code == 400, r.text
    seg = segments_of[demos[0]["name"]][0]["id"]
    assert client.get(f"/api/segments/{seg}/clip").status_code == 404  # nothing linked
