"""Issue 17, 11: a job's round is bounded at submit (was: 256 envs x 65,536 steps, about 13 GB)."""

from __future__ import annotations

from pathlib import Path

from fastapi.testclient import TestClient

from phirl.common.limits import MAX_ROUND_TRANSITIONS


def test_a_train_or_tune_job_with_a_huge_round_is_refused(client: TestClient, demo_file: Path) -> None:
    ds = client.post("/api/datasets", json={"path": str(demo_file), "name": "j"}).json()["id"]
    huge = {"kind": "train", "algo": "airl", "dataset_id": ds, "n_envs": 256, "ppo": {"n_steps": 65_536}}
    r = client.post("/api/jobs", json=huge)
    assert r.status_code == 422 and "transitions a round" in r.text
    edge = {**huge, "n_envs": 2, "ppo": {"n_steps": MAX_ROUND_TRANSITIONS // 2, "batch_size": 64}}
    assert client.post("/api/jobs", json=edge).status_code == 202  # the largest round allowed
    tune = {
        "algo": "airl",
        "dataset_id": ds,
        "trials": 2,
        "base": {"total_steps": 1000, "eval_every": 1, "n_envs": 8},
        "params": {"ppo.n_steps": {"low": 64, "high": 65_536}},
    }
    r = client.post("/api/tunes", json=tune)
    assert r.status_code == 422 and "largest round" in r.text
    assert [j["id"] for j in client.get("/api/jobs").json()] == [1]  # only the allowed one queued
