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


SEG = {"start_step": 0, "end_step": 9, "start_progress": 0, "end_progress": 20}
#: The dataset's own first two segments of a 100-step demo (frames 0-10, 10-20): a campaign's.
GRID = {"start_step": 0, "end_step": 10, "start_progress": 0, "end_progress": 20}
GRID2 = {"start_step": 10, "end_step": 20, "start_progress": 20, "end_progress": 35}


def test_an_import_joins_a_campaign_and_a_repeat_adds_nothing(
    client: TestClient, lift_names_file: Path
) -> None:
    # issue 19, 10: imported labels belonged to no campaign (no job could use them); importing the
    # same file twice doubled them (253 -> 506)
    dataset_id = _register(client, lift_names_file)
    body = {"name": "c", "dataset_id": dataset_id, "demo_names": ["demo_1", "demo_2"], "members": []}
    campaign = client.post("/api/campaigns", json=body).json()["id"]
    labels = {"demo_1": [GRID, GRID2], "demo_2": [GRID]}
    payload = {"labels": labels, "annotator_name": "ref", "campaign_id": campaign}
    url = f"/api/datasets/{dataset_id}/labels/import"
    first = client.post(url, json=payload)
    assert first.status_code == 201, first.text
    assert first.json() | {"annotator_id": 0} == {
        "demos": 2,
        "labels": 3,
        "already": 0,
        "annotator_id": 0,
        "campaign_id": campaign,
    }
    again = client.post(url, json=payload).json()
    assert (again["labels"], again["already"]) == (0, 3)  # nothing doubled
    # a PHIRL job on the campaign now has labels to take (it was refused before the import)
    job = {"kind": "train", "algo": "phirl", "dataset_id": dataset_id, "campaign_id": campaign}
    assert client.post("/api/jobs", json=job).status_code == 202
    csv_rows = list(
        csv.DictReader(
            io.StringIO(
                client.get(
                    f"/api/datasets/{dataset_id}/labels/export",
                    params={"format": "csv", "campaign_id": campaign},
                ).text
            )
        )
    )
    assert len(csv_rows) == 3 and {r["campaign_id"] for r in csv_rows} == {str(campaign)}
    # a changed value is a conflict, named, and nothing of that import is stored
    changed = {"demo_1": [GRID | {"end_progress": 25}], "demo_2": [GRID]}
    r = client.post(url, json={**payload, "labels": changed})
    assert r.status_code == 422 and "already has 20 from 'ref'" in r.text and "the file says 25" in r.text
    # demos outside the campaign, and a campaign of another mode or unknown
    r = client.post(url, json={**payload, "labels": {"demo_2": [SEG]}})  # not the campaign's own
    assert r.status_code == 422 and "(frames 0-9) is not one of the campaign's segments" in r.text
    assert "0-10, 10-20" in r.text  # it names them
    r = client.post(url, json={**payload, "labels": {"demo_7": [GRID]}})
    assert r.status_code == 422 and "1 demos are not in campaign" in r.text and "demo_7" in r.text
    prefs = client.post("/api/campaigns", json={**body, "name": "p", "mode": "preference", "pairs": 1})
    r = client.post(url, json={**payload, "campaign_id": prefs.json()["id"]})
    assert r.status_code == 422 and "not a progress campaign" in r.text
    assert client.post(url, json={**payload, "campaign_id": 999}).status_code == 404
    exported = client.get(f"/api/datasets/{dataset_id}/labels/export").json()
    assert exported["demo_1"][0]["end_progress"] == 20.0 and len(exported["demo_1"]) == 2


def test_a_refused_import_lists_every_problem(
    client: TestClient, lift_names_file: Path, tmp_path: Path
) -> None:
    dataset_id = _register(client, lift_names_file)
    url = f"/api/datasets/{dataset_id}/labels/import"
    bad = {
        "demo_1": [SEG | {"end_progress": 120}, SEG | {"start_step": 9, "end_step": 5}],
        "demo_2": [SEG, SEG | {"start_step": 4, "end_step": 12}],  # overlaps the one before
        "demo_3": "not a list",
    }
    r = client.post(url, json={"labels": bad})
    detail = r.json()["detail"]
    assert r.status_code == 422 and detail.startswith("4 problems: ")
    for needle in (
        "'end_progress' must be within 0-100",
        "segment 1: steps must be whole",
        "overlap",
        "demo_3",
    ):
        assert needle in detail, needle
    # fits-the-dataset problems, all of them: unknown demos and frames past the end
    late = [SEG | {"start_step": 0, "end_step": 100}]
    r = client.post(url, json={"labels": {"demo_999": [SEG], "demo_1": late, "demo_2": late}})
    assert r.status_code == 422 and r.json()["detail"].startswith("3 problems")
    assert "demo_999" in r.text and "demo_1: segment 0 ends at frame 100" in r.text and "demo_2" in r.text
    # a folder: every bad file, not the first
    folder = tmp_path / "labels"
    folder.mkdir()
    (folder / "demo_1.json").write_text("{not json")
    (folder / "demo_2.json").write_text(json.dumps([SEG | {"end_progress": -1}]))
    r = client.post(url, json={"path": str(folder)})
    assert r.status_code == 422 and "demo_1.json: not valid JSON" in r.text and "demo_2.json" in r.text
    assert (
        client.get(f"/api/datasets/{dataset_id}/labels/export", params={"format": "csv"}).text.count("\n")
        == 1
    )
    # more problems than a message shows: the refusal still lists every one
    many = {f"demo_{i}": [SEG | {"end_progress": 101}] for i in range(30)}
    detail = client.post(url, json={"labels": many}).json()["detail"]
    assert detail.startswith("30 problems") and all(f"'demo_{i}'" in detail for i in range(30))


def test_the_reference_export_is_one_annotator_s_on_one_segmentation(
    client: TestClient, lift_names_file: Path
) -> None:
    # issue 19, 10: the whole-dataset export mixed annotators and campaigns into overlapping segments
    dataset_id = _register(client, lift_names_file)
    url = f"/api/datasets/{dataset_id}/labels/import"
    client.post(url, json={"labels": {"demo_1": [SEG]}, "annotator_name": "a"}).raise_for_status()
    b = client.post(url, json={"labels": {"demo_1": [SEG]}, "annotator_name": "b"}).json()["annotator_id"]
    export = f"/api/datasets/{dataset_id}/labels/export"
    r = client.get(export)
    assert r.status_code == 422 and "labels of 2 annotators" in r.text and "annotator_id" in r.text
    assert client.get(export, params={"annotator_id": b}).json() == {"demo_1": [_as_floats([SEG])[0]]}
    # one annotator, two segmentations of demo_1 (no campaign, and a campaign with other boundaries)
    body = {"name": "c", "dataset_id": dataset_id, "demo_names": ["demo_1"], "members": []}
    campaign = client.post("/api/campaigns", json=body).json()["id"]
    into = {"labels": {"demo_1": [GRID]}, "annotator_name": "b", "campaign_id": campaign}
    client.post(url, json=into).raise_for_status()
    r = client.get(export, params={"annotator_id": b})
    assert (
        r.status_code == 422
        and "demo_1: labels on overlapping segments" in r.text
        and "campaign_id" in r.text
    )
    only = client.get(export, params={"annotator_id": b, "campaign_id": campaign}).json()
    assert only == {"demo_1": _as_floats([GRID])}
    loose = client.get(export, params={"annotator_id": b, "campaign_id": 0}).json()  # in no campaign
    assert loose == {"demo_1": _as_floats([SEG])}
