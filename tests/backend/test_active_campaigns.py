"""Active campaigns (issue 20): a seeded start, rounds chosen by the ranker as labels arrive, and
every label's record of why its demo was chosen; on SQLite and Postgres."""

from __future__ import annotations

import threading
import time
from pathlib import Path

import pytest
from fastapi.testclient import TestClient
from sqlalchemy import bindparam, text

from backend.core.config import Settings
from backend.db.models import Campaign
from backend.db.session import make_engine, make_session_factory, session_scope
from backend.services.active import complete_labels, queue_state
from phirl.demos.hdf5 import read_dataset
from phirl.labels.active import choose_active, choose_random, feature_frames
from phirl.labels.progress import DemoProgress
from phirl.labels.progress import Segment as LabelSegment
from tests.backend.conftest import add_user
from worker.ranker import FrameCache, rank_once, ranker_loop


def _setup(client: TestClient, demo_file: Path, **kw: object) -> tuple[dict, dict[str, str]]:
    r = client.post("/api/datasets", json={"path": str(demo_file), "name": "fl12"})
    assert r.status_code == 201, r.text
    uid, ann = add_user(client, "ann")
    body = {"name": "act", "dataset_id": r.json()["id"], "fraction": 0.5, "seed": 3, "members": [uid]}
    r = client.post("/api/campaigns", json={**body, "selection": "active", **kw})
    assert r.status_code == 201, r.text
    return r.json(), ann


def _label_queue(client: TestClient, campaign: dict, ann: dict[str, str]) -> list[dict]:
    """Label everything the caller's queue holds now (progress rising along each demo)."""
    labels = []
    while True:
        r = client.get("/api/queue/next", params={"campaign_id": campaign["id"]}, headers=ann)
        if r.status_code == 204:
            return labels
        item = r.json()
        value = 10.0 * (item["segment"]["index"] + 1)
        r = client.post(
            "/api/labels/progress",
            json={"segment_id": item["segment"]["id"], "campaign_id": campaign["id"], "value": value},
            headers=ann,
        )
        assert r.status_code == 201, r.text
        labels.append({**r.json(), "demo": item["demo"]["name"], "remaining": item["remaining"]})


def _factory(settings: Settings):
    return make_session_factory(make_engine(settings.resolved_database_url))


def test_an_active_campaign_grows_in_rounds_the_core_would_choose(
    client: TestClient, settings: Settings, demo_file: Path
) -> None:
    campaign, ann = _setup(client, demo_file)
    names = [f"demo_{i}" for i in range(12)]
    # 12 demos x 0.5: a budget of 6; the start is 2 (25%, at least 2), each round adds 1 (12.5%)
    assert campaign["selection"] == "active" and campaign["budget"] == 6
    start = [c.demo for c in choose_random(names, 2, 3)]
    demos = {d["id"]: d["name"] for d in client.get(f"/api/datasets/{campaign['dataset_id']}/demos").json()}
    assert sorted(demos[i] for i in campaign["demo_ids"]) == sorted(start)

    first = _label_queue(client, campaign, ann)
    # the queue serves the start in its seeded order, and counts the demos still to come
    assert [lab["demo"] for lab in first] == [start[0]] * 10 + [start[1]] * 10
    assert first[0]["remaining"] == 20 + 4 * 10
    assert all(lab["choice"] == {"criterion": "random", "score": None, "round": 0} for lab in first)

    factory, cache = _factory(settings), FrameCache()
    frames = feature_frames(read_dataset(demo_file))
    chosen = list(start)
    for round_ in range(1, 5):
        with session_scope(factory) as session:
            c = session.get(Campaign, campaign["id"])
            labelled = complete_labels(session, c, queue_state(session, c))
        assert sorted(labelled) == sorted(chosen)
        assert rank_once(factory, cache) == {campaign["id"]: 1}
        assert rank_once(factory, cache) == {}  # not due again until the new demo is labelled
        # the same demo choose_active picks with these labels (the others' are never read)
        stand_in = DemoProgress("x", [LabelSegment(0, 1, 0.0, 0.0)])
        core = choose_active(frames, {n: labelled.get(n, stand_in) for n in names}, len(chosen) + 1, 3)
        new = _label_queue(client, campaign, ann)
        assert {lab["demo"] for lab in new} == {core[-1].demo}
        choice = new[0]["choice"]
        assert choice["criterion"] == "disagreement" and choice["round"] == round_
        assert choice["score"] == pytest.approx(core[-1].score)
        chosen.append(core[-1].demo)
    # the budget is spent: no more rounds, nothing left in the queue
    assert len(client.get(f"/api/campaigns/{campaign['id']}").json()["demo_ids"]) == 6
    assert rank_once(factory, cache) == {}
    assert (
        client.get("/api/queue/next", params={"campaign_id": campaign["id"]}, headers=ann).status_code == 204
    )


def test_the_workers_ranker_adds_the_round_in_the_background(
    client: TestClient, settings: Settings, demo_file: Path
) -> None:
    campaign, ann = _setup(client, demo_file)
    stop = threading.Event()
    thread = threading.Thread(target=ranker_loop, args=(settings, stop, 0.05), daemon=True)
    thread.start()
    try:
        _label_queue(client, campaign, ann)
        deadline = time.monotonic() + 20
        grown = campaign["demo_ids"]
        while len(grown) < 3 and time.monotonic() < deadline:
            time.sleep(0.05)
            grown = client.get(f"/api/campaigns/{campaign['id']}").json()["demo_ids"]
        assert len(grown) == 3
        item = client.get("/api/queue/next", params={"campaign_id": campaign["id"]}, headers=ann).json()
        assert item["demo"]["id"] not in campaign["demo_ids"]
    finally:
        stop.set()
        thread.join(timeout=10)


def test_random_and_named_campaigns_record_their_choice(client: TestClient, demo_file: Path) -> None:
    r = client.post("/api/datasets", json={"path": str(demo_file), "name": "fl12"})
    uid, ann = add_user(client, "ann")
    base = {"dataset_id": r.json()["id"], "members": [uid]}
    random = client.post("/api/campaigns", json={**base, "name": "r", "fraction": 0.25}).json()
    named = client.post("/api/campaigns", json={**base, "name": "n", "demo_names": ["demo_4"]}).json()
    assert random["selection"] == "random" and random["budget"] == 3 and named["budget"] == 1
    for camp, criterion in ((random, "random"), (named, "named")):
        item = client.get("/api/queue/next", params={"campaign_id": camp["id"]}, headers=ann).json()
        r = client.post(
            "/api/labels/progress",
            json={"segment_id": item["segment"]["id"], "campaign_id": camp["id"], "value": 5},
            headers=ann,
        )
        assert r.json()["choice"] == {"criterion": criterion, "score": None, "round": 0}
        label = client.get(f"/api/labels/progress/{r.json()['id']}").json()
        assert label["choice"]["criterion"] == criterion


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        ({"demo_names": ["demo_1"], "fraction": None}, "active selection chooses the demos itself"),
        ({"mode": "preference"}, "active selection is for progress campaigns"),
        ({"selection": "clever"}, "'random' or 'active'"),
    ],
)
def test_an_active_campaign_that_cannot_be_is_refused(
    client: TestClient, demo_file: Path, extra: dict, message: str
) -> None:
    r = client.post("/api/datasets", json={"path": str(demo_file), "name": "fl12"})
    body = {"name": "a", "dataset_id": r.json()["id"], "fraction": 0.5, "selection": "active", **extra}
    r = client.post("/api/campaigns", json={k: v for k, v in body.items() if v is not None})
    assert r.status_code == 422 and message in r.text
    assert client.get("/api/campaigns").json() == []


def _setup_large(
    client: TestClient, names_file: Path, fraction: float, **kw: object
) -> tuple[dict, dict[str, str]]:
    r = client.post("/api/datasets", json={"path": str(names_file), "name": "n200"})
    assert r.status_code == 201, r.text
    uid, ann = add_user(client, "ann")
    body = {"name": "big", "dataset_id": r.json()["id"], "fraction": fraction, "seed": 5, "members": [uid]}
    r = client.post("/api/campaigns", json={**body, "selection": "active", **kw})
    assert r.status_code == 201, r.text
    return r.json(), ann


def test_rounds_of_several_demos_are_the_core_s_and_the_queue_says_wait_meanwhile(
    client: TestClient, settings: Settings, lift_names_file: Path
) -> None:
    # 200 demos x 0.06: a budget of 12; a start of 3, then rounds of 2 (12.5% of 12, rounded up)
    campaign, ann = _setup_large(client, lift_names_file, 0.06)
    assert campaign["budget"] == 12 and len(campaign["demo_ids"]) == 3
    factory, cache = _factory(settings), FrameCache()
    frames = feature_frames(read_dataset(lift_names_file))
    names = list(frames)
    stand_in = DemoProgress("x", [LabelSegment(0, 1, 0.0, 0.0)])
    labelled: dict[str, DemoProgress] = {}
    sizes = []
    while True:
        _label_queue(client, campaign, ann)
        r = client.get("/api/queue/next", params={"campaign_id": campaign["id"]}, headers=ann)
        demo_ids = client.get(f"/api/campaigns/{campaign['id']}").json()["demo_ids"]
        sizes.append(len(demo_ids))
        if len(demo_ids) == 12:
            assert r.status_code == 204 and "retry-after" not in r.headers  # done: no waiting
            break
        # every chosen demo labelled, the round not chosen yet: "wait", not "done"
        assert r.status_code == 204 and r.headers["retry-after"] == "3"
        with session_scope(factory) as session:
            c = session.get(Campaign, campaign["id"])
            labelled = complete_labels(session, c, queue_state(session, c))
        assert len(labelled) == len(demo_ids)  # a round is fitted on every chosen demo
        assert rank_once(factory, cache) == {campaign["id"]: min(2, 12 - len(demo_ids))}
    assert sizes == [3, 5, 7, 9, 11, 12]
    core = choose_active(frames, {n: labelled.get(n, stand_in) for n in names}, 12, 5)
    with session_scope(factory) as session:
        rows = (
            session.execute(
                text(
                    "SELECT d.name FROM campaign_demos c JOIN demos d ON d.id = c.demo_id "
                    "WHERE c.campaign_id = :c ORDER BY c.position"
                ),
                {"c": campaign["id"]},
            )
            .scalars()
            .all()
        )
    # the labels of the first demos decide the later ones: the service's queue is choose_active's
    assert list(rows) == [c.demo for c in core]


def test_a_stale_round_is_not_added_twice_and_a_missing_file_backs_off(
    client: TestClient, settings: Settings, demo_file: Path, tmp_path: Path
) -> None:
    from backend.services.active import add_round, plan_round
    from worker.ranker import BACKOFF_S, Ranker

    campaign, ann = _setup(client, demo_file)
    _label_queue(client, campaign, ann)
    factory = _factory(settings)
    frames = FrameCache().frames(str(demo_file))
    with session_scope(factory) as session:
        plan = plan_round(session, session.get(Campaign, campaign["id"]), frames)
    assert plan is not None and len(plan.choices) == 1
    assert rank_once(factory) == {campaign["id"]: 1}  # another ranker adds the round first
    with session_scope(factory) as session:
        assert add_round(session, session.get(Campaign, campaign["id"]), plan) == []  # stale: nothing
    assert len(client.get(f"/api/campaigns/{campaign['id']}").json()["demo_ids"]) == 3

    # the dataset's file goes away: the ranker logs it, backs off, and tries again later
    _label_queue(client, campaign, ann)
    with session_scope(factory) as session:
        session.execute(text("UPDATE datasets SET path = :p"), {"p": str(tmp_path / "gone.hdf5")})
    now = [1000.0]
    ranker = Ranker(factory, clock=lambda: now[0])
    assert ranker.rank_once() == {}
    assert "FileNotFoundError" in ranker.failing[campaign["id"]][0]
    with session_scope(factory) as session:
        session.execute(text("UPDATE datasets SET path = :p"), {"p": str(demo_file)})
    now[0] += BACKOFF_S / 2
    assert ranker.rank_once() == {}  # still backing off
    now[0] += BACKOFF_S
    assert ranker.rank_once() == {campaign["id"]: 1} and campaign["id"] not in ranker.failing


def test_more_labels_per_segment_or_an_excluded_label_do_not_stall_the_rounds(
    client: TestClient, settings: Settings, demo_file: Path
) -> None:
    # k=2 with one annotator: the second label of each segment never comes; an excluded label
    # still counts as given for the queue. Neither may keep the next round from coming.
    campaign, ann = _setup(client, demo_file, k=2)
    first = _label_queue(client, campaign, ann)
    assert len(first) == 20
    r = client.post(f"/api/labels/progress/{first[0]['id']}/exclude", json={"reason": "a slip"})
    assert r.status_code == 200, r.text
    factory = _factory(settings)
    assert rank_once(factory) == {campaign["id"]: 1}
    assert len(_label_queue(client, campaign, ann)) == 10  # the new demo's ten segments


def test_where_a_dataset_has_clips_only_demos_with_clips_are_chosen(
    client: TestClient, settings: Settings, demo_file: Path
) -> None:
    r = client.post("/api/datasets", json={"path": str(demo_file), "name": "fl12"})
    ds = r.json()
    demos = client.get(f"/api/datasets/{ds['id']}/demos").json()
    with_clips = {d["id"] for d in demos[:6]}  # half of the demos were rendered
    factory = _factory(settings)
    with session_scope(factory) as session:
        session.execute(
            text("UPDATE segments SET clip = 'clip.mp4' WHERE demo_id IN :ids").bindparams(
                bindparam("ids", expanding=True)
            ),
            {"ids": sorted(with_clips)},
        )
    uid, ann = add_user(client, "ann")
    body = {"name": "act", "dataset_id": ds["id"], "fraction": 0.5, "seed": 3, "members": [uid]}
    campaign = client.post("/api/campaigns", json={**body, "selection": "active"}).json()
    # half of the six labellable demos, not of all twelve
    assert campaign["budget"] == 3 and set(campaign["demo_ids"]) <= with_clips
    _label_queue(client, campaign, ann)
    assert rank_once(factory) == {campaign["id"]: 1}
    grown = client.get(f"/api/campaigns/{campaign['id']}").json()["demo_ids"]
    assert len(grown) == 3 and set(grown) <= with_clips
    _label_queue(client, campaign, ann)
    r = client.get("/api/queue/next", params={"campaign_id": campaign["id"]}, headers=ann)
    assert r.status_code == 204 and "retry-after" not in r.headers  # the budget is spent: done
    assert rank_once(factory) == {}
