"""Preference campaigns: seeded pairs, the pair queue, answers (idempotent), undo, export."""

from __future__ import annotations

import json
from pathlib import Path

from fastapi.testclient import TestClient

from phirl.labels.preferences import read_preferences
from tests.backend.conftest import add_user


def test_preference_campaign_flow(client: TestClient, demo_file: Path, tmp_path: Path) -> None:
    ds = client.post("/api/datasets", json={"path": str(demo_file), "name": "p"}).json()
    (i1, h1), (i2, h2) = add_user(client, "p1"), add_user(client, "p2")
    body = {
        "name": "pref",
        "dataset_id": ds["id"],
        "mode": "preference",
        "fraction": 0.25,
        "pairs": 3,
        "k": 1,
        "members": [i1, i2],
    }
    camp = client.post("/api/campaigns", json=body).json()
    q = {"campaign_id": camp["id"]}
    assert client.get("/api/queue/next", params=q, headers=h1).status_code == 409  # not a progress campaign
    item = client.get("/api/queue/next-pair", params=q, headers=h1).json()
    assert item["remaining"] == 3 and item["left"]["id"] != item["right"]["id"]
    key = {"Idempotency-Key": "p-1"}
    a = client.post(
        "/api/labels/preference", json={"pair_id": item["pair_id"], "choice": "left"}, headers={**h1, **key}
    )
    b = client.post(
        "/api/labels/preference", json={"pair_id": item["pair_id"], "choice": "right"}, headers={**h1, **key}
    )
    assert a.status_code == b.status_code == 201 and a.json() == b.json()
    again = {"pair_id": item["pair_id"], "choice": "equal"}
    assert client.post("/api/labels/preference", json=again, headers=h1).status_code == 409
    assert (
        client.post("/api/labels/preference", json={**again, "choice": "both"}, headers=h1).status_code == 422
    )
    # k = 1: the answered pair is not offered to the second annotator.
    nxt = client.get("/api/queue/next-pair", params=q, headers=h2).json()
    assert nxt["pair_id"] != item["pair_id"] and nxt["remaining"] == 2
    _, outsider = add_user(client, "p3")
    assert client.post("/api/labels/preference", json=again, headers=outsider).status_code == 403
    assert client.delete(f"/api/labels/preference/{a.json()['id']}", headers=h2).status_code == 403
    exported = client.get(f"/api/campaigns/{camp['id']}/preferences").json()
    out = tmp_path / "prefs.json"
    out.write_text(json.dumps(exported))
    labels = read_preferences(out)
    assert [lab.label for lab in labels] == ["left"] and labels[0].annotator == "p1"
    assert labels[0].left.end_step > labels[0].left.start_step
    # Undo: the pair comes back to the queue.
    assert client.delete(f"/api/labels/preference/{a.json()['id']}", headers=h1).status_code == 200
    assert client.get("/api/queue/next-pair", params=q, headers=h2).json()["remaining"] == 3


def test_a_skipped_pair_goes_to_someone_else_and_answers_list_newest_first(
    client: TestClient, demo_file: Path
) -> None:
    ds = client.post("/api/datasets", json={"path": str(demo_file), "name": "s"}).json()
    (i1, h1), (i2, h2) = add_user(client, "s1"), add_user(client, "s2")
    body = {"name": "pref", "dataset_id": ds["id"], "mode": "preference", "fraction": 0.25, "pairs": 2}
    camp = client.post("/api/campaigns", json={**body, "k": 1, "members": [i1, i2]}).json()
    q = {"campaign_id": camp["id"]}
    first = client.get("/api/queue/next-pair", params=q, headers=h1).json()
    assert first["left_demo"]["name"] and first["left_of"] == 10 and first["right_of"] == 10
    skip = {"pair_id": first["pair_id"], "choice": "skip"}
    assert client.post("/api/labels/preference", json=skip, headers=h1).status_code == 201
    # the skipper moves on; the other annotator still gets the pair (k = 1 is not used up)
    assert client.get("/api/queue/next-pair", params=q, headers=h1).json()["pair_id"] != first["pair_id"]
    theirs = client.get("/api/queue/next-pair", params=q, headers=h2).json()
    assert theirs["pair_id"] == first["pair_id"] and theirs["remaining"] == 2
    answer = {"pair_id": first["pair_id"], "choice": "left"}
    assert client.post("/api/labels/preference", json=answer, headers=h2).status_code == 201
    assert client.get("/api/queue/next-pair", params=q, headers=h2).json()["pair_id"] != first["pair_id"]
    # one's own answers, newest first (what the app's undo takes back)
    other = client.get("/api/queue/next-pair", params=q, headers=h1).json()
    left = {"pair_id": other["pair_id"], "choice": "right"}
    assert client.post("/api/labels/preference", json=left, headers=h1).status_code == 201
    mine = client.get("/api/labels/preference", params={**q, "limit": 1}, headers=h1).json()
    assert [(m["pair_id"], m["choice"]) for m in mine] == [(other["pair_id"], "right")]
    both = client.get("/api/labels/preference", params=q, headers=h1).json()
    assert [m["choice"] for m in both] == ["right", "skip"]
    assert client.delete(f"/api/labels/preference/{mine[0]['id']}", headers=h1).status_code == 200
    left_now = client.get("/api/labels/preference", params=q, headers=h1).json()
    assert [m["choice"] for m in left_now] == ["skip"]
    _outsider, h3 = add_user(client, "s3")
    assert client.get("/api/labels/preference", params=q, headers=h3).status_code == 403


def test_a_preference_campaign_s_coverage_counts_answers_up_to_k(client: TestClient, demo_file: Path) -> None:
    # issue 19, 12: preference campaigns showed no coverage
    ds = client.post("/api/datasets", json={"path": str(demo_file), "name": "cov"}).json()
    (i1, h1), (i2, h2) = add_user(client, "c1"), add_user(client, "c2")
    body = {"name": "pc", "dataset_id": ds["id"], "mode": "preference", "fraction": 0.5, "pairs": 4, "k": 2}
    camp = client.post("/api/campaigns", json={**body, "members": [i1, i2]}).json()
    q = {"campaign_id": camp["id"]}
    assert client.get(f"/api/campaigns/{camp['id']}/coverage").json() == {
        "labelled": 0,
        "wanted": 8,
        "fraction": 0.0,
    }
    first = client.get("/api/queue/next-pair", params=q, headers=h1).json()
    for head, choice in ((h1, "left"), (h2, "right")):
        answer = {"pair_id": first["pair_id"], "choice": choice}
        assert client.post("/api/labels/preference", json=answer, headers=head).status_code == 201
    skipped = client.get("/api/queue/next-pair", params=q, headers=h1).json()
    skip = {"pair_id": skipped["pair_id"], "choice": "skip"}
    assert client.post("/api/labels/preference", json=skip, headers=h1).status_code == 201
    got = client.get(f"/api/campaigns/{camp['id']}/coverage").json()
    assert got == {"labelled": 2, "wanted": 8, "fraction": 0.25}  # the skip counts for nothing
    progress = client.post(
        "/api/campaigns", json={"name": "pp", "dataset_id": ds["id"], "fraction": 1 / 12, "members": [i1]}
    ).json()
    assert client.get(f"/api/campaigns/{progress['id']}/coverage").json()["wanted"] == 10
    assert client.get(f"/api/campaigns/{camp['id']}/coverage", headers=h1).status_code == 403
