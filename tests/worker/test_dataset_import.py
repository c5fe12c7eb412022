"""A large dataset is imported in the background: 202 at once, rows in bounded transactions.

Issue 17, 5: a 241 MB upload (70k demos) was ingested inside its request for 206 s in one
transaction; label submits meanwhile got 503 "database is locked". Files over
``PHIRL_IMPORT_INLINE_MB`` (0 here: every file) become an ``import`` job, run here by a
:class:`JobRunner` as a worker would; nothing may use the dataset until it is ready, and a refused
or cancelled import leaves nothing behind.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator
from datetime import timedelta
from pathlib import Path

import h5py
import pytest
from fastapi.testclient import TestClient
from sqlalchemy import func, select

import backend.services.datasets as datasets_service
from backend.core.config import Settings
from backend.db.migrate import upgrade
from backend.db.models import Dataset, Demo, Job, JobStatus, Segment, utcnow
from backend.db.session import make_engine, make_session_factory, session_scope
from backend.main import create_app
from backend.services.datasets import sweep_abandoned_imports
from backend.services.jobs import reap_stale
from phirl.demos.generate import generate_fastlift
from phirl.demos.hdf5 import write_dataset
from worker.runner import JobRunner

ADMIN = "phirl_import-admin-token"


@pytest.fixture
def settings(tmp_path: Path) -> Settings:
    url = f"sqlite:///{tmp_path / 'phirl.db'}"
    upgrade(url)
    return Settings(
        data_dir=tmp_path / "data",
        database_url=url,
        admin_token=ADMIN,
        broker_url=f"sqla+sqlite:///{tmp_path / 'broker.db'}",  # nobody reads it: the test runs jobs
        import_inline_mb=0,
        worker_warmup=False,
    )


@pytest.fixture
def client(settings: Settings) -> Iterator[TestClient]:
    with TestClient(create_app(settings)) as c:
        c.headers["Authorization"] = f"Bearer {ADMIN}"
        yield c


@pytest.fixture(scope="module")
def demos(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("demos") / "fl30.hdf5"
    write_dataset(path, generate_fastlift("mh", 30, seed=0))
    return path


def upload(client: TestClient, path: Path, name: str) -> tuple[int, dict]:
    with path.open("rb") as f:
        r = client.post("/api/datasets/upload", files={"file": (path.name, f)}, data={"name": name})
    return r.status_code, r.json()


def leftovers(settings: Settings) -> list[str]:
    """Files an import may leave: uploads waiting for their job, registry copies."""
    roots = [settings.data_dir / "uploads", settings.data_dir / "datasets"]
    return sorted(p.name for root in roots if root.is_dir() for p in root.iterdir())


def slow_rows(monkeypatch: pytest.MonkeyPatch) -> None:
    """One demo per transaction, 0.1 s each: an import that is writing rows for seconds."""
    monkeypatch.setattr(datasets_service, "ROWS_PER_TRANSACTION", 1)
    fast = datasets_service.insert_demo_rows

    def insert_slowly(*args: object) -> int:
        time.sleep(0.1)
        return fast(*args)  # type: ignore[arg-type]

    monkeypatch.setattr(datasets_service, "insert_demo_rows", insert_slowly)


def run_until_rows(
    client: TestClient, settings: Settings, job_id: int
) -> tuple[list[JobStatus], threading.Thread]:
    """The import job in a thread, returned once a tenth of its rows are written."""
    outcome: list[JobStatus] = []
    thread = threading.Thread(target=lambda: outcome.append(JobRunner(settings).run(job_id)))
    thread.start()
    end = time.monotonic() + 30
    while client.get(f"/api/jobs/{job_id}").json()["progress"] < 0.1 and time.monotonic() < end:
        time.sleep(0.05)
    return outcome, thread


def test_a_large_upload_is_imported_by_a_job_and_nothing_uses_it_before(
    client: TestClient, settings: Settings, demos: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    code, body = upload(client, demos, "big")
    assert code == 202, body
    assert body["status"] == "importing" and body["num_demos"] == 0 and body["import_job_id"]
    dataset_id, job_id = body["id"], body["import_job_id"]
    job = client.get(f"/api/jobs/{job_id}").json()
    assert job["kind"] == "import" and job["status"] == "queued"
    # the name is taken at once; nothing may build on a dataset still importing
    assert upload(client, demos, "big")[0] == 409
    refused = client.post("/api/campaigns", json={"name": "c", "dataset_id": dataset_id, "fraction": 0.2})
    assert refused.status_code == 409 and "importing" in refused.json()["detail"]
    train = client.post("/api/jobs", json={"kind": "train", "algo": "airl", "dataset_id": dataset_id})
    assert train.status_code == 409 and "importing" in train.json()["detail"]
    assert client.post("/api/jobs", json={"kind": "render", "dataset_id": dataset_id}).status_code == 409

    # the job writes the rows in transactions of at most `batch` demos
    monkeypatch.setattr(datasets_service, "ROWS_PER_TRANSACTION", 8)
    seen: list[float] = []
    runner = JobRunner(settings)
    original = runner._update

    def spy(job: int, **fields: object) -> object:
        if "progress" in fields:
            seen.append(float(fields["progress"]))  # type: ignore[arg-type]
        return original(job, **fields)

    runner._update = spy  # type: ignore[method-assign]
    assert runner.run(job_id) == JobStatus.succeeded
    assert seen[:4] == pytest.approx([8 / 30, 16 / 30, 24 / 30, 1.0])  # 4 transactions of rows

    ready = client.get(f"/api/datasets/{dataset_id}").json()
    assert ready["status"] == "ready" and ready["num_demos"] == 30 and ready["env_name"]
    listed = client.get(f"/api/datasets/{dataset_id}/demos").json()
    with h5py.File(demos) as f:
        lengths = {name: int(f["data"][name]["actions"].shape[0]) for name in f["data"]}
    assert {d["name"]: d["length"] for d in listed} == lengths
    assert all(len(client.get(f"/api/demos/{d['id']}/segments").json()) == 10 for d in listed[:3])
    assert client.get(f"/api/jobs/{job_id}").json()["result"] == {
        "dataset_id": dataset_id,
        "name": "big",
        "demos": 30,
    }
    assert leftovers(settings) == ["big.hdf5", "big.json"]  # the upload is gone, the registry copy kept
    made = client.post("/api/campaigns", json={"name": "c", "dataset_id": dataset_id, "fraction": 0.2})
    assert made.status_code == 201, made.text


def test_a_file_refused_by_the_import_job_leaves_nothing(
    client: TestClient, settings: Settings, demos: Path, tmp_path: Path
) -> None:
    bad = tmp_path / "bad.hdf5"
    bad.write_bytes(demos.read_bytes())
    with h5py.File(bad, "r+") as f:  # one demo's states no longer match its actions
        states = f["data/demo_7/states"][()]
        del f["data/demo_7/states"]
        f["data/demo_7/states"] = states[:-3]
    code, body = upload(client, bad, "bad")
    assert code == 202  # the quick checks pass; the importer reads every demo
    assert JobRunner(settings).run(body["import_job_id"]) == JobStatus.failed
    job = client.get(f"/api/jobs/{body['import_job_id']}").json()
    assert "demo_7" in job["error"]
    assert client.get(f"/api/datasets/{body['id']}").status_code == 404
    assert leftovers(settings) == []
    assert upload(client, demos, "bad")[0] == 202  # the name is free again


def test_a_cancelled_import_leaves_nothing(
    client: TestClient, settings: Settings, demos: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    slow_rows(monkeypatch)
    code, body = upload(client, demos, "cancelled")
    assert code == 202
    job_id = body["import_job_id"]
    outcome, thread = run_until_rows(client, settings, job_id)
    assert client.post(f"/api/jobs/{job_id}/cancel").status_code == 200
    thread.join(timeout=10)
    assert outcome == [JobStatus.cancelled]
    assert client.get(f"/api/datasets/{body['id']}").status_code == 404
    engine = make_engine(settings.resolved_database_url)
    with engine.connect() as conn:
        assert conn.scalar(select(func.count()).select_from(Demo)) == 0
        assert conn.scalar(select(func.count()).select_from(Segment)) == 0
    assert leftovers(settings) == []


def test_an_import_whose_workers_keep_dying_frees_its_name(
    client: TestClient, settings: Settings, demos: Path
) -> None:
    code, body = upload(client, demos, "lost")
    assert code == 202
    factory = make_session_factory(make_engine(settings.resolved_database_url))
    with session_scope(factory) as session:
        job = session.get(Job, body["import_job_id"])
        assert job is not None
        job.status, job.attempts, job.heartbeat_at = JobStatus.running, 3, utcnow() - timedelta(hours=1)
    with session_scope(factory) as session:
        assert reap_stale(session, stale_s=45, max_attempts=3) == []
    sweep_abandoned_imports(factory, settings.data_dir)  # what every reaper does each period
    with session_scope(factory) as session:
        assert session.get(Job, body["import_job_id"]).status == JobStatus.failed  # type: ignore[union-attr]
        assert session.scalar(select(Dataset).where(Dataset.name == "lost")) is None
    assert leftovers(settings) == []  # its upload went too


def test_a_small_file_is_still_registered_in_its_request(
    client: TestClient, settings: Settings, demos: Path
) -> None:
    settings.import_inline_mb = 1024  # the app holds this Settings object
    code, body = upload(client, demos, "small")
    assert (
        code == 201
        and body["status"] == "ready"
        and body["num_demos"] == 30
        and body["import_job_id"] is None
    )


def test_an_import_run_again_after_it_finished_leaves_the_dataset_as_it_is(
    client: TestClient, settings: Settings, demos: Path
) -> None:
    # The worker was lost between the dataset's "ready" and the job's "succeeded": the reaper
    # queues the job again, and the rerun must not touch what is done (its upload is gone).
    code, body = upload(client, demos, "done")
    assert code == 202 and JobRunner(settings).run(body["import_job_id"]) == JobStatus.succeeded
    camp = client.post("/api/campaigns", json={"name": "c", "dataset_id": body["id"], "fraction": 0.2})
    assert camp.status_code == 201
    factory = make_session_factory(make_engine(settings.resolved_database_url))
    with session_scope(factory) as session:
        job = session.get(Job, body["import_job_id"])
        assert job is not None
        job.status, job.result = JobStatus.queued, None
    assert JobRunner(settings).run(body["import_job_id"]) == JobStatus.succeeded
    again = client.get(f"/api/datasets/{body['id']}").json()
    assert again["status"] == "ready" and again["num_demos"] == 30
    assert client.get(f"/api/campaigns/{camp.json()['id']}").status_code == 200
    assert leftovers(settings) == ["done.hdf5", "done.json"]


def test_an_import_cancelled_while_queued_leaves_nothing(
    client: TestClient, settings: Settings, demos: Path
) -> None:
    code, body = upload(client, demos, "queued")
    assert code == 202 and leftovers(settings) != []  # the upload waits for its job
    labels = client.post(f"/api/datasets/{body['id']}/labels/import", json={"labels": {}})
    assert labels.status_code == 409  # nor labels, clips or demos before it is ready
    assert client.post(f"/api/datasets/{body['id']}/clips", json={"dir": "/tmp"}).status_code == 409
    assert client.get(f"/api/datasets/{body['id']}/demos").status_code == 409
    cancelled = client.post(f"/api/jobs/{body['import_job_id']}/cancel").json()
    assert cancelled["status"] == "cancelled"
    assert client.get(f"/api/datasets/{body['id']}").status_code == 404
    assert leftovers(settings) == []
    assert upload(client, demos, "queued")[0] == 202  # the name is free again


def test_an_import_whose_worker_shut_down_and_was_cancelled_leaves_nothing(
    client: TestClient, settings: Settings, demos: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from worker.runner import SHUTTING_DOWN

    slow_rows(monkeypatch)
    code, body = upload(client, demos, "shut")
    assert code == 202
    job_id = body["import_job_id"]
    outcome, thread = run_until_rows(client, settings, job_id)
    client.post(f"/api/jobs/{job_id}/cancel").raise_for_status()
    SHUTTING_DOWN.set()  # the shutdown's stop comes first: the import is left for the next worker...
    try:
        thread.join(timeout=10)
    finally:
        SHUTTING_DOWN.clear()
    assert outcome == [JobStatus.cancelled]  # ...but it was cancelled too: nothing is left
    assert client.get(f"/api/datasets/{body['id']}").status_code == 404
    assert leftovers(settings) == []
