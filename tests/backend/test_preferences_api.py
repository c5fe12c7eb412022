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


def test_a_researcher_reviews_and_excludes_preference_answers_and_training_leaves_them_out(
    client: TestClient, demo_file: Path, settings: object
) -> None:
    # issue 19, 9: preference answers, as progress labels, can be reviewed and excluded with a reason
    from backend.db.session import make_engine, make_session_factory, session_scope
    from backend.services.preferences import count_answers, preference_rows

    ds = client.post("/api/datasets", json={"path": str(demo_file), "name": "px"}).json()
    (i1, h1) = add_user(client, "q1")
    rid, researcher = add_user(client, "qr", role="researcher")
    body = {
        "name": "prefx",
        "dataset_id": ds["id"],
        "mode": "preference",
        "fraction": 0.25,
        "pairs": 3,
        "k": 1,
    }
    camp = client.post("/api/campaigns", json={**body, "members": [i1]}).json()
    answers = []
    for choice in ("left", "right", "equal"):
        item = client.get("/api/queue/next-pair", params={"campaign_id": camp["id"]}, headers=h1).json()
        r = client.post(
            "/api/labels/preference", json={"pair_id": item["pair_id"], "choice": choice}, headers=h1
        )
        answers.append(r.json()["id"])
    table = client.get(f"/api/campaigns/{camp['id']}/preference-table", headers=researcher).json()
    assert [(r["id"], r["annotator"], r["choice"], r["excluded"]) for r in table] == [
        (answers[0], "q1", "left", False),
        (answers[1], "q1", "right", False),
        (answers[2], "q1", "equal", False),
    ]
    first = table[0]
    assert (
        first["left"]["demo"].startswith("demo_")
        and first["left"]["segment_id"] != first["right"]["segment_id"]
    )
    assert first["left"]["end_frame"] > first["left"]["start_frame"] and first["created_at"].endswith(
        ("Z", "+00:00")
    )
    url = f"/api/labels/preference/{answers[1]}"
    refused = [
        (client.get(f"/api/campaigns/{camp['id']}/preference-table", headers=h1), 403),  # an annotator
        (client.post(f"{url}/exclude", json={"reason": ""}, headers=researcher), 422),
        (client.post(f"{url}/exclude", json={"reason": "x" * 501}, headers=researcher), 422),
        (client.post(f"{url}/exclude", json={"reason": "tab\there"}, headers=researcher), 422),
        (client.post(f"{url}/exclude", json={"reason": "mine"}, headers=h1), 403),  # not a researcher
        (client.post("/api/labels/preference/999999/exclude", json={"reason": "?"}, headers=researcher), 404),
        (client.post(f"{url}/include", headers=researcher), 409),  # not excluded
        (client.get("/api/campaigns/999999/preference-table", headers=researcher), 404),
        (client.post(f"{url}/include", headers=h1), 403),
        (client.post("/api/labels/preference/999999/include", headers=researcher), 404),
    ]
    assert [r.status_code for r, _ in refused] == [code for _, code in refused]
    r = client.post(
        f"{url}/exclude", json={"reason": "right on a pair that is plainly left"}, headers=researcher
    )
    assert (
        r.status_code == 200 and r.json()["excluded"] and r.json()["excluded_reason"].startswith("right on")
    )
    assert client.post(f"{url}/exclude", json={"reason": "again"}, headers=researcher).status_code == 409
    factory = make_session_factory(make_engine(settings.resolved_database_url))  # type: ignore[attr-defined]
    with session_scope(factory) as session:
        rows, ids = preference_rows(session, camp["id"])
        assert ids == [answers[0], answers[2]] and [x["label"] for x in rows] == ["left", "equal"]
        assert count_answers(session, camp["id"]) == 2  # what a training job's submit check counts
        from backend.db.models import PreferenceLabel

        assert session.get(PreferenceLabel, answers[1]).excluded_by_id == rid
    exported = client.get(f"/api/campaigns/{camp['id']}/preferences").json()["pairs"]
    assert [x["label"] for x in exported] == ["left", "equal"]  # the JSON export leaves it out too
    mine = client.get("/api/labels/preference", params={"campaign_id": camp["id"]}, headers=h1).json()
    assert mine and all("excluded_reason" not in x and "excluded" not in x for x in mine)  # researchers' only
    table = client.get(f"/api/campaigns/{camp['id']}/preference-table", headers=researcher).json()
    assert [r["excluded"] for r in table] == [False, True, False]  # the table keeps it, with why
    assert table[1]["excluded_reason"] == "right on a pair that is plainly left"
    undone = client.delete(f"/api/labels/preference/{answers[2]}", headers=h1)
    assert undone.status_code == 200
    assert (
        client.post(
            f"/api/labels/preference/{answers[2]}/exclude", json={"reason": "x"}, headers=researcher
        ).status_code
        == 409
    )
    back = client.post(f"{url}/include", headers=researcher).json()
    assert not back["excluded"] and back["excluded_reason"] is None
    with session_scope(factory) as session:
        assert preference_rows(session, camp["id"])[1] == answers[:2]
