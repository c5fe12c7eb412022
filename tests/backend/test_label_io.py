"""Reference-format import (with all its quirks) and export, JSON and CSV; imports are atomic."""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from tests.conftest import DATA, SHARED_REFERENCE


def _register(client: TestClient, path: Path) -> int:
    r = client.post("/api/datasets", json={"path": str(path), "name": "names200"})
    assert r.status_code == 201, r.text
    return int(r.json()["id"])


def _as_floats(payload: list[dict]) -> list[dict]:
    return [{k: float(v) for k, v in seg.items()} for seg in payload]


def _round_trip(client: TestClient, dataset_id: int, source: Path) -> None:
    r = client.post(
        f"/api/datasets/{dataset_id}/labels/import", json={"path": str(source), "annotator_name": "ref"}
    )
    assert r.status_code == 201, r.text
    files = sorted(source.glob("*.json")) if source.is_dir() else [source]
    originals = {f.stem: json.loads(f.read_text()) for f in files}
    assert r.json()["labels"] == sum(len(v) for v in originals.values())
    exported = client.get(
        f"/api/datasets/{dataset_id}/labels/export", params={"annotator_id": r.json()["annotator_id"]}
    ).json()
    assert set(exported) == set(originals)
    for name, payload in originals.items():
        assert exported[name] == _as_floats(payload), name


@pytest.mark.skipif(
    not SHARED_REFERENCE.is_dir(), reason="shared/reference-annotations is not beside the repo"
)
def test_lift_ph_reference_labels_round_trip(client: TestClient, lift_names_file: Path) -> None:
    _round_trip(client, _register(client, lift_names_file), SHARED_REFERENCE / "lift_ph")


def test_reference_quirks_round_trip(client: TestClient, lift_names_file: Path, tmp_path: Path) -> None:
    # The repo's copies of real files with the quirks: 6 / 10 / 11 segments, hand edits, decreases.
    src = tmp_path / "ref"
    src.mkdir()
    for f in DATA.glob("reference/lift_ph_demo_*.json"):
        (src / f.name.replace("lift_ph_", "")).write_text(f.read_text())
    _round_trip(client, _register(client, lift_names_file), src)


def test_import_is_all_or_nothing(client: TestClient, lift_names_file: Path) -> None:
    dataset_id = _register(client, lift_names_file)
    good = [{"start_step": 0, "end_step": 9, "start_progress": 0, "end_progress": 20}]
    # An unknown demo next to a good one: 422 naming it, and nothing stored.
    r = client.post(
        f"/api/datasets/{dataset_id}/labels/import", json={"labels": {"demo_1": good, "demo_999": good}}
    )
    assert r.status_code == 422 and "demo_999" in r.json()["detail"]
    # Frames past a demo's end, or progress out of range: 422, nothing stored.
    late = [{"start_step": 0, "end_step": 100, "start_progress": 0, "end_progress": 20}]
    r = client.post(
        f"/api/datasets/{dataset_id}/labels/import", json={"labels": {"demo_1": good, "demo_2": late}}
    )
    assert r.status_code == 422 and "last frame 99" in r.json()["detail"]
    high = [{"start_step": 0, "end_step": 9, "start_progress": 0, "end_progress": 120}]
    r = client.post(
        f"/api/datasets/{dataset_id}/labels/import", json={"labels": {"demo_1": good, "demo_2": high}}
    )
    assert r.status_code == 422 and "0-100" in r.json()["detail"]
    assert client.get(f"/api/datasets/{dataset_id}/labels/export").json() == {}
    r = client.post(f"/api/datasets/{dataset_id}/labels/import", json={"labels": {"demo_1": good}})
    assert r.status_code == 201 and r.json()["labels"] == 1


def test_csv_export(client: TestClient, lift_names_file: Path) -> None:
    dataset_id = _register(client, lift_names_file)
    segs = [
        {"start_step": 0, "end_step": 9, "start_progress": 0, "end_progress": 20},
        {"start_step": 9, "end_step": 19, "start_progress": 25, "end_progress": 40},
    ]
    client.post(
        f"/api/datasets/{dataset_id}/labels/import", json={"labels": {"demo_3": segs}, "source": "simulated"}
    )
    r = client.get(f"/api/datasets/{dataset_id}/labels/export", params={"format": "csv"})
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/csv")
    rows = list(csv.DictReader(io.StringIO(r.text)))
    assert [
        (x["demo"], x["start_step"], x["end_step"], x["start_progress"], x["end_progress"]) for x in rows
    ] == [
        ("demo_3", "0", "9", "0.0", "20.0"),
        ("demo_3", "9", "19", "25.0", "40.0"),
    ]
    assert {x["source"] for x in rows} == {"simulated"} and {x["annotator"] for x in rows} == {"admin"}
