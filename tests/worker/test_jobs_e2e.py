"""Jobs end to end: REST -> broker -> a real `phirl worker` process -> the database.

Twice: SQLite with the embedded broker (kombu's SQLAlchemy transport on a SQLite file), and the
machine's Postgres with Redis (database 15, flushed first).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from backend.core.config import Settings
from backend.db.migrate import upgrade
from backend.main import create_app
from phirl.demos.generate import generate_fastlift
from phirl.demos.hdf5 import write_dataset
from tests.backend.conftest import postgres_schema_url
from tests.fake_vlm import FakeVLM, serve

pytestmark = pytest.mark.slow

ADMIN = "phirl_jobs-admin"
TINY = {
    "steps": 512,
    "n_envs": 2,
    "eval_episodes": 2,
    "ppo": {"n_steps": 128, "batch_size": 64, "n_epochs": 1},
    "airl": {"disc_batch_size": 64},
}


REDIS = os.environ.get("PHIRL_TEST_REDIS", "redis://127.0.0.1:6379/15")


@pytest.fixture(params=["sqlite", pytest.param("postgres-redis", marks=pytest.mark.postgres)])
def backends(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[tuple[str, str]]:
    """(database URL, broker URL) of each kind."""
    if request.param == "sqlite":
        yield f"sqlite:///{tmp_path / 'phirl.db'}", f"sqla+sqlite:///{tmp_path / 'broker.db'}"
        return
    import redis

    try:
        redis.Redis.from_url(REDIS).flushdb()
    except redis.RedisError as exc:
        if os.environ.get("CI"):
            raise
        pytest.skip(f"Redis not reachable at {REDIS}: {exc}")
    for url in postgres_schema_url():
        yield url, REDIS


@pytest.fixture
def vlm() -> Iterator[FakeVLM]:
    with serve(FakeVLM()) as fake:
        yield fake


@pytest.fixture
def service(
    tmp_path: Path, backends: tuple[str, str], vlm: FakeVLM
) -> Iterator[tuple[TestClient, subprocess.Popen]]:
    url, broker = backends
    upgrade(url)
    env = {
        **os.environ,
        "PHIRL_DATA_DIR": str(tmp_path / "data"),
        "PHIRL_DATABASE_URL": url,
        "PHIRL_BROKER_URL": broker,
        "PHIRL_VLM_URL": vlm.url,
        "PHIRL_VLM_MODEL": "progress-vlm",
        "PHIRL_VLM_API_KEY": "sk-test",
    }
    settings = Settings(
        data_dir=tmp_path / "data",
        database_url=url,
        admin_token=ADMIN,
        broker_url=env["PHIRL_BROKER_URL"],
        vlm_url=vlm.url,
        vlm_model="progress-vlm",
    )
    worker = start_worker(env, tmp_path / "worker.log")
    app = create_app(settings)
    try:
        with TestClient(app) as client:
            client.headers["Authorization"] = f"Bearer {ADMIN}"
            yield client, worker
    finally:
        worker.terminate()
        try:
            worker.wait(timeout=20)
        except subprocess.TimeoutExpired:
            worker.kill()


def wait_for(client: TestClient, job_id: int, statuses: set[str], timeout: float = 180.0) -> dict:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        job = client.get(f"/api/jobs/{job_id}").json()
        if job["status"] in statuses:
            return job
        time.sleep(0.3)
    raise AssertionError(f"job {job_id} still {job['status']} after {timeout} s")


def seed(client: TestClient, tmp_path: Path) -> tuple[int, int]:
    """A 12-demo dataset and a progress campaign with one demo fully labelled."""
    demos = tmp_path / "fl12.hdf5"
    write_dataset(demos, generate_fastlift("mh", 12, seed=0))
    ds = client.post("/api/datasets", json={"path": str(demos), "name": "fl12"}).raise_for_status().json()
    who = client.post("/api/annotators", json={"name": "a", "role": "annotator"}).json()
    body = {"name": "c", "dataset_id": ds["id"], "demo_names": ["demo_0"], "members": [who["id"]]}
    camp = client.post("/api/campaigns", json=body).raise_for_status().json()
    head = {"Authorization": f"Bearer {who['token']}"}
    for value in range(0, 100, 10):
        item = client.get("/api/queue/next", params={"campaign_id": camp["id"]}, headers=head).json()
        label = {"segment_id": item["segment"]["id"], "campaign_id": camp["id"], "value": float(value)}
        assert client.post("/api/labels/progress", json=label, headers=head).status_code == 201
    return ds["id"], camp["id"]


def test_train_cancel_and_bad_specs(service, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    client, worker = service
    dataset_id, campaign_id = seed(client, tmp_path)

    # bad specs: 422 naming the field, and nothing queued
    bad = [
        {"kind": "train", "algo": "phirl", "dataset_id": dataset_id, "campaign_id": campaign_id, "stepz": 5},
        {"kind": "train", "algo": "phirl", "dataset_id": dataset_id, "campaign_id": campaign_id, "steps": 0},
        {"kind": "train", "algo": "phirl", "dataset_id": dataset_id},
        {"kind": "train", "algo": "airl", "dataset_id": dataset_id, "ppo": {"n_step": 128}},
        {"kind": "train", "algo": "ppo2", "dataset_id": dataset_id},
        {"kind": "fly", "dataset_id": dataset_id},
    ]
    for spec in bad:
        r = client.post("/api/jobs", json=spec)
        assert r.status_code == 422, (spec, r.text)
    assert "stepz" in client.post("/api/jobs", json=bad[0]).text
    assert "n_step" in client.post("/api/jobs", json=bad[3]).text
    assert (
        client.post("/api/jobs", json={"kind": "train", "algo": "airl", "dataset_id": 999}).status_code == 404
    )
    assert client.get("/api/jobs").json() == []

    # a tiny PHIRL job runs to the end on the worker
    spec = {"kind": "train", "algo": "phirl", "dataset_id": dataset_id, "campaign_id": campaign_id, **TINY}
    spec["annotated_fraction"] = 1 / 12
    r = client.post("/api/jobs", json=spec)
    assert r.status_code == 202 and r.json()["status"] == "queued"
    job_id = r.json()["id"]
    job = wait_for(client, job_id, {"succeeded", "failed"})
    assert job["status"] == "succeeded", (job["error"], (tmp_path / "worker.log").read_text()[-3000:])
    assert job["progress"] == 1.0 and job["attempts"] == 1 and job["code_version"]
    assert job["result"]["steps"] >= 512 and "eval_return" in job["result"]
    assert len(job["label_hash"]) == 64
    metrics = client.get(f"/api/jobs/{job_id}/metrics").json()
    assert [m["round"] for m in metrics] == list(range(1, len(metrics) + 1)) and "align_delta" in metrics[0]
    assert client.get(f"/api/jobs/{job_id}/metrics", params={"after": 1}).json() == metrics[1:]
    net = client.get(f"/api/jobs/{job_id}/artifacts/reward_net.pt")
    assert net.status_code == 200 and len(net.content) > 1000
    assert client.get(f"/api/jobs/{job_id}/artifacts/summary.json").json()["label_hash"] == job["label_hash"]
    assert client.get(f"/api/jobs/{job_id}/artifacts/secrets.txt").status_code == 404
    curves = client.get(f"/api/jobs/{job_id}/artifacts/reward_curves.json").json()
    lengths = {d["name"]: d["length"] for d in client.get(f"/api/datasets/{dataset_id}/demos").json()}
    assert {k: len(v) - 1 for k, v in curves["demos"].items()} == lengths  # frames 0..N per demo

    # a long job is cancelled within a round
    long = {**spec, "steps": 10_000_000}
    long_id = client.post("/api/jobs", json=long).json()["id"]
    wait_for(client, long_id, {"running"}, timeout=60)
    wait_for_rounds = time.monotonic() + 60
    while not client.get(f"/api/jobs/{long_id}/metrics").json() and time.monotonic() < wait_for_rounds:
        time.sleep(0.2)
    assert client.post(f"/api/jobs/{long_id}/cancel").json()["cancel_requested"] is True
    cancelled = wait_for(client, long_id, {"cancelled", "failed", "succeeded"}, timeout=60)
    log = (tmp_path / "worker.log").read_text()
    assert cancelled["status"] == "cancelled", (cancelled["error"], log[-3000:])
    assert cancelled["progress"] < 0.01
    assert worker.poll() is None  # the worker goes on after a cancelled job
    # background work yields the cores to the API (PHIRL_WORKER_NICE, default 10)
    assert os.getpriority(os.PRIO_PROCESS, worker.pid) == min(19, os.getpriority(os.PRIO_PROCESS, 0) + 10)
    assert "phirl: warmed up in" in (tmp_path / "worker.log").read_text()  # before it took jobs

    # a render job draws the dataset's clips and links them to its segments
    render_id = client.post(
        "/api/jobs", json={"kind": "render", "dataset_id": dataset_id, "size": 32}
    ).json()["id"]
    rendered = wait_for(client, render_id, {"succeeded", "failed"}, timeout=120)
    assert rendered["status"] == "succeeded" and rendered["result"]["linked"] == 120, rendered["error"]
    seg = client.get(f"/api/datasets/{dataset_id}/demos").json()[0]
    first = client.get(f"/api/demos/{seg['id']}/segments").json()[0]
    assert client.get(f"/api/segments/{first['id']}/clip").status_code == 200

    # an evaluate job scores the trained policy on a fresh env; bad ones are refused, nothing queued
    refused = {
        999: 404,  # no such job
        long_id: 409,  # cancelled, no policy
        render_id: 422,  # not a training job
    }
    for train_id, code in refused.items():
        r = client.post("/api/jobs", json={"kind": "evaluate", "train_job_id": train_id})
        assert r.status_code == code, (train_id, r.text)
    r = client.post("/api/jobs", json={"kind": "evaluate", "train_job_id": job_id, "policy": "best"})
    assert r.status_code == 409 and "policy_best.zip" in r.text  # jobs do not evaluate during training
    bad_eval = {"kind": "evaluate", "train_job_id": job_id, "episodes": 0}
    assert client.post("/api/jobs", json=bad_eval).status_code == 422
    assert len(client.get("/api/jobs").json()) == 3
    eval_id = client.post(
        "/api/jobs", json={"kind": "evaluate", "train_job_id": job_id, "episodes": 3}
    ).json()["id"]
    evaluated = wait_for(client, eval_id, {"succeeded", "failed"}, timeout=120)
    assert evaluated["status"] == "succeeded", evaluated["error"]
    assert evaluated["result"]["eval_episodes"] == 3 and evaluated["result"]["train_job_id"] == job_id
    report = client.get(f"/api/jobs/{eval_id}/artifacts/eval.json").json()
    assert len(report["returns"]) == 3 and report["eval_return"] == evaluated["result"]["eval_return"]

    listed = client.get("/api/jobs").json()
    assert [j["id"] for j in listed] == [eval_id, render_id, long_id, job_id]
    assert [j["id"] for j in client.get("/api/jobs", params={"status": "succeeded"}).json()] == [
        eval_id,
        render_id,
        job_id,
    ]


def test_online_phirl_stores_its_labels(service, vlm, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    client, _worker = service
    dataset_id, campaign_id = seed(client, tmp_path)
    spec = {"kind": "train", "algo": "phirl", "dataset_id": dataset_id, "campaign_id": campaign_id, **TINY}
    spec |= {"annotated_fraction": 1 / 12, "online": {"every": 1, "trajectories": 2}}
    bad = {**spec, "algo": "airl", "campaign_id": None}
    assert "phirl option" in client.post("/api/jobs", json=bad).text
    assert (
        client.post("/api/jobs", json={**spec, "online": {"every": 1, "annotator": "gpt"}}).status_code == 422
    )
    ids = {}
    for annotator in ("progress_model", "vlm"):
        body = {**spec, "online": {**spec["online"], "annotator": annotator}}
        ids[annotator] = client.post("/api/jobs", json=body).json()["id"]
    expected = {"progress_model": ("progress_model", "model"), "vlm": ("vlm", "vlm")}
    for annotator, job_id in ids.items():
        job = wait_for(client, job_id, {"succeeded", "failed"})
        assert job["status"] == "succeeded", (job["error"], (tmp_path / "worker.log").read_text()[-3000:])
        metrics = client.get(f"/api/jobs/{job_id}/metrics").json()
        assert [m["online_trajectories"] for m in metrics] == [2.0, 4.0]  # 512 steps = 2 rounds

        datasets = {d["name"]: d for d in client.get("/api/datasets").json()}
        for rnd in (1, 2):
            online = datasets[f"job{job_id}-online-r{rnd}"]
            assert online["num_demos"] == 2
            csv = client.get(f"/api/datasets/{online['id']}/labels/export", params={"format": "csv"}).text
            rows = [line.split(",") for line in csv.strip().splitlines()[1:]]
            assert len(rows) == 2 * 10  # two trajectories x ten segments
            assert {(r[5], r[6]) for r in rows} == {expected[annotator]}  # annotator, source
            assert {r[0] for r in rows} == {f"online_r{rnd}_0", f"online_r{rnd}_1"}
            if annotator == "vlm":  # the fake answers 0, 10, ..., 100 for 11 frames
                assert sorted({float(r[4]) for r in rows}) == [10.0 * i for i in range(1, 11)]
    assert len(vlm.requests) == 4 and vlm.requests[0]["body"]["model"] == "progress-vlm"


def test_a_preference_baseline_trains_on_the_campaign_s_answers(service, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    client, _worker = service
    dataset_id, campaign_id = seed(client, tmp_path)
    who = client.post("/api/annotators", json={"name": "judge", "role": "annotator"}).json()
    head = {"Authorization": f"Bearer {who['token']}"}
    body = {"name": "p", "dataset_id": dataset_id, "mode": "preference", "fraction": 1.0, "pairs": 12}
    body["members"] = [who["id"]]
    prefs = client.post("/api/campaigns", json=body).raise_for_status().json()
    answered = []
    for i in range(8):
        pair = client.get("/api/queue/next-pair", params={"campaign_id": prefs["id"]}, headers=head).json()
        answer = {"pair_id": pair["pair_id"], "choice": ["left", "right", "equal", "left"][i % 4]}
        r = client.post("/api/labels/preference", json=answer, headers=head)
        assert r.status_code == 201, r.text
        answered.append(r.json()["id"])
    spec = {"kind": "train", "algo": "airlpref", "dataset_id": dataset_id, **TINY}
    # refused, nothing queued: no preference campaign; a progress campaign in its place
    assert "preference_campaign_id" in client.post("/api/jobs", json=spec).text
    r = client.post("/api/jobs", json={**spec, "preference_campaign_id": campaign_id})
    assert r.status_code == 422 and "not a preference campaign" in r.text
    typo = {**spec, "preference_campaign_id": prefs["id"], "pref": {"assumed_errror": 0.2}}
    assert "assumed_errror" in client.post("/api/jobs", json=typo).text
    far = {**spec, "algo": "rank2reward", "rank2reward": {"alpha": -1}}
    assert client.post("/api/jobs", json=far).status_code == 422
    assert client.get("/api/jobs").json() == []
    good = {**spec, "preference_campaign_id": prefs["id"], "pref": {"pref_steps": 2, "assumed_error": 0.05}}
    job_id = client.post("/api/jobs", json=good).json()["id"]
    job = wait_for(client, job_id, {"succeeded", "failed"})
    assert job["status"] == "succeeded", (job["error"], (tmp_path / "worker.log").read_text()[-3000:])
    assert job["result"]["preference_label_ids"] == answered and job["result"]["preference_pairs"] == 8
    assert "pref_loss" in client.get(f"/api/jobs/{job_id}/metrics").json()[0]


def test_online_human_labels_join_the_running_job(service, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    client, _worker = service
    dataset_id, campaign_id = seed(client, tmp_path)
    member = client.get(f"/api/campaigns/{campaign_id}").json()["member_ids"][0]
    token = client.post(f"/api/annotators/{member}/tokens").json()["token"]
    head = {"Authorization": f"Bearer {token}"}
    spec = {"kind": "train", "algo": "phirl", "dataset_id": dataset_id, "campaign_id": campaign_id, **TINY}
    spec |= {"annotated_fraction": 1 / 12, "steps": 10_000_000}
    spec["online"] = {"every": 1, "trajectories": 2, "limit": 2, "annotator": "human"}
    job_id = client.post("/api/jobs", json=spec).json()["id"]

    # Round 1's trajectories become a campaign the demo's annotator sees, with clips to watch.
    end = time.monotonic() + 120
    online = []
    while not online and time.monotonic() < end:
        online = [c for c in client.get("/api/campaigns", headers=head).json() if c["id"] != campaign_id]
        time.sleep(0.3)
    assert len(online) == 1, (tmp_path / "worker.log").read_text()[-3000:]
    camp = online[0]
    assert camp["member_ids"] == [member] and len(camp["demo_ids"]) == 2
    datasets = {d["id"]: d["name"] for d in client.get("/api/datasets").json()}
    assert datasets[camp["dataset_id"]] == f"job{job_id}-online-r1"
    values = []
    for i in range(20):  # two trajectories x ten segments, while the job trains on
        item = client.get("/api/queue/next", params={"campaign_id": camp["id"]}, headers=head).json()
        assert client.get(f"/api/segments/{item['segment']['id']}/clip", headers=head).status_code == 200
        value = float(5 * (i % 10 + 1))
        values.append(value)
        label = {"segment_id": item["segment"]["id"], "campaign_id": camp["id"], "value": value}
        assert client.post("/api/labels/progress", json=label, headers=head).status_code == 201

    # The next rounds take them in, with the values given (and no more trajectories: the limit).
    end = time.monotonic() + 120
    used: list[dict] = []
    while not used and time.monotonic() < end:
        metrics = client.get(f"/api/jobs/{job_id}/metrics").json()
        used = [m for m in metrics if m.get("online_trajectories") == 2.0]
        time.sleep(0.3)
    assert used and used[0]["online_pending"] == 0.0, metrics[-1]
    assert sum(m.get("online_new", 0) for m in metrics) == 2.0
    assert sum(m.get("online_handed_out", 0) for m in metrics) == 2.0
    out = tmp_path / "data" / "jobs" / str(job_id)
    stored = json.loads((out / "online" / "labels_round_00001" / "online_r1_1.json").read_text())
    assert [seg["end_progress"] for seg in stored] == values[10:]
    assert client.post(f"/api/jobs/{job_id}/cancel").status_code == 200
    assert wait_for(client, job_id, {"cancelled", "failed", "succeeded"}, timeout=60)["status"] == "cancelled"


def start_worker(env: dict[str, str], log: Path) -> subprocess.Popen:
    out = open(log, "a")  # noqa: SIM115
    return subprocess.Popen([sys.executable, "-m", "backend.cli", "worker"], env=env, stdout=out, stderr=out)


def worker_env(tmp_path: Path, url: str, broker: str, **extra: str) -> dict[str, str]:
    """A worker process's environment on this test's database and broker."""
    return {
        **os.environ,
        "PHIRL_DATA_DIR": str(tmp_path / "data"),
        "PHIRL_DATABASE_URL": url,
        "PHIRL_BROKER_URL": broker,
        **extra,
    }


def long_job_three_rounds_in(client: TestClient, tmp_path: Path) -> int:
    """A 40-round AIRL job, returned once it has logged three rounds."""
    dataset_id, _campaign = seed(client, tmp_path)
    spec = {"kind": "train", "algo": "airl", "dataset_id": dataset_id, **TINY, "steps": 40 * 256}
    job_id = int(client.post("/api/jobs", json=spec).json()["id"])
    end = time.monotonic() + 60
    while len(client.get(f"/api/jobs/{job_id}/metrics").json()) < 3 and time.monotonic() < end:
        time.sleep(0.1)
    return job_id


def test_a_killed_worker_s_job_resumes_on_another(tmp_path: Path, backends: tuple[str, str]) -> None:
    url, broker = backends
    upgrade(url)
    env = worker_env(tmp_path, url, broker, PHIRL_JOB_STALE_S="3")
    settings = Settings(data_dir=tmp_path / "data", database_url=url, admin_token=ADMIN, broker_url=broker)
    first = start_worker(env, tmp_path / "worker1.log")
    second = None
    try:
        with TestClient(create_app(settings)) as client:
            client.headers["Authorization"] = f"Bearer {ADMIN}"
            job_id = long_job_three_rounds_in(client, tmp_path)
            first.kill()  # SIGKILL: no clean-up, the message is never acknowledged
            first.wait()
            killed_at = time.monotonic()
            rounds_before = len(client.get(f"/api/jobs/{job_id}/metrics").json())
            assert client.get(f"/api/jobs/{job_id}").json()["status"] == "running"  # for now
            second = start_worker(env, tmp_path / "worker2.log")
            job = wait_for(client, job_id, {"succeeded", "failed"}, timeout=120)
            assert job["status"] == "succeeded", job["error"]
            assert job["attempts"] == 2 and job["result"]["steps"] >= 40 * 256
            rounds = [m["round"] for m in client.get(f"/api/jobs/{job_id}/metrics").json()]
            assert rounds == list(range(1, len(rounds) + 1))  # resumed, not restarted: no round twice
            assert rounds_before >= 3 and time.monotonic() - killed_at < 60
    finally:
        for w in (first, second):
            if w is not None and w.poll() is None:
                w.terminate()
                w.wait(timeout=20)


def test_a_stopped_worker_puts_its_job_back_at_once(tmp_path: Path, backends: tuple[str, str]) -> None:
    # SIGTERM (docker stop, `phirl up` ending) used to wait for the job's end (Celery's warm
    # shutdown); now the worker exits within seconds and the next one resumes the job.
    url, broker = backends
    upgrade(url)
    env = worker_env(tmp_path, url, broker)
    settings = Settings(data_dir=tmp_path / "data", database_url=url, admin_token=ADMIN, broker_url=broker)
    first = start_worker(env, tmp_path / "worker1.log")
    second = None
    try:
        with TestClient(create_app(settings)) as client:
            client.headers["Authorization"] = f"Bearer {ADMIN}"
            job_id = long_job_three_rounds_in(client, tmp_path)
            t0 = time.monotonic()
            first.terminate()
            assert first.wait(timeout=15) == 0
            assert time.monotonic() - t0 < 10
            rounds_before = len(client.get(f"/api/jobs/{job_id}/metrics").json())
            job = client.get(f"/api/jobs/{job_id}").json()
            assert job["status"] == "queued" and job["attempts"] == 0 and job["progress"] < 1.0
            second = start_worker(env, tmp_path / "worker2.log")
            job = wait_for(client, job_id, {"succeeded", "failed"}, timeout=120)
            assert job["status"] == "succeeded", job["error"]
            assert job["attempts"] == 1 and job["result"]["steps"] >= 40 * 256
            rounds = [m["round"] for m in client.get(f"/api/jobs/{job_id}/metrics").json()]
            assert rounds == list(range(1, len(rounds) + 1)) and rounds_before >= 3  # resumed
    finally:
        for w in (first, second):
            if w is not None and w.poll() is None:
                w.terminate()
                w.wait(timeout=20)


def test_an_experiment_runs_on_the_worker_and_reports(service, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    client, _worker = service
    dataset_id, campaign_id = seed(client, tmp_path)
    grid = {
        "name": "tiny grid",
        "datasets": [{"name": "fl12", "dataset_id": dataset_id, "campaign_id": campaign_id}],
        "methods": ["phirl", "airl"],
        "seeds": [0],
        "annotated_fractions": [1 / 12],
        "base": TINY,
    }
    accepted = client.post("/api/experiments", json=grid)
    assert accepted.status_code == 202, accepted.text
    exp_id, job_ids = accepted.json()["id"], accepted.json()["job_ids"]
    jobs = [wait_for(client, job_id, {"succeeded", "failed"}) for job_id in job_ids]
    assert [j["status"] for j in jobs] == ["succeeded"] * 2, (tmp_path / "worker.log").read_text()[-3000:]
    exp = client.get(f"/api/experiments/{exp_id}").json()
    assert exp["counts"]["succeeded"] == 2 and exp["progress"] == 1.0
    report = client.get(f"/api/experiments/{exp_id}/report").json()
    by_variant = {r["variant"]: r for r in report["rows"]}
    returns = {j["spec"]["algo"]: j["result"]["eval_return"] for j in jobs}
    assert {v: r["return_mean"] for v, r in by_variant.items()} == returns and report["missing_runs"] == 0
    png = client.get(f"/api/experiments/{exp_id}/report.png")
    assert png.status_code == 200 and png.content[:4] == b"\x89PNG"


def test_a_tune_job_searches_on_the_worker(service, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    """POST /api/tunes: bad searches refused (422 naming why, nothing queued); a tiny PHIRL search
    on the campaign's labels runs on the worker, its trials and best config over REST."""
    client, _worker = service
    dataset_id, campaign_id = seed(client, tmp_path)
    base = {
        "n_envs": 2,
        "total_steps": 512,
        "eval_every": 1,
        "eval_episodes_during": 2,
        "annotated_fraction": 1 / 12,
        "ppo": {"n_steps": 128, "batch_size": 64, "n_epochs": 1},
        "airl": {"disc_batch_size": 64},
    }
    tune = {
        "algo": "phirl",
        "dataset_id": dataset_id,
        "campaign_id": campaign_id,
        "trials": 2,
        "validation_episodes": 2,
        "pruner": None,
        "base": base,
        "params": {"ppo.learning_rate": {"choices": [3e-5, 3e-4]}, "ppo.n_epochs": {"low": 1, "high": 2}},
    }
    bad = {
        "no_such": {**tune, "params": {"ppo.no_such": {"choices": [1]}}},
        "eval_every": {**tune, "base": {**base, "eval_every": 0}},
        "not both": {**tune, "params": {"gamma": {"low": 0.9, "high": 0.99, "choices": [0.9]}}},
        "campaign_id": {key: v for key, v in tune.items() if key != "campaign_id"},
        "come from the spec": {**tune, "base": {**base, "seed": 3}},
    }
    for expected, body in bad.items():
        r = client.post("/api/tunes", json=body)
        assert r.status_code == 422 and expected in r.text, (expected, r.text)
    assert client.post("/api/tunes", json={**tune, "dataset_id": 999}).status_code == 404
    assert client.get("/api/jobs").json() == []

    accepted = client.post("/api/tunes", json=tune)
    assert accepted.status_code == 202, accepted.text
    job = wait_for(client, accepted.json()["id"], {"succeeded", "failed"}, timeout=300)
    assert job["status"] == "succeeded", (job["error"], (tmp_path / "worker.log").read_text()[-3000:])
    assert job["kind"] == "tune" and job["progress"] == 1.0 and len(job["label_hash"]) == 64
    study = client.get(f"/api/tunes/{job['id']}").json()
    assert study["job"]["id"] == job["id"]
    assert [t["state"] for t in study["trials"]] == ["COMPLETE", "COMPLETE"]
    assert study["best"]["value"] == max(t["value"] for t in study["trials"])
    assert job["result"]["best"] == study["best"] and job["result"]["trials"] == {"COMPLETE": 2}
    best = client.get(f"/api/jobs/{job['id']}/artifacts/best_config.json").json()
    assert best["ppo"]["learning_rate"] == study["best"]["params"]["ppo.learning_rate"]
    assert best["ppo"]["n_epochs"] in (1, 2) and isinstance(best["ppo"]["n_epochs"], int)  # an int range
    assert best["eval_episodes"] == 100  # the final evaluation's default, not a trial's 0
    train = client.post(
        "/api/jobs",
        json={"kind": "train", "algo": "airl", "dataset_id": dataset_id, **TINY},
    ).json()["id"]
    assert client.get(f"/api/tunes/{train}").status_code == 404  # not a tune job

    # a long search is cancelled while a trial trains; its trial processes end with it
    long_id = client.post("/api/tunes", json={**tune, "base": {**base, "total_steps": 10_000_000}}).json()[
        "id"
    ]
    wait_for(client, long_id, {"running"}, timeout=60)
    time.sleep(3)
    assert client.post(f"/api/jobs/{long_id}/cancel").json()["cancel_requested"] is True
    cancelled = wait_for(client, long_id, {"cancelled", "failed", "succeeded"}, timeout=60)
    assert cancelled["status"] == "cancelled", cancelled["error"]
