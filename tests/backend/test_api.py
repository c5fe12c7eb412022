"""The REST API over httpx, on SQLite and Postgres: auth, datasets, campaigns, queue, labels."""

from __future__ import annotations

import itertools
from pathlib import Path

import h5py
import pytest
from fastapi.testclient import TestClient

from tests.backend.conftest import add_user


def _register(client: TestClient, path: Path, name: str = "fl12") -> dict:
    r = client.post("/api/datasets", json={"path": str(path), "name": name})
    assert r.status_code == 201, r.text
    return r.json()


def _campaign(client: TestClient, dataset_id: int, members: list[int], **kw: object) -> dict:
    body = {"name": "c", "dataset_id": dataset_id, "fraction": 0.25, "seed": 1, "members": members, **kw}
    r = client.post("/api/campaigns", json=body)
    assert r.status_code == 201, r.text
    return r.json()


def test_auth_errors(client: TestClient) -> None:
    assert client.get("/api/health").json() == {"status": "ok"}
    assert client.get("/api/me").json()["role"] == "admin"
    assert client.get("/api/me", headers={"Authorization": ""}).status_code == 401
    r = client.get("/api/me", headers={"Authorization": "Bearer nope"})
    assert r.status_code == 401 and "invalid" in r.json()["detail"]
    uid, ann = add_user(client, "ann")
    assert client.get("/api/annotators", headers=ann).status_code == 403
    assert client.post("/api/campaigns", headers=ann, json={}).status_code in (403, 422)
    assert client.post("/api/annotators", json={"name": "ann"}).status_code == 409
    # Revoked tokens stop working.
    assert client.delete(f"/api/annotators/{uid}/tokens").json() == {"revoked": 1}
    assert client.get("/api/me", headers=ann).status_code == 401


def test_datasets_demos_segments(client: TestClient, demo_file: Path, tmp_path: Path) -> None:
    ds = _register(client, demo_file)
    assert ds["num_demos"] == 12 and ds["env_name"] == "phirl/FastLift-v0"
    assert [d["id"] for d in client.get("/api/datasets").json()] == [ds["id"]]
    demos = client.get(f"/api/datasets/{ds['id']}/demos").json()
    assert [d["name"] for d in demos] == [f"demo_{i}" for i in range(12)]
    segs = client.get(f"/api/demos/{demos[0]['id']}/segments").json()
    assert len(segs) == 10 and segs[0]["start_frame"] == 0 and segs[-1]["end_frame"] == demos[0]["length"] - 1
    assert all(a["end_frame"] == b["start_frame"] for a, b in itertools.pairwise(segs))
    assert client.get("/api/datasets/999").status_code == 404
    assert client.get("/api/demos/999/segments").status_code == 404
    assert client.post("/api/datasets", json={"path": str(demo_file), "name": "fl12"}).status_code == 409
    # A corrupt file: 400, and nothing registered.
    bad = tmp_path / "bad.hdf5"
    with h5py.File(bad, "w") as f:
        f.create_group("data")
    r = client.post("/api/datasets", json={"path": str(bad)})
    assert r.status_code == 400 and "env_args" in r.json()["detail"]
    assert len(client.get("/api/datasets").json()) == 1


def test_campaign_selection(client: TestClient, demo_file: Path) -> None:
    ds = _register(client, demo_file)
    a = _campaign(client, ds["id"], [])
    b = _campaign(client, ds["id"], [])
    assert len(a["demo_ids"]) == 3 and a["demo_ids"] == b["demo_ids"]  # round(0.25 * 12), seeded
    c = _campaign(client, ds["id"], [], seed=2)
    assert c["demo_ids"] != a["demo_ids"]
    named = client.post(
        "/api/campaigns", json={"name": "n", "dataset_id": ds["id"], "demo_names": ["demo_3", "demo_1"]}
    )
    assert named.status_code == 201 and len(named.json()["demo_ids"]) == 2
    both = {"name": "x", "dataset_id": ds["id"], "fraction": 0.5, "demo_names": ["demo_1"]}
    assert client.post("/api/campaigns", json=both).status_code == 422
    unknown = {"name": "x", "dataset_id": ds["id"], "demo_names": ["demo_99"]}
    assert client.post("/api/campaigns", json=unknown).status_code == 404


def test_queue_respects_k_and_never_repeats(client: TestClient, demo_file: Path) -> None:
    ds = _register(client, demo_file)
    ids, heads = zip(*(add_user(client, n) for n in ("a1", "a2", "a3")), strict=True)
    camp = _campaign(client, ds["id"], list(ids), k=2, fraction=1 / 12, blind=False)
    total = 10  # one demo, ten segments
    seen: dict[int, list[int]] = {i: [] for i in range(3)}
    for who in (0, 1):
        for _ in range(total):
            item = client.get(
                "/api/queue/next", params={"campaign_id": camp["id"]}, headers=heads[who]
            ).json()
            seg = item["segment"]["id"]
            assert seg not in seen[who]
            if who == 1:
                assert item["others"] == [50.0]  # not blind: a1's label is visible
            seen[who].append(seg)
            r = client.post(
                "/api/labels/progress",
                json={"segment_id": seg, "campaign_id": camp["id"], "value": 50},
                headers=heads[who],
            )
            assert r.status_code == 201, r.text
        assert (
            client.get("/api/queue/next", params={"campaign_id": camp["id"]}, headers=heads[who]).status_code
            == 204
        )
    # Every segment has k = 2 labels: nothing is left for a third annotator.
    assert (
        client.get("/api/queue/next", params={"campaign_id": camp["id"]}, headers=heads[2]).status_code == 204
    )
    _outsider_id, outsider = add_user(client, "out")
    assert (
        client.get("/api/queue/next", params={"campaign_id": camp["id"]}, headers=outsider).status_code == 403
    )


def test_blind_campaign_hides_labels(client: TestClient, demo_file: Path) -> None:
    ds = _register(client, demo_file)
    (i1, h1), (i2, h2) = add_user(client, "b1"), add_user(client, "b2")
    camp = _campaign(client, ds["id"], [i1, i2], k=2, fraction=1 / 12, blind=True)
    item = client.get("/api/queue/next", params={"campaign_id": camp["id"]}, headers=h1).json()
    body = {"segment_id": item["segment"]["id"], "campaign_id": camp["id"], "value": 40}
    assert client.post("/api/labels/progress", json=body, headers=h1).status_code == 201
    item2 = client.get("/api/queue/next", params={"campaign_id": camp["id"]}, headers=h2).json()
    assert item2["segment"]["id"] == item["segment"]["id"] and item2["others"] is None


@pytest.mark.parametrize("value", ["101", "-0.5", '"abc"', "null", '"NaN"', "Infinity", "NaN", "[50]"])
def test_bad_progress_values_are_422_and_store_nothing(
    client: TestClient, demo_file: Path, value: str
) -> None:
    ds = _register(client, demo_file)
    uid, head = add_user(client, "v")
    camp = _campaign(client, ds["id"], [uid], fraction=1 / 12)
    seg = client.get("/api/queue/next", params={"campaign_id": camp["id"]}, headers=head).json()["segment"][
        "id"
    ]
    payload = f'{{"segment_id": {seg}, "campaign_id": {camp["id"]}, "value": {value}}}'
    r = client.post(
        "/api/labels/progress", content=payload, headers={**head, "Content-Type": "application/json"}
    )
    assert r.status_code == 422, r.text
    assert r.json()["detail"][0]["loc"][-1] == "value"
    assert client.get(f"/api/datasets/{ds['id']}/labels/export").json() == {}


def test_label_rules_idempotency_edit_undo(client: TestClient, demo_file: Path) -> None:
    ds = _register(client, demo_file)
    (i1, h1), (_i2, h2) = add_user(client, "e1"), add_user(client, "e2")
    camp = _campaign(client, ds["id"], [i1], fraction=1 / 12)
    item = client.get("/api/queue/next", params={"campaign_id": camp["id"]}, headers=h1).json()
    body = {"segment_id": item["segment"]["id"], "campaign_id": camp["id"], "value": 30}
    # Not a member: 403; unknown segment / campaign: 404.
    assert client.post("/api/labels/progress", json=body, headers=h2).status_code == 403
    assert (
        client.post("/api/labels/progress", json={**body, "segment_id": 10**6}, headers=h1).status_code == 404
    )
    assert (
        client.post("/api/labels/progress", json={**body, "campaign_id": 10**6}, headers=h1).status_code
        == 404
    )
    # A segment of a demo outside the campaign: 403.
    other_demo = next(
        d for d in client.get(f"/api/datasets/{ds['id']}/demos").json() if d["id"] != item["demo"]["id"]
    )
    outside = client.get(f"/api/demos/{other_demo['id']}/segments").json()[0]["id"]
    assert (
        client.post("/api/labels/progress", json={**body, "segment_id": outside}, headers=h1).status_code
        == 403
    )
    # Idempotent retries return the first label.
    key = {"Idempotency-Key": "submit-1"}
    first = client.post("/api/labels/progress", json=body, headers={**h1, **key})
    again = client.post("/api/labels/progress", json={**body, "value": 99}, headers={**h1, **key})
    assert first.status_code == again.status_code == 201 and first.json() == again.json()
    label = first.json()
    assert client.post("/api/labels/progress", json=body, headers=h1).status_code == 409  # no second label
    # Edit keeps history; someone else's label is off limits.
    edited = client.patch(f"/api/labels/progress/{label['id']}", json={"value": 35}, headers=h1).json()
    assert edited["value"] == 35 and [h["action"] for h in edited["history"]] == ["created", "edited"]
    assert edited["history"][1]["old_value"] == 30
    assert (
        client.patch(f"/api/labels/progress/{label['id']}", json={"value": 1}, headers=h2).status_code == 403
    )
    assert (
        client.patch(f"/api/labels/progress/{label['id']}", json={"value": 200}, headers=h1).status_code
        == 422
    )
    # Undo: the label stops counting and the segment comes back to the queue.
    undone = client.delete(f"/api/labels/progress/{label['id']}", headers=h1).json()
    assert undone["deleted"] and undone["history"][-1]["action"] == "undone"
    nxt = client.get("/api/queue/next", params={"campaign_id": camp["id"]}, headers=h1).json()
    assert nxt["segment"]["id"] == item["segment"]["id"]
    assert client.get(f"/api/datasets/{ds['id']}/labels/export").json() == {}


def test_agreement_alpha_fits_and_coverage(client: TestClient, demo_file: Path) -> None:
    ds = _register(client, demo_file)
    (i1, h1), (i2, h2) = add_user(client, "g1"), add_user(client, "g2")
    camp = _campaign(client, ds["id"], [i1, i2], k=2, fraction=1 / 12)
    segs = []
    for head, values in ((h1, [0, 10, 20]), (h2, [0, 20, 40])):
        for v in values:
            item = client.get("/api/queue/next", params={"campaign_id": camp["id"]}, headers=head).json()
            segs.append(item["segment"]["id"])
            body = {"segment_id": item["segment"]["id"], "campaign_id": camp["id"], "value": v}
            assert client.post("/api/labels/progress", json=body, headers=head).status_code == 201
    r = client.get(f"/api/campaigns/{camp['id']}/agreement").json()
    # Interval alpha by hand for units (0, 0), (10, 20), (20, 40), n = 6 pairable values:
    # D_o = (2 * 10**2 + 2 * 20**2) / 6 = 1000 / 6; D_e = (sum over ordered pairs of all six values)
    # / (6 * 5) = 13800 / 30 = 460; alpha = 1 - D_o / D_e = 0.6377.
    assert r["alpha"] == pytest.approx(1 - (1000 / 6) / 460)
    fits = {a["name"]: a for a in r["annotators"]}
    assert fits["g2"]["scale"] == pytest.approx(2.0) and fits["g2"]["offset"] == pytest.approx(0.0)
    assert fits["g1"]["scale"] == pytest.approx(0.5) and fits["g1"]["labels"] == 3
    assert r["coverage"] == {"labelled": 6, "wanted": 20, "fraction": 0.3}
    # the heatmap's cells: segments 0, 1, 2 of the campaign's demo, two labels each
    cells = r["cells"]
    assert [c["index"] for c in cells] == [0, 1, 2] and {c["n"] for c in cells} == {2}
    assert [c["mean"] for c in cells] == [0.0, 15.0, 30.0]
    assert [c["spread"] for c in cells] == [0.0, 5.0, 10.0]  # population std of (10, 20), (20, 40)
    _, ann = add_user(client, "g3")
    assert client.get(f"/api/campaigns/{camp['id']}/agreement", headers=ann).status_code == 403


def test_dataset_upload(client: TestClient, demo_file: Path, tmp_path: Path, settings: object) -> None:
    with demo_file.open("rb") as f:
        r = client.post("/api/datasets/upload", files={"file": ("mine.hdf5", f)}, data={"name": "up"})
    assert r.status_code == 201, r.text
    assert r.json()["name"] == "up" and r.json()["num_demos"] == 12
    r = client.post("/api/datasets/upload", files={"file": ("junk.hdf5", b"not an hdf5 file")})
    assert r.status_code == 400 and "junk.hdf5" in r.json()["detail"]
    big = b"\0" * (settings.max_upload_mb * (1 << 20) + 1)  # type: ignore[attr-defined]
    r = client.post("/api/datasets/upload", files={"file": ("big.hdf5", big)})
    assert r.status_code == 413
    assert [d["name"] for d in client.get("/api/datasets").json()] == ["up"]
    uploads = settings.data_dir / "uploads"  # type: ignore[attr-defined]
    assert not any(uploads.iterdir())  # nothing half-written is left behind


def test_queue_exclude_done_and_my_labels(client: TestClient, demo_file: Path) -> None:
    ds = _register(client, demo_file)
    (i1, h1), (_i2, h2) = add_user(client, "q1"), add_user(client, "q2")
    camp = _campaign(client, ds["id"], [i1], fraction=1 / 12)
    q = {"campaign_id": camp["id"]}
    first = client.get("/api/queue/next", params=q, headers=h1).json()
    assert (first["done"], first["remaining"]) == (0, 10)
    # exclude passes a segment over (skip, look-ahead) but it still counts as remaining
    ahead = client.get(
        "/api/queue/next", params={**q, "exclude": [first["segment"]["id"]]}, headers=h1
    ).json()
    assert ahead["segment"]["id"] != first["segment"]["id"] and ahead["remaining"] == 10
    assert client.get("/api/queue/next", params={**q, "exclude": [0]}, headers=h1).status_code == 422
    for item, value in ((first, 10.0), (ahead, 20.0)):
        body = {"segment_id": item["segment"]["id"], "campaign_id": camp["id"], "value": value}
        assert client.post("/api/labels/progress", json=body, headers=h1).status_code == 201
    mine = client.get("/api/labels/progress", params=q, headers=h1).json()
    assert [m["value"] for m in mine] == [20.0, 10.0]  # newest first
    nxt = client.get("/api/queue/next", params=q, headers=h1).json()
    assert (nxt["done"], nxt["remaining"]) == (2, 8)
    client.delete(f"/api/labels/progress/{mine[0]['id']}", headers=h1)
    assert [m["value"] for m in client.get("/api/labels/progress", params=q, headers=h1).json()] == [10.0]
    assert client.get("/api/labels/progress", params=q, headers=h2).status_code == 403  # not a member


def test_reap_stale_requeues_fails_or_cancels(settings: object) -> None:
    from datetime import timedelta

    from backend.db.models import Job, JobKind, JobStatus, utcnow
    from backend.db.session import make_engine, make_session_factory, session_scope
    from backend.services.jobs import reap_stale

    factory = make_session_factory(make_engine(settings.resolved_database_url))  # type: ignore[attr-defined]
    old = utcnow() - timedelta(seconds=120)
    cases = [  # (attempts, heartbeat, cancel requested) -> expected status
        (1, old, False, JobStatus.queued),
        (3, old, False, JobStatus.failed),
        (1, old, True, JobStatus.cancelled),
        (1, utcnow(), False, JobStatus.running),
    ]
    with session_scope(factory) as session:
        jobs = [
            Job(
                kind=JobKind.train,
                spec={},
                status=JobStatus.running,
                attempts=a,
                heartbeat_at=hb,
                cancel_requested=c,
            )
            for a, hb, c, _ in cases
        ]
        session.add_all(jobs)
        session.flush()
        ids = [j.id for j in jobs]
    with session_scope(factory) as session:
        requeued = reap_stale(session, stale_s=60, max_attempts=3)
    assert requeued == [ids[0]]
    with session_scope(factory) as session:
        got = [session.get(Job, i) for i in ids]
        assert [j.status for j in got] == [c[3] for c in cases]
        assert "lost 3 times" in (got[1].error or "")


def test_online_vlm_jobs_need_an_endpoint_on_the_server(client: TestClient) -> None:
    spec = {"kind": "train", "algo": "phirl", "dataset_id": 1, "campaign_id": 1}
    r = client.post("/api/jobs", json={**spec, "online": {"every": 2, "annotator": "vlm"}})
    assert r.status_code == 422 and "PHIRL_VLM_URL" in r.text
    assert client.get("/api/jobs").json() == []


def test_sac_jobs_refuse_what_only_ppo_does_and_bad_settings(client: TestClient) -> None:
    spec = {"kind": "train", "algo": "airl", "dataset_id": 1, "learner": "sac"}
    refused = {
        "online labelling (online.every > 0) is a phirl option": {"online": {"every": 2}},
        "needs learner 'ppo'": {"algo": "phirl", "campaign_id": 1, "online": {"every": 2}},
        "bc_epochs > 0": {"bc_epochs": 3},
        "learner": {"learner": "td3"},
        "steps_per_round": {"sac": {"steps_per_round": 0}},
        "buffer_size": {"sac": {"buffer_size": 10**9}},
        "ent_coef": {"sac": {"ent_coef": "sometimes"}},
        "net_arch": {"sac": {"net_arch": []}},
        "gradient_step": {"sac": {"gradient_step": 2}},  # a typo is named, never ignored
        "round": {"n_envs": 256, "sac": {"steps_per_round": 65_536}},  # a worker's memory
    }
    for needle, change in refused.items():
        r = client.post("/api/jobs", json={**spec, **change})
        assert r.status_code == 422 and needle in r.text, (change, r.text)
    assert client.get("/api/jobs").json() == []


def test_a_failed_commit_is_never_answered_as_success(settings: object) -> None:
    """The transaction commits before the response goes out: a client told 201 finds the row,
    and a commit that fails answers 500 with nothing stored (it once committed after sending)."""
    from sqlalchemy import event

    from backend.main import create_app
    from tests.backend.conftest import ADMIN_TOKEN

    app = create_app(settings)  # type: ignore[arg-type]
    failing = {"on": False}

    def refuse(_session: object) -> None:
        if failing["on"]:
            raise RuntimeError("disk full")

    event.listen(app.state.session_factory, "before_commit", refuse)
    with TestClient(app, raise_server_exceptions=False) as c:
        c.headers["Authorization"] = f"Bearer {ADMIN_TOKEN}"
        failing["on"] = True
        r = c.post("/api/annotators", json={"name": "lost", "role": "annotator"})
        failing["on"] = False
        assert r.status_code == 500
        assert "lost" not in [a["name"] for a in c.get("/api/annotators").json()]
        r = c.post("/api/annotators", json={"name": "kept", "role": "annotator"})
        assert r.status_code == 201
        assert "kept" in [a["name"] for a in c.get("/api/annotators").json()]
    app.state.engine.dispose()


def test_a_job_the_broker_refuses_is_503_and_failed_not_queued(
    client: TestClient, demo_file: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import backend.services.jobs as jobs_service

    def down(_url: str, _job_id: int) -> None:
        raise ConnectionError("broker unreachable")

    monkeypatch.setattr(jobs_service, "enqueue", down)
    ds = _register(client, demo_file)
    r = client.post("/api/jobs", json={"kind": "train", "algo": "airl", "dataset_id": ds["id"]})
    assert r.status_code == 503 and "broker unreachable" in r.text
    [job] = client.get("/api/jobs").json()
    assert job["status"] == "failed" and "could not queue" in job["error"]


def test_a_job_whose_campaign_has_nothing_it_would_take_is_refused_at_submit(
    client: TestClient, demo_file: Path
) -> None:
    # issue 19, 1: the README's job on the seeded (unlabelled) campaign was queued and then failed
    ds = _register(client, demo_file)
    uid, head = add_user(client, "labeller")
    camp = _campaign(client, ds["id"], [uid], fraction=1 / 12)
    job = {"kind": "train", "algo": "phirl", "dataset_id": ds["id"], "campaign_id": camp["id"]}
    r = client.post("/api/jobs", json=job)
    assert r.status_code == 422 and f"campaign {camp['id']} has no usable progress labels" in r.text
    assert "phirl seed --simulated-labels" in r.text
    tune = {"kind": "tune", **{k: v for k, v in job.items() if k != "kind"}, "trials": 2}
    tune["params"] = {"ppo.learning_rate": {"low": 1e-4, "high": 1e-3}}
    assert "has no usable progress labels" in client.post("/api/jobs", json=tune).text
    # AIRL takes no labels: a campaign without any is no reason to refuse it
    assert client.post("/api/jobs", json={**job, "algo": "airl"}).status_code == 202
    item = client.get("/api/queue/next", params={"campaign_id": camp["id"]}, headers=head).json()
    body = {"segment_id": item["segment"]["id"], "campaign_id": camp["id"], "value": 40}
    assert client.post("/api/labels/progress", json=body, headers=head).status_code == 201
    # the filters count: one human label, none simulated, none by another annotator
    r = client.post("/api/jobs", json={**job, "sources": ["simulated"]})
    assert r.status_code == 422 and "from sources ['simulated']" in r.text
    r = client.post("/api/jobs", json={**job, "annotators": [uid + 1000]})
    assert r.status_code == 422 and f"by annotators [{uid + 1000}]" in r.text
    assert client.post("/api/jobs", json=job).status_code == 202
    # a preference campaign without answers
    pairs = _campaign(client, ds["id"], [uid], mode="preference", pairs=3)
    r = client.post(
        "/api/jobs",
        json={"kind": "train", "algo": "pref", "dataset_id": ds["id"], "preference_campaign_id": pairs["id"]},
    )
    assert r.status_code == 422 and f"campaign {pairs['id']} has no usable preference answers" in r.text
    pair = client.get("/api/queue/next-pair", params={"campaign_id": pairs["id"]}, headers=head).json()
    skip = {"pair_id": pair["pair_id"], "choice": "skip"}
    assert client.post("/api/labels/preference", json=skip, headers=head).status_code == 201
    r = client.post(  # a skip is no answer to learn from
        "/api/jobs",
        json={"kind": "train", "algo": "pref", "dataset_id": ds["id"], "preference_campaign_id": pairs["id"]},
    )
    assert r.status_code == 422 and "has no usable preference answers" in r.text
    skipped = client.get("/api/labels/preference", params={"campaign_id": pairs["id"]}, headers=head).json()[
        0
    ]
    r = client.post(f"/api/labels/preference/{skipped['id']}/exclude", json={"reason": "x"})
    assert r.status_code == 409 and "a skip" in r.text  # a skip never trains: nothing to exclude
    pair = client.get("/api/queue/next-pair", params={"campaign_id": pairs["id"]}, headers=head).json()
    answer = {"pair_id": pair["pair_id"], "choice": "left"}
    answered = client.post("/api/labels/preference", json=answer, headers=head).json()
    r = client.post(f"/api/labels/preference/{answered['id']}/exclude", json={"reason": "a slip"})
    assert r.status_code == 200
    r = client.post(  # its one answer excluded: nothing to learn from either, and the 422 says why
        "/api/jobs",
        json={"kind": "train", "algo": "pref", "dataset_id": ds["id"], "preference_campaign_id": pairs["id"]},
    )
    assert r.status_code == 422 and "excluded answers do not count" in r.text
    assert len(client.get("/api/jobs").json()) == 2  # the airl and the labelled phirl job only


def test_campaign_screen_settings_and_missing_clips(client: TestClient, demo_file: Path) -> None:
    ds = _register(client, demo_file)
    i1, _ = add_user(client, "s1")
    camp = _campaign(client, ds["id"], [i1], fraction=1 / 12, min_dwell_ms=250, slider_start="zero")
    assert (camp["min_dwell_ms"], camp["slider_start"]) == (250, "zero")
    # no clips are linked to this dataset: said in numbers and in words, at creation and in lists
    assert camp["segments_without_clip"] == 10
    assert len(camp["warnings"]) == 1 and "10 segment(s)" in camp["warnings"][0]
    listed = {c["id"]: c for c in client.get("/api/campaigns").json()}
    assert listed[camp["id"]]["segments_without_clip"] == 10
    assert client.get(f"/api/campaigns/{camp['id']}").json()["slider_start"] == "zero"
    default = _campaign(client, ds["id"], [i1], fraction=1 / 12)
    assert (default["min_dwell_ms"], default["slider_start"]) == (None, "previous")
    for bad in ({"min_dwell_ms": -1}, {"min_dwell_ms": 60_001}, {"slider_start": "middle"}):
        body = {"name": "c", "dataset_id": ds["id"], "fraction": 0.1, **bad}
        r = client.post("/api/campaigns", json=body)
        assert r.status_code == 422, (bad, r.text)
        assert next(iter(bad)) in r.text


def test_queue_item_says_where_the_segment_is_and_the_previous_value(
    client: TestClient, demo_file: Path
) -> None:
    ds = _register(client, demo_file)
    i1, h1 = add_user(client, "p1")
    camp = _campaign(client, ds["id"], [i1], fraction=1 / 12)
    q = {"campaign_id": camp["id"]}
    first = client.get("/api/queue/next", params=q, headers=h1).json()
    assert first["segment"]["index"] == 0
    assert (first["segments_in_demo"], first["previous_value"]) == (10, None)
    body = {"segment_id": first["segment"]["id"], "campaign_id": camp["id"], "value": 35.0}
    label = client.post("/api/labels/progress", json=body, headers=h1).json()
    second = client.get("/api/queue/next", params=q, headers=h1).json()
    assert second["segment"]["index"] == 1 and second["previous_value"] == 35.0
    client.delete(f"/api/labels/progress/{label['id']}", headers=h1)  # undone: no previous value
    skip_first = {**q, "exclude": [first["segment"]["id"]]}
    again = client.get("/api/queue/next", params=skip_first, headers=h1).json()
    assert again["segment"]["index"] == 1 and again["previous_value"] is None


def test_campaign_instructions_and_their_examples(client: TestClient, demo_file: Path) -> None:
    ds = _register(client, demo_file)
    demo = client.get(f"/api/datasets/{ds['id']}/demos").json()[0]
    segs = [s for s in client.get(f"/api/demos/{demo['id']}/segments").json() if s["index"] is not None]
    first, last, name = segs[0], segs[9], demo["name"]
    camp = _campaign(
        client,
        ds["id"],
        [],
        instructions="Complete: the cube above the table.",
        example_0={"demo": name, "segment": 1},
        example_100={"demo": name, "segment": 10},
    )
    assert camp["instructions"] == "Complete: the cube above the table."
    assert (camp["example_0_segment_id"], camp["example_100_segment_id"]) == (first["id"], last["id"])
    base = {"name": "c", "dataset_id": ds["id"], "fraction": 0.1}
    for bad, said in (
        ({"example_0": {"demo": "nope", "segment": 1}}, "no demo 'nope'"),
        ({"example_100": {"demo": name, "segment": 11}}, "has 10 segments, not 11"),
        ({"example_0": {"demo": name, "segment": 0}}, "segment"),
        ({"instructions": "x" * 5001}, "instructions"),
    ):
        r = client.post("/api/campaigns", json={**base, **bad})
        assert r.status_code == 422 and said in r.text, (bad, r.text)


def test_people_members_by_name_and_each_person_s_progress(client: TestClient, demo_file: Path) -> None:
    # issue 19, 8: the dashboard's people screen
    ds = _register(client, demo_file)
    (a1, h1), (a2, _h2) = add_user(client, "p1"), add_user(client, "p2")
    _rid, researcher = add_user(client, "res", role="researcher")
    names = [a["name"] for a in client.get("/api/annotators", headers=researcher).json()]
    assert {"p1", "p2", "res"} <= set(names)  # researchers see names, to choose members by them
    camp = _campaign(client, ds["id"], [a1, a2], fraction=2 / 12, k=2)
    for _ in range(3):
        item = client.get("/api/queue/next", params={"campaign_id": camp["id"]}, headers=h1).json()
        body = {"segment_id": item["segment"]["id"], "campaign_id": camp["id"], "value": 30}
        assert client.post("/api/labels/progress", json=body, headers=h1).status_code == 201
    pairs = _campaign(client, ds["id"], [a1], mode="preference", pairs=4)
    pair = client.get("/api/queue/next-pair", params={"campaign_id": pairs["id"]}, headers=h1).json()
    answer = {"pair_id": pair["pair_id"], "choice": "left"}
    assert client.post("/api/labels/preference", json=answer, headers=h1).status_code == 201
    rows = client.get("/api/annotators/progress", headers=researcher).json()
    got = {(r["campaign_id"], r["annotator_id"]): (r["member"], r["labelled"], r["total"]) for r in rows}
    assert got == {
        (camp["id"], a1): (True, 3, 20),  # 2 demos x 10 segments
        (camp["id"], a2): (True, 0, 20),
        (pairs["id"], a1): (True, 1, 4),
    }
    # removing a member: they stop labelling there, their labels stay and still count
    r = client.delete(f"/api/campaigns/{camp['id']}/members/{a1}", headers=researcher)
    assert r.status_code == 200 and r.json()["member_ids"] == [a2]
    assert client.get("/api/queue/next", params={"campaign_id": camp["id"]}, headers=h1).status_code == 403
    again = client.delete(f"/api/campaigns/{camp['id']}/members/{a1}", headers=researcher)
    assert again.status_code == 404 and "not a member" in again.text
    assert client.delete(f"/api/campaigns/{camp['id']}/members/{a1}", headers=h1).status_code == 403
    rows = client.get("/api/annotators/progress").json()
    assert {(r["campaign_id"], r["annotator_id"], r["member"], r["labelled"]) for r in rows} >= {
        (camp["id"], a1, False, 3)
    }
    assert client.get("/api/annotators/progress", headers=h1).status_code == 403


def test_a_researcher_excludes_a_label_with_a_reason_and_training_leaves_it_out(
    client: TestClient, demo_file: Path, settings: object
) -> None:
    # issue 19, 9: flag or exclude a label with a reason, kept in history, respected by training
    from backend.db.session import make_engine, make_session_factory, session_scope
    from backend.services.labels import training_labels

    ds = _register(client, demo_file)
    a1, h1 = add_user(client, "x1")
    _r, researcher = add_user(client, "xr", role="researcher")
    camp = _campaign(client, ds["id"], [a1], fraction=1 / 12)
    ids = []
    for value in (10, 20, 90):
        item = client.get("/api/queue/next", params={"campaign_id": camp["id"]}, headers=h1).json()
        body = {"segment_id": item["segment"]["id"], "campaign_id": camp["id"], "value": value}
        ids.append(client.post("/api/labels/progress", json=body, headers=h1).json()["id"])
    table = client.get(f"/api/campaigns/{camp['id']}/label-table", headers=researcher).json()
    assert [(r["id"], r["annotator"], r["value"], r["segment_index"]) for r in table] == [
        (ids[0], "x1", 10.0, 0),
        (ids[1], "x1", 20.0, 1),
        (ids[2], "x1", 90.0, 2),
    ]
    assert table[0]["demo"].startswith("demo_") and table[0]["end_frame"] > table[0]["start_frame"]
    assert table[0]["created_at"].endswith(("Z", "+00:00"))  # UTC, on SQLite too (it keeps no zone)
    url = f"/api/labels/progress/{ids[2]}"
    refused = [
        (client.post(f"{url}/exclude", json={"reason": ""}, headers=researcher), 422),
        (client.post(f"{url}/exclude", json={"reason": "x" * 501}, headers=researcher), 422),
        (client.post(f"{url}/exclude", json={"reason": "jumped"}, headers=h1), 403),  # not the annotator's
        (client.post("/api/labels/progress/999999/exclude", json={"reason": "?"}, headers=researcher), 404),
        (client.post(f"{url}/include", headers=researcher), 409),  # not excluded
    ]
    assert [r.status_code for r, _ in refused] == [code for _, code in refused]
    r = client.post(f"{url}/exclude", json={"reason": "90 at segment 3: a slip"}, headers=researcher)
    assert (
        r.status_code == 200
        and r.json()["excluded"]
        and r.json()["excluded_reason"] == "90 at segment 3: a slip"
    )
    last = r.json()["history"][-1]
    assert last["action"] == "excluded" and last["note"] == "90 at segment 3: a slip" and last["by_id"] == _r
    assert client.post(f"{url}/exclude", json={"reason": "again"}, headers=researcher).status_code == 409
    own = client.get(url, headers=h1).json()  # the annotator sees the exclusion, never the reason
    assert (
        own["excluded"] and own["excluded_reason"] is None and all(h["note"] is None for h in own["history"])
    )
    mine = client.get("/api/labels/progress", params={"campaign_id": camp["id"]}, headers=h1).json()
    assert all(x["excluded_reason"] is None for x in mine)
    factory = make_session_factory(make_engine(settings.resolved_database_url))  # type: ignore[attr-defined]
    with session_scope(factory) as session:
        labels, label_ids = training_labels(session, camp["id"], ["human", "simulated"])
    assert label_ids == ids[:2]  # training takes the other two
    assert [s.end_progress for s in next(iter(labels.values())).segments] == [10.0, 20.0]
    exported = client.get(f"/api/datasets/{ds['id']}/labels/export").json()
    assert [s["end_progress"] for s in next(iter(exported.values()))] == [10.0, 20.0]
    csv_text = client.get(f"/api/datasets/{ds['id']}/labels/export", params={"format": "csv"}).text
    assert "90 at segment 3: a slip" in csv_text  # the CSV keeps it, with why
    assert client.get(f"/api/campaigns/{camp['id']}/label-table").json()[2]["excluded"] is True
    back = client.post(f"{url}/include", headers=researcher).json()
    assert not back["excluded"] and [h["action"] for h in back["history"]] == [
        "created",
        "excluded",
        "included",
    ]
    with session_scope(factory) as session:
        assert training_labels(session, camp["id"], ["human"])[1] == ids
