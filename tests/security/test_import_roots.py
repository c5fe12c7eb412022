"""Issue 17 (low): with PHIRL_IMPORT_ROOTS set, server paths outside them are refused alike,
whether or not they exist (no probing the disk), and the answer does not repeat the path."""

from __future__ import annotations

from pathlib import Path

from fastapi.testclient import TestClient

from backend.core.config import Settings
from backend.main import create_app
from tests.backend.conftest import ADMIN_TOKEN


def test_paths_outside_the_roots_are_refused_alike(
    settings: Settings, demo_file: Path, tmp_path: Path
) -> None:
    allowed = tmp_path / "shared"
    allowed.mkdir()
    inside = allowed / "fl.hdf5"
    inside.write_bytes(demo_file.read_bytes())
    (allowed / "sneaky.hdf5").symlink_to(demo_file)  # inside by name, outside in fact
    app = create_app(settings.model_copy(update={"import_roots": str(allowed)}))
    with TestClient(app) as client:
        client.headers["Authorization"] = f"Bearer {ADMIN_TOKEN}"
        answers = [
            client.post("/api/datasets", json={"path": p, "name": "x"})
            for p in (
                str(demo_file),
                "/etc/no-such-file.hdf5",
                str(allowed / "sneaky.hdf5"),
                f"{allowed}/../{demo_file.name}",
            )
        ]
        assert {a.status_code for a in answers} == {400}
        assert len({a.text for a in answers}) == 1 and str(demo_file) not in answers[0].text
        ok = client.post("/api/datasets", json={"path": str(inside), "name": "fl"})
        assert ok.status_code == 201, ok.text
        ds = ok.json()["id"]
        r = client.post(f"/api/datasets/{ds}/labels/import", json={"path": "/etc/passwd"})
        assert r.status_code == 400 and r.text == answers[0].text
        r = client.post(f"/api/datasets/{ds}/clips", json={"dir": "/etc"})
        assert r.status_code == 400 and r.text == answers[0].text
    app.state.engine.dispose()
