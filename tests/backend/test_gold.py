"""Gold items (issue 20, quality control): hand-computed scores, queue mixing at the campaign's
rate without revealing gold to annotators, refusals, and exclusions reaching a job's label hash."""

from __future__ import annotations

from datetime import UTC, datetime
from pathlib import Path

import numpy as np
import pytest
from fastapi.testclient import TestClient

from backend.core.config import Settings
from backend.db.models import Campaign, Job
from backend.db.session import make_engine, make_session_factory, session_scope
from backend.services.gold import GoldLabel, gold_turn, score_annotator
from backend.services.labels import training_labels
from phirl.train import label_set_hash
from tests.backend.conftest import add_user
from worker.runner import JobRunner

AT = datetime(2026, 12, 24, tzinfo=UTC)


def test_an_annotator_s_gold_score_is_the_hand_computed_one() -> None:
    # labels 0, 50, 100 of gold 0, 25, 50: errors 0, 25, 50 -> MAE 25; label = 2 * gold + 0
    labels = [GoldLabel(1, v, g, AT) for v, g in ((0.0, 0.0), (50.0, 25.0), (100.0, 50.0))]
    got = score_annotator(labels, block=2)
    assert got["labels"] == 3 and got["mean_abs_error"] == pytest.approx(25.0)
    assert got["mean_error"] == pytest.approx(25.0)
    assert got["scale"] == pytest.approx(2.0) and got["offset"] == pytest.approx(0.0, abs=1e-9)
    # drift in blocks of 2 labels: |0|, |25| -> 12.5; then |50|
    assert [(d["first"], d["labels"], d["mean_abs_error"]) for d in got["drift"]] == [
        (1, 2, 12.5),
        (3, 1, 50.0),
    ]
    # a constant offset: label = gold + 10 (offset 10, scale 1, every error +10)
    shifted = [GoldLabel(1, g + 10.0, g, AT) for g in (10.0, 40.0, 70.0)]
    fit = score_annotator(shifted)
    assert fit["offset"] == pytest.approx(10.0) and fit["scale"] == pytest.approx(1.0)
    assert fit["mean_abs_error"] == pytest.approx(10.0) and fit["mean_error"] == pytest.approx(10.0)
    # errors of both signs: -20, +10, +40 -> mean error +10, mean |error| 70 / 3; the fit through
    # (0, -20), (50, 60), (100, 140): label = 1.6 * gold - 20
    mixed = score_annotator([GoldLabel(1, v, g, AT) for v, g in ((-20.0, 0.0), (60.0, 50.0), (140.0, 100.0))])
    assert mixed["mean_error"] == pytest.approx(10.0) and mixed["mean_abs_error"] == pytest.approx(70.0 / 3)
    assert mixed["scale"] == pytest.approx(1.6) and mixed["offset"] == pytest.approx(-20.0)
    # one gold value: no fit (the scale is undefined), the error still is
    flat = score_annotator([GoldLabel(1, 30.0, 20.0, AT), GoldLabel(1, 10.0, 20.0, AT)])
    assert flat["offset"] is None and flat["scale"] is None and flat["mean_abs_error"] == pytest.approx(10.0)


def test_gold_turns_come_at_the_campaign_s_rate() -> None:
    campaign = Campaign(seed=7, gold_rate=0.1)
    turns = [gold_turn(campaign, annotator_id=3, position=i) for i in range(4000)]
    # binomial(4000, 0.1): sd 19 turns; within 4 sd
    assert abs(sum(turns) - 400) < 76
    assert turns == [gold_turn(campaign, 3, i) for i in range(4000)]  # the same on every reload
    assert turns != [gold_turn(campaign, 4, i) for i in range(4000)]  # each annotator their own
    assert not any(gold_turn(Campaign(seed=7, gold_rate=0.0), 3, i) for i in range(100))


def _setup(client: TestClient, demo_file: Path) -> tuple[dict, list[dict], list[tuple[int, dict[str, str]]]]:
    ds = client.post("/api/datasets", json={"path": str(demo_file), "name": "fl12"}).json()
    people = [add_user(client, name) for name in ("good", "sloppy")]
    body = {
        "name": "g",
        "dataset_id": ds["id"],
        "fraction": 0.5,
        "seed": 1,
        "members": [p[0] for p in people],
    }
    campaign = client.post("/api/campaigns", json=body).json()
    segments = [
        s for demo_id in campaign["demo_ids"][:2] for s in client.get(f"/api/demos/{demo_id}/segments").json()
    ]
    return campaign, segments, people


def test_gold_items_are_mixed_in_unmarked_and_score_the_annotators(
    client: TestClient, settings: Settings, demo_file: Path
) -> None:
    campaign, segments, people = _setup(client, demo_file)
    gold = {s["id"]: 10.0 * (s["index"] + 1) for s in segments[10:20]}  # the second demo's ten
    r = client.post(
        f"/api/campaigns/{campaign['id']}/gold",
        json={"items": [{"segment_id": i, "value": v} for i, v in gold.items()], "rate": 0.3},
    )
    assert r.status_code == 200 and r.json()["items"] == 10 and r.json()["gold_rate"] == 0.3
    listed = client.get(f"/api/campaigns/{campaign['id']}/gold").json()
    assert {g["segment_id"]: g["value"] for g in listed} == gold

    # before labelling anything, no exclude list shows more than the one gold item due next
    seen = set()
    for exclude in ([], [2_000_000_000], [segments[0]["id"]], list(gold)[:3], list(gold)):
        r = client.get(
            "/api/queue/next",
            params={"campaign_id": campaign["id"], "exclude": exclude},
            headers=people[1][1],
        )
        seen.add(r.json()["segment"]["id"])
    assert len(seen & set(gold)) <= 1

    offsets = {people[0][0]: 0.0, people[1][0]: 20.0}  # the sloppy one answers 20 too high
    served: dict[int, list[int]] = {}
    for who, head in people:
        totals = set()
        for _position in range(12):
            item = client.get("/api/queue/next", params={"campaign_id": campaign["id"]}, headers=head)
            assert item.status_code == 200
            body = item.json()
            assert "gold" not in item.text.lower()  # nothing in the item says gold
            assert body["others"] is None  # blind: no label of the item is shown
            totals.add(body["done"] + body["remaining"])
            seg = body["segment"]["id"]
            served.setdefault(who, []).append(seg)
            truth = gold.get(seg, 50.0)
            value = min(100.0, truth + offsets[who])
            r = client.post(
                "/api/labels/progress",
                json={"segment_id": seg, "campaign_id": campaign["id"], "value": value},
                headers=head,
            )
            assert r.status_code == 201, r.text
            assert "gold" not in r.text.lower()
        # the gold turns were the seeded ones: a gold item came exactly where gold_turn said
        with session_scope(make_session_factory(make_engine(settings.resolved_database_url))) as session:
            c = session.get(Campaign, campaign["id"])
            expected_turns = [gold_turn(c, who, p) for p in range(12)]
        for position, seg in enumerate(served[who]):
            if expected_turns[position]:
                assert seg in gold, (position, seg)
        assert sum(expected_turns) >= 1  # this seed serves some gold within 12 items
        assert len(totals) == 1, totals  # the counter's total never tells a gold item apart

    # annotators never see which items are gold
    for _who, head in people:
        for path in ("gold", "gold-report"):
            assert client.get(f"/api/campaigns/{campaign['id']}/{path}", headers=head).status_code == 403
        read = client.get(f"/api/campaigns/{campaign['id']}", headers=head).json()
        assert read["gold_rate"] is None and "gold" not in str(read.get("warnings"))
        assert all(c["gold_rate"] is None for c in client.get("/api/campaigns", headers=head).json())

    report = client.get(f"/api/campaigns/{campaign['id']}/gold-report").json()
    assert report["items"] == 10 and report["gold_rate"] == 0.3
    rows = {r["annotator_id"]: r for r in report["annotators"]}
    good, sloppy = people[0][0], people[1][0]
    assert rows[good]["mean_abs_error"] == pytest.approx(0.0)
    gold_seen = [s for s in served[sloppy] if s in gold]
    errors = [min(100.0, gold[s] + 20.0) - gold[s] for s in gold_seen]
    assert rows[sloppy]["labels"] == len(gold_seen)
    assert rows[sloppy]["mean_abs_error"] == pytest.approx(sum(errors) / len(errors))
    assert rows[sloppy]["mean_error"] == pytest.approx(sum(errors) / len(errors))  # all too high
    values = np.array([min(100.0, gold[s] + 20.0) for s in gold_seen])
    refs = np.array([gold[s] for s in gold_seen])
    if np.ptp(refs) > 0:
        scale, offset = np.polyfit(refs, values, 1)
        assert rows[sloppy]["scale"] == pytest.approx(scale) and rows[sloppy]["offset"] == pytest.approx(
            offset
        )
    assert report["annotators"][0]["annotator_id"] == sloppy  # the worst first


def test_a_job_leaving_out_annotators_by_gold_error_trains_on_a_different_label_set(
    client: TestClient, settings: Settings, demo_file: Path, tmp_path: Path
) -> None:
    campaign, segments, people = _setup(client, demo_file)
    gold = {s["id"]: 10.0 * (s["index"] + 1) for s in segments[:10]}
    client.post(
        f"/api/campaigns/{campaign['id']}/gold",
        json={"items": [{"segment_id": i, "value": v} for i, v in gold.items()]},
    )
    for (_who, head), offset in zip(people, (0.0, 30.0), strict=True):
        for seg, value in gold.items():
            r = client.post(
                "/api/labels/progress",
                json={"segment_id": seg, "campaign_id": campaign["id"], "value": min(100.0, value + offset)},
                headers=head,
            )
            assert r.status_code == 201
    job = {
        "kind": "train",
        "algo": "phirl",
        "dataset_id": campaign["dataset_id"],
        "campaign_id": campaign["id"],
        "steps": 256,
        "max_gold_error": 10.0,
    }
    r = client.post("/api/jobs", json=job)
    assert r.status_code == 202, r.text
    spec = client.get(f"/api/jobs/{r.json()['id']}").json()["spec"]
    assert spec["excluded_annotators"] == [people[1][0]]  # who was left out, recorded at submission
    JobRunner(settings)._label_files(r.json()["id"], spec, tmp_path / "out")
    factory = make_session_factory(make_engine(settings.resolved_database_url))
    with session_scope(factory) as session:
        stored = session.get(Job, r.json()["id"]).label_hash
        kept, _ = training_labels(session, campaign["id"], ["human"], None, [people[1][0]])
        everyone, _ = training_labels(session, campaign["id"], ["human"])
    assert stored == label_set_hash(kept) != label_set_hash(everyone)
    # everyone above the threshold: nothing would be left to train on, refused at submission
    r = client.post("/api/jobs", json={**job, "max_gold_error": 0.0, "excluded_annotators": [people[0][0]]})
    assert r.status_code == 422 and "leaving out annotators" in r.text


@pytest.mark.parametrize(
    ("body", "status", "message"),
    [
        ({"items": [{"segment_id": 999999, "value": 10}]}, 422, "not segments of campaign"),
        ({"items": [{"segment_id": 1, "value": 150}]}, 422, "less than or equal to 100"),
        ({"rate": 0.9}, 422, "less than or equal to 0.5"),
        ({}, 422, "give 'items'"),
    ],
)
def test_gold_that_cannot_be_is_refused_and_nothing_is_stored(
    client: TestClient, demo_file: Path, body: dict, status: int, message: str
) -> None:
    campaign, segments, people = _setup(client, demo_file)
    ok = {"segment_id": segments[0]["id"], "value": 40}
    if "items" in body:
        body = {**body, "items": [ok, *body["items"]]}
    r = client.post(f"/api/campaigns/{campaign['id']}/gold", json=body)
    assert r.status_code == status and message in r.text
    assert client.get(f"/api/campaigns/{campaign['id']}/gold").json() == []
    assert (
        client.post(
            f"/api/campaigns/{campaign['id']}/gold", json={"rate": 0.1}, headers=people[0][1]
        ).status_code
        == 403
    )


def test_a_job_asking_for_gold_exclusion_without_gold_is_refused(client: TestClient, demo_file: Path) -> None:
    campaign, segments, people = _setup(client, demo_file)
    client.post(
        "/api/labels/progress",
        json={"segment_id": segments[0]["id"], "campaign_id": campaign["id"], "value": 10},
        headers=people[0][1],
    )
    job = {
        "kind": "train",
        "algo": "phirl",
        "dataset_id": campaign["dataset_id"],
        "campaign_id": campaign["id"],
    }
    r = client.post("/api/jobs", json={**job, "steps": 256, "max_gold_error": 5})
    assert r.status_code == 422 and "no gold items" in r.text


def test_what_the_queue_serves_is_gold_at_the_campaign_s_rate(
    client: TestClient, lift_names_file: Path
) -> None:
    ds = client.post("/api/datasets", json={"path": str(lift_names_file), "name": "n200"}).json()
    uid, head = add_user(client, "ann")
    body = {
        "name": "g",
        "dataset_id": ds["id"],
        "fraction": 0.5,
        "seed": 2,
        "members": [uid],
        "gold_rate": 0.2,
    }
    campaign = client.post("/api/campaigns", json=body).json()
    far = campaign["demo_ids"][-20:]  # gold in demos the regular queue reaches last
    gold = [s["id"] for d in far for s in client.get(f"/api/demos/{d}/segments").json()]
    r = client.post(
        f"/api/campaigns/{campaign['id']}/gold",
        json={"items": [{"segment_id": i, "value": 50} for i in gold]},
    )
    assert r.status_code == 200 and r.json()["items"] == 200
    served = []
    for _ in range(100):
        item = client.get("/api/queue/next", params={"campaign_id": campaign["id"]}, headers=head).json()
        served.append(item["segment"]["id"])
        r = client.post(
            "/api/labels/progress",
            json={"segment_id": served[-1], "campaign_id": campaign["id"], "value": 50},
            headers=head,
        )
        assert r.status_code == 201
    got = sum(s in set(gold) for s in served)
    # 100 items at 0.2: binomial sd 4; within 3 sd of 20, and exactly the seeded turns
    assert abs(got - 20) <= 12
    expected = [gold_turn(Campaign(seed=2, gold_rate=0.2), uid, p) for p in range(100)]
    assert [s in set(gold) for s in served] == expected


def test_a_gold_item_can_be_dropped_and_only_blind_campaigns_take_gold(
    client: TestClient, demo_file: Path
) -> None:
    campaign, segments, _people = _setup(client, demo_file)
    items = [{"segment_id": s["id"], "value": 10} for s in segments[:2]]
    assert client.post(f"/api/campaigns/{campaign['id']}/gold", json={"items": items}).json()["items"] == 2
    r = client.delete(f"/api/campaigns/{campaign['id']}/gold/{segments[0]['id']}")
    assert r.status_code == 200 and r.json()["items"] == 1
    assert client.delete(f"/api/campaigns/{campaign['id']}/gold/{segments[0]['id']}").status_code == 404
    # a campaign whose annotators see others' labels: gold would show its reference values
    body = {"name": "open", "dataset_id": campaign["dataset_id"], "fraction": 0.5, "blind": False}
    assert client.post("/api/campaigns", json={**body, "gold_rate": 0.1}).status_code == 422
    open_ = client.post("/api/campaigns", json=body).json()
    r = client.post(f"/api/campaigns/{open_['id']}/gold", json={"rate": 0.1})
    assert r.status_code == 409 and "not blind" in r.text


def test_a_researcher_s_own_labels_become_gold(client: TestClient, demo_file: Path) -> None:
    campaign, segments, people = _setup(client, demo_file)
    me = client.get("/api/me").json()["id"]  # the campaign's creator may label in it
    for seg, value in ((segments[0]["id"], 12.5), (segments[1]["id"], 30.0)):
        r = client.post(
            "/api/labels/progress", json={"segment_id": seg, "campaign_id": campaign["id"], "value": value}
        )
        assert r.status_code == 201, r.text
    r = client.post(
        f"/api/campaigns/{campaign['id']}/gold",
        json={"from_annotator": me, "items": [{"segment_id": segments[1]["id"], "value": 35.0}], "rate": 0.2},
    )
    assert r.status_code == 200 and r.json() == {"campaign_id": campaign["id"], "items": 2, "gold_rate": 0.2}
    listed = {g["segment_id"]: g["value"] for g in client.get(f"/api/campaigns/{campaign['id']}/gold").json()}
    assert listed == {segments[0]["id"]: 12.5, segments[1]["id"]: 35.0}  # the value given wins
    r = client.post(f"/api/campaigns/{campaign['id']}/gold", json={"from_annotator": people[0][0]})
    assert r.status_code == 422 and "no live labels" in r.text
    # the reference's author is not scored on the item it came from (segment 0: 12.5); on
    # segment 1, whose value the request gave (35), their 30 is scored like anyone's
    report = client.get(f"/api/campaigns/{campaign['id']}/gold-report").json()["annotators"]
    assert [(r["annotator_id"], r["labels"], r["mean_error"]) for r in report] == [(me, 1, -5.0)]
    client.post(
        "/api/labels/progress",
        json={"segment_id": segments[0]["id"], "campaign_id": campaign["id"], "value": 20.0},
        headers=people[0][1],
    )
    rows = {
        r["annotator_id"]: r
        for r in client.get(f"/api/campaigns/{campaign['id']}/gold-report").json()["annotators"]
    }
    assert (rows[people[0][0]]["labels"], rows[people[0][0]]["mean_error"]) == (1, 7.5)
    assert rows[me]["labels"] == 1


def _reference(
    client: TestClient, campaign: dict, demos: int = 2
) -> tuple[dict[str, list[dict]], dict[int, float]]:
    """Reference-format labels for the campaign's first demos (end progress 5, 15, ...) and the
    gold items they should give."""
    names = {d["id"]: d["name"] for d in client.get(f"/api/datasets/{campaign['dataset_id']}/demos").json()}
    reference: dict[str, list[dict]] = {}
    expected: dict[int, float] = {}
    for demo_id in campaign["demo_ids"][:demos]:
        segs = client.get(f"/api/demos/{demo_id}/segments").json()
        reference[names[demo_id]] = [
            {
                "start_step": s["start_frame"],
                "end_step": s["end_frame"],
                "start_progress": 10.0 * s["index"],
                "end_progress": 10.0 * s["index"] + 5.0,
            }
            for s in segs
        ]
        expected.update({s["id"]: 10.0 * s["index"] + 5.0 for s in segs})
    return reference, expected


def test_reference_json_becomes_gold(client: TestClient, demo_file: Path) -> None:
    campaign, segments, _people = _setup(client, demo_file)
    reference, expected = _reference(client, campaign)
    first = segments[0]["id"]
    r = client.post(
        f"/api/campaigns/{campaign['id']}/gold",
        json={"reference": reference, "items": [{"segment_id": first, "value": 77.0}], "rate": 0.25},
    )
    assert r.status_code == 200, r.text
    assert r.json() == {"campaign_id": campaign["id"], "items": 20, "gold_rate": 0.25}
    listed = {g["segment_id"]: g["value"] for g in client.get(f"/api/campaigns/{campaign['id']}/gold").json()}
    assert listed == {**expected, first: 77.0}  # each segment's end progress; the item given wins
    # the same reference again replaces nothing but the value given by hand before
    r = client.post(f"/api/campaigns/{campaign['id']}/gold", json={"reference": reference})
    assert r.status_code == 200 and r.json()["items"] == 20
    listed = {g["segment_id"]: g["value"] for g in client.get(f"/api/campaigns/{campaign['id']}/gold").json()}
    assert listed == expected


def test_reference_json_that_does_not_fit_the_campaign_is_refused_whole(
    client: TestClient, demo_file: Path
) -> None:
    campaign, _segments, _people = _setup(client, demo_file)
    reference, _ = _reference(client, campaign)
    url = f"/api/campaigns/{campaign['id']}/gold"
    names = list(reference)
    shifted = {**reference, names[1]: [{**s, "end_step": s["end_step"] - 1} for s in reference[names[1]][:2]]}
    all_names = {d["name"] for d in client.get(f"/api/datasets/{campaign['dataset_id']}/demos").json()}
    campaign_names = {
        d["name"]
        for d in client.get(f"/api/datasets/{campaign['dataset_id']}/demos").json()
        if d["id"] in campaign["demo_ids"]
    }
    elsewhere = sorted(all_names - campaign_names)[0]  # a demo of the dataset the campaign did not choose
    bad_segment = {**reference[names[0]][0], "end_progress": 140}
    cases = [
        (shifted, ["segments 0 (frames", ", 1 (frames", "are not one of the campaign's segments"]),
        (
            {**reference, "demo_nowhere": reference[names[0]], elsewhere: reference[names[0]]},
            ["2 demos are not in campaign"],
        ),
        ({names[0]: [bad_segment]}, ["'end_progress' must be within 0-100"]),
        ({names[0]: []}, ["expected a non-empty JSON list"]),
        ({}, ["the reference holds no segments"]),
    ]
    for reference_body, messages in cases:
        r = client.post(url, json={"reference": reference_body, "rate": 0.3})
        assert r.status_code == 422, r.text
        for message in messages:
            assert message in r.text, (message, r.text)
        assert client.get(url).json() == []  # nothing stored, the rate untouched
        assert client.get(f"/api/campaigns/{campaign['id']}").json()["gold_rate"] == 0.0


def test_reference_gold_beside_an_account_s_labels_and_items_takes_the_last_value_and_its_source(
    client: TestClient, demo_file: Path
) -> None:
    campaign, segments, people = _setup(client, demo_file)
    me = client.get("/api/me").json()["id"]
    for seg in segments[:3]:  # the researcher's own labels of the first demo's first three segments
        body = {"segment_id": seg["id"], "campaign_id": campaign["id"], "value": 50.0}
        assert client.post("/api/labels/progress", json=body).status_code == 201
    reference, expected = _reference(client, campaign, demos=1)
    reference = {name: segs[1:] for name, segs in reference.items()}  # all but segment 0
    first, second, third = (s["id"] for s in segments[:3])
    r = client.post(
        f"/api/campaigns/{campaign['id']}/gold",
        json={"from_annotator": me, "reference": reference, "items": [{"segment_id": third, "value": 99.0}]},
    )
    assert r.status_code == 200 and r.json()["items"] == 10, r.text
    listed = {g["segment_id"]: g["value"] for g in client.get(f"/api/campaigns/{campaign['id']}/gold").json()}
    assert listed[first] == 50.0  # only the account's label gives segment 0
    assert listed[second] == expected[second] == 15.0  # the reference wins over the label
    assert listed[third] == 99.0  # the item given wins over both
    # the author's labels are not scored on segment 0 (theirs), but are on 1 and 2 (others' values)
    report = client.get(f"/api/campaigns/{campaign['id']}/gold-report").json()["annotators"]
    assert [(a["annotator_id"], a["labels"]) for a in report] == [(me, 2)]
    assert people  # the annotators of the campaign gave nothing: not scored


def test_every_problem_of_a_gold_request_comes_back_at_once(client: TestClient, demo_file: Path) -> None:
    campaign, _segments, _people = _setup(client, demo_file)
    reference, _ = _reference(client, campaign)
    names = list(reference)
    body = {
        "reference": {
            names[0]: [{**reference[names[0]][0], "end_progress": 140}],  # a format problem
            names[1]: [{**s, "end_step": s["end_step"] - 1} for s in reference[names[1]][:1]],  # misfit
        },
        "items": [{"segment_id": 999_999, "value": 10}],  # not the campaign's
    }
    r = client.post(f"/api/campaigns/{campaign['id']}/gold", json=body)
    assert r.status_code == 422
    detail = r.json()["detail"]
    assert detail.startswith("3 problems: ")
    for message in ("'end_progress' must be within 0-100", "is not one of the campaign's segments", "999999"):
        assert message in detail, (message, detail)
    assert client.get(f"/api/campaigns/{campaign['id']}/gold").json() == []
