"""Issue 17 (low): inputs that were 500s are 400/422s that say what is wrong, nothing stored."""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np
import pytest
from fastapi.testclient import TestClient


def _variant(demo_file: Path, out: Path, change) -> Path:  # type: ignore[no-untyped-def]
    out.write_bytes(demo_file.read_bytes())
    with h5py.File(out, "a") as f:
        change(f)
    return out


def _obs_as_dataset(f: h5py.File) -> None:
    del f["data/demo_0/obs"]
    f["data/demo_0/obs"] = np.zeros((5, 3))


def _scalar_actions(f: h5py.File) -> None:
    del f["data/demo_0/actions"]
    f["data/demo_0/actions"] = 3.0


@pytest.mark.parametrize(
    ("change", "says"),
    [
        (lambda f: f["data"].attrs.__setitem__("env_args", "[1, 2]"), "JSON object"),
        (
            lambda f: f["data"].attrs.__setitem__("env_args", json.dumps({"env_name": "x", "env_kwargs": 5})),
            "JSON object",
        ),
        (_obs_as_dataset, "obs: an array where a group"),
        (_scalar_actions, "actions: a 2-d numeric array"),
    ],
)
def test_malformed_dataset_files_are_400s(
    client: TestClient, demo_file: Path, tmp_path: Path, change, says: str
) -> None:  # type: ignore[no-untyped-def]
    path = _variant(demo_file, tmp_path / "odd.hdf5", change)
    r = client.post("/api/datasets", json={"path": str(path), "name": "odd"})
    assert r.status_code == 400 and says in r.json()["detail"], r.text
    assert client.get("/api/datasets").json() == []


def test_label_imports_with_odd_numbers_or_bytes_are_422s(
    client: TestClient, demo_file: Path, tmp_path: Path
) -> None:
    ds = client.post("/api/datasets", json={"path": str(demo_file), "name": "l"}).json()["id"]
    seg = {"start_step": 0, "end_step": int("9" * 4000), "start_progress": 0, "end_progress": 10}
    r = client.post(
        f"/api/datasets/{ds}/labels/import",
        content=json.dumps({"labels": {"demo_0": [seg]}}),
        headers={"Content-Type": "application/json"},
    )
    assert r.status_code == 422 and "end_step" in r.text and len(r.text) < 1000, r.text[:300]
    seg["end_step"] = 2**40  # past what a database INTEGER holds
    r = client.post(f"/api/datasets/{ds}/labels/import", json={"labels": {"demo_0": [seg]}})
    assert r.status_code == 422 and "end_step" in r.text
    bad = tmp_path / "demo_0.json"
    bad.write_bytes(b'[{"start_step": 0, "end_step": 5, "start_progress": 0, "end_progress": 9\xff}]')
    r = client.post(f"/api/datasets/{ds}/labels/import", json={"path": str(bad)})
    assert r.status_code == 422 and "UTF-8" in r.json()["detail"], r.text
    assert client.get(f"/api/datasets/{ds}/labels/export", params={"format": "json"}).json() in (
        {},
        [],
        {"demos": {}},
    )


@pytest.mark.parametrize("name", ["a\x00b", "tab\there", "bell\x07"])
def test_names_with_control_characters_are_422s(client: TestClient, demo_file: Path, name: str) -> None:
    # NUL in a name was a 500 on Postgres (text cannot hold it)
    assert client.post("/api/annotators", json={"name": name, "role": "annotator"}).status_code == 422
    assert client.post("/api/datasets", json={"path": str(demo_file), "name": name}).status_code == 422
    ds = client.post("/api/datasets", json={"path": str(demo_file), "name": "fine"}).json()["id"]
    r = client.post("/api/campaigns", json={"name": name, "dataset_id": ds, "fraction": 0.5})
    assert r.status_code == 422
    assert [a["name"] for a in client.get("/api/annotators").json()] == ["admin"]
