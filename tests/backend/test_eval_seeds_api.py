"""Evaluation seeds at submit, on SQLite and Postgres: never a demo's reset seed, nothing queued.

``demo_file`` (the conftest's 12 demos, ``generate_fastlift(seed=0)``) records reset seeds 0..11.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import h5py
from fastapi.testclient import TestClient

from backend.db.models import Job, JobKind, JobStatus
from backend.db.session import session_scope
from phirl.evaluate import FINAL_FIRST_SEED, SELECTION_FIRST_SEED


def _dataset(client: TestClient, path: Path, name: str = "fl12") -> int:
    r = client.post("/api/datasets", json={"path": str(path), "name": name})
    assert r.status_code == 201, r.text
    return int(r.json()["id"])


def _text(r) -> str:  # type: ignore[no-untyped-def]
    return " ".join(r.text.split())


def test_train_jobs_whose_evaluation_seeds_are_demos_are_refused(
    client: TestClient, demo_file: Path, tmp_path: Path
) -> None:
    ds = _dataset(client, demo_file)
    job = {"kind": "train", "algo": "airl", "dataset_id": ds, "eval_episodes": 10}
    r = client.post("/api/jobs", json={**job, "eval_first_seed": 5})
    assert r.status_code == 422, r.text
    assert "evaluation seeds 5..14 overlap 7 demo reset seeds (5, 6, 7, ...)" in _text(r)
    assert "choose seeds from 2000000000" in _text(r)
    r = client.post("/api/jobs", json={**job, "selection_first_seed": 0})
    assert r.status_code == 422 and "selection seeds 0..19 overlap 12 demo reset seeds" in _text(r)
    r = client.post("/api/jobs", json={**job, "eval_first_seed": 1000, "selection_first_seed": 1005})
    assert r.status_code == 422 and "overlap 5 selection seeds" in _text(r)
    for bad in (-1, 2**32 - 1_000_000, 2**40):  # bounded like any field
        assert client.post("/api/jobs", json={**job, "eval_first_seed": bad}).status_code == 422
    assert client.get("/api/jobs").json() == []  # nothing queued

    r = client.post("/api/jobs", json=job)
    assert r.status_code == 202, r.text
    spec = client.get(f"/api/jobs/{r.json()['id']}").json()["spec"]
    assert (
        spec["eval_first_seed"] == FINAL_FIRST_SEED and spec["selection_first_seed"] == SELECTION_FIRST_SEED
    )

    # a file that does not record its reset seeds (an imported robomimic file) cannot be checked
    blind = tmp_path / "blind.hdf5"
    shutil.copyfile(demo_file, blind)
    with h5py.File(blind, "a") as f:
        for name in f["data"]:
            del f["data"][name].attrs["reset_seed"]
    other = _dataset(client, blind, "blind")
    assert (
        client.post("/api/jobs", json={**job, "dataset_id": other, "eval_first_seed": 5}).status_code == 202
    )


def test_evaluate_jobs_default_to_the_run_s_final_seeds_and_refuse_demos(
    client: TestClient, settings: object, demo_file: Path, tmp_path: Path
) -> None:
    from backend.db.session import make_engine, make_session_factory

    settings.data_dir.mkdir(parents=True, exist_ok=True)  # type: ignore[attr-defined]  # the broker's file
    run = tmp_path / "run"
    run.mkdir()
    (run / "policy.zip").write_bytes(b"not looked at at submit")
    config = {"demos": str(demo_file), "eval_first_seed": FINAL_FIRST_SEED, "eval_every": 0, "bc_epochs": 0}
    (run / "config.json").write_text(json.dumps(config))
    factory = make_session_factory(make_engine(settings.resolved_database_url))  # type: ignore[attr-defined]
    with session_scope(factory) as session:
        train = Job(kind=JobKind.train, spec={}, status=JobStatus.succeeded, out_dir=str(run))
        session.add(train)
        session.flush()
        train_id = train.id
    job = {"kind": "evaluate", "train_job_id": train_id, "episodes": 20}
    r = client.post("/api/jobs", json={**job, "first_seed": 1})
    assert r.status_code == 422, r.text
    assert "evaluation seeds 1..20 overlap 11 demo reset seeds (1, 2, 3, ...)" in _text(r)
    assert client.get("/api/jobs").json()[0]["id"] == train_id and len(client.get("/api/jobs").json()) == 1

    r = client.post("/api/jobs", json=job)
    assert r.status_code == 202, r.text
    assert client.get(f"/api/jobs/{r.json()['id']}").json()["spec"]["first_seed"] is None  # the run's own
    assert client.post("/api/jobs", json={**job, "first_seed": 12}).status_code == 202

    (run / "config.json").unlink()
    r = client.post("/api/jobs", json=job)
    assert r.status_code == 409 and "config.json" in r.text


def test_experiments_whose_evaluation_seeds_are_demos_are_refused_whole(
    client: TestClient, demo_file: Path
) -> None:
    ds = _dataset(client, demo_file)
    grid = {
        "name": "grid",
        "datasets": [{"name": "mh", "dataset_id": ds}],
        "methods": ["airl", "ppo"],
        "seeds": [0, 1],
        "base": {"steps": 4096, "n_envs": 2},
    }
    r = client.post("/api/experiments", json={**grid, "per_method": {"ppo": {"eval_first_seed": 3}}})
    assert r.status_code == 422, r.text
    [error] = r.json()["detail"]
    assert error["loc"] == ["body", "datasets", "0"]
    assert "dataset 'mh'" in error["msg"] and "run mh/ppo/seed0" in error["msg"]
    assert "evaluation seeds 3..102 overlap 9 demo reset seeds" in error["msg"]
    assert client.get("/api/jobs").json() == [] and client.get("/api/experiments").json() == []
    assert client.post("/api/experiments", json=grid).status_code == 202
