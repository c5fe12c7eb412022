"""Experiments over REST on SQLite and Postgres: planning, refusals, follow-up, report, cancel.

No worker here (tests/worker/test_jobs_e2e.py runs a grid on a real one): the runs' results are
written into the database as a worker would write them, so the report's numbers can be checked.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient
from scipy import stats

from backend.db.models import Job, JobStatus
from backend.db.session import session_scope


def _seed(client: TestClient, demo_file: Path) -> tuple[int, int, int]:
    """A dataset, a progress campaign and a preference campaign over it."""
    ds = client.post("/api/datasets", json={"path": str(demo_file), "name": "fl12"}).json()
    who = client.post("/api/annotators", json={"name": "ann", "role": "annotator"}).json()
    base = {"dataset_id": ds["id"], "fraction": 0.5, "seed": 0, "members": [who["id"]]}
    progress = client.post("/api/campaigns", json={"name": "p", **base}).json()
    prefs = client.post("/api/campaigns", json={"name": "q", "mode": "preference", "pairs": 4, **base}).json()
    # a label and an answer, so that the runs have something to take (else the grid is refused)
    head = {"Authorization": f"Bearer {who['token']}"}
    item = client.get("/api/queue/next", params={"campaign_id": progress["id"]}, headers=head).json()
    label = {"segment_id": item["segment"]["id"], "campaign_id": progress["id"], "value": 30}
    client.post("/api/labels/progress", json=label, headers=head).raise_for_status()
    pair = client.get("/api/queue/next-pair", params={"campaign_id": prefs["id"]}, headers=head).json()
    answer = {"pair_id": pair["pair_id"], "choice": "left"}
    client.post("/api/labels/preference", json=answer, headers=head).raise_for_status()
    return ds["id"], progress["id"], prefs["id"]


def _grid(dataset_id: int, campaign_id: int, prefs_id: int, **kw: Any) -> dict[str, Any]:
    return {
        "name": "grid",
        "datasets": [
            {
                "name": "mh",
                "dataset_id": dataset_id,
                "campaign_id": campaign_id,
                "preference_campaign_id": prefs_id,
            }
        ],
        "methods": ["phirl", "airl", "pref"],
        "seeds": [0, 1],
        "annotated_fractions": [0.2, 0.5],
        "ablations": ["none", "delta"],
        "base": {"steps": 4096, "n_envs": 2, "ppo": {"n_steps": 128}},
        "per_method": {"airl": {"ppo": {"n_epochs": 3}}},
        **kw,
    }


def test_a_grid_becomes_one_job_per_run(client: TestClient, demo_file: Path) -> None:
    ids = _seed(client, demo_file)
    r = client.post("/api/experiments", json=_grid(*ids))
    assert r.status_code == 202, r.text
    accepted = r.json()
    # phirl: default, no-delta, f0.5; airl; pref -- x 2 seeds
    assert len(accepted["job_ids"]) == 10
    exp = client.get(f"/api/experiments/{accepted['id']}").json()
    assert exp["counts"]["queued"] == 10 and exp["progress"] == 0.0
    job = client.get(f"/api/jobs/{accepted['job_ids'][0]}").json()  # a run's job names its experiment
    assert job["experiment_id"] == accepted["id"] and job["experiment_run"].count("/") == 2
    cells = {(run["variant"], run["seed"]): run["job_id"] for run in exp["runs"]}
    assert set(cells) == {
        (v, s) for v in ("phirl", "phirl-no-delta", "phirl-f0.5", "airl", "pref") for s in (0, 1)
    }
    specs = {key: client.get(f"/api/jobs/{job_id}").json()["spec"] for key, job_id in cells.items()}
    _, campaign_id, prefs_id = ids
    ablated = specs[("phirl-no-delta", 1)]
    assert (
        ablated["align"]["lambda_delta"] == 0.0
        and ablated["annotated_fraction"] == 0.2
        and ablated["seed"] == 1
    )
    assert (
        specs[("phirl-f0.5", 0)]["annotated_fraction"] == 0.5
        and specs[("phirl-f0.5", 0)]["align"]["lambda_delta"] == 1.0
    )
    assert (
        specs[("phirl", 0)]["campaign_id"] == campaign_id
        and specs[("phirl", 0)]["preference_campaign_id"] is None
    )
    assert (
        specs[("pref", 0)]["preference_campaign_id"] == prefs_id and specs[("pref", 0)]["campaign_id"] is None
    )
    assert specs[("airl", 0)]["campaign_id"] is None
    assert specs[("airl", 0)]["ppo"]["n_epochs"] == 3 and specs[("airl", 0)]["ppo"]["n_steps"] == 128
    assert specs[("phirl", 0)]["ppo"]["n_epochs"] == 10 and all(s["steps"] == 4096 for s in specs.values())
    assert client.get("/api/experiments").json()[0]["id"] == accepted["id"]

    # nothing finished: an empty table, every run missing, no figure yet
    report = client.get(f"/api/experiments/{accepted['id']}/report").json()
    assert report["rows"] == [] and report["missing_runs"] == 10
    assert client.get(f"/api/experiments/{accepted['id']}/report.png").status_code == 409

    # the runs finish as a worker would record them (phirl 10 and 20, airl 1 and 3, ...)
    finished = {("phirl", 0): 10.0, ("phirl", 1): 20.0, ("airl", 0): 1.0, ("airl", 1): 3.0, ("pref", 0): 5.0}
    factory = client.app.state.session_factory  # type: ignore[attr-defined]
    with session_scope(factory) as session:
        for key, ret in finished.items():
            job = session.get(Job, cells[key])
            assert job is not None
            job.status, job.progress = JobStatus.succeeded, 1.0
            job.result = {"eval_return": ret, "eval_success": ret / 20}
        session.get(Job, cells[("pref", 1)]).status = JobStatus.failed  # type: ignore[union-attr]
    report = client.get(f"/api/experiments/{accepted['id']}/report").json()
    rows = {r["variant"]: r for r in report["rows"]}
    assert report["missing_runs"] == 5 and set(rows) == {"phirl", "airl", "pref"}
    assert rows["phirl"]["return_mean"] == 15.0 and rows["phirl"]["return_std"] == pytest.approx(
        7.0711, abs=1e-4
    )
    assert rows["airl"]["success_mean"] == pytest.approx(0.1)
    # against phirl, the variant first: diff = 2 - 15 = -13; Welch t = -13 / sqrt(2/2 + 50/2) = -2.5495,
    # df = 26^2 / (1^2 + 25^2) = 1.0799; Hedges g = -13 / sqrt((2 + 50) / 2) * (1 - 3 / 7) = -1.4569
    airl = rows["airl"]
    assert airl["t"] == pytest.approx(-2.5495, abs=1e-4) and rows["pref"]["t"] is None
    assert airl["diff"] == -13.0 and airl["df"] == pytest.approx(676 / 626)
    half = stats.t.ppf(0.975, 676 / 626) * np.sqrt(26)
    assert (airl["ci_low"], airl["ci_high"]) == (pytest.approx(-13 - half), pytest.approx(-13 + half))
    assert airl["hedges_g"] == pytest.approx(-1.4569, abs=1e-4) and airl["seeds_needed"] >= 2
    assert airl["success_diff"] == pytest.approx(0.1 - 0.75) and airl["success_p"] is not None
    # paired by the runs' seeds (0 and 1): 1 - 10 = -9, 3 - 20 = -17, t = -13 / (sqrt(32) / sqrt(2))
    assert (airl["paired_n"], airl["paired_diff"]) == (2, -13.0)
    assert airl["paired_p"] == pytest.approx(2 * stats.t.sf(13 / 4, 1))
    assert rows["phirl"]["diff"] is None and rows["phirl"]["best_runs"] == 0
    assert report["primary_metric"].startswith("final policy") and report["reference"] == "phirl"
    png = client.get(f"/api/experiments/{accepted['id']}/report.png")
    assert (
        png.status_code == 200
        and png.headers["content-type"] == "image/png"
        and png.content[:4] == b"\x89PNG"
    )
    exp = client.get(f"/api/experiments/{accepted['id']}").json()
    assert exp["counts"] == {"queued": 4, "running": 0, "succeeded": 5, "failed": 1, "cancelled": 0}
    run = next(r for r in exp["runs"] if (r["variant"], r["seed"]) == ("airl", 1))
    assert (run["eval_return"], run["eval_success"], run["status"]) == (3.0, 0.15, "succeeded")

    # cancel: the queued runs at once, the finished ones stay
    cancelled = client.post(f"/api/experiments/{accepted['id']}/cancel").json()
    assert cancelled["counts"] == {"queued": 0, "running": 0, "succeeded": 5, "failed": 1, "cancelled": 4}


def test_seeds_by_variant_gives_the_headline_pair_more_seeds(client: TestClient, demo_file: Path) -> None:
    ids = _seed(client, demo_file)
    grid = {**_grid(*ids), "seeds_by_variant": {"phirl": [0, 1, 2, 3], "airl": [0, 1, 2, 3]}}
    r = client.post("/api/experiments", json=grid)
    assert r.status_code == 202, r.text
    exp = client.get(f"/api/experiments/{r.json()['id']}").json()
    seeds: dict[str, list[int]] = {}
    for run in exp["runs"]:
        seeds.setdefault(run["variant"], []).append(run["seed"])
    assert {v: sorted(s) for v, s in seeds.items()} == {
        "phirl": [0, 1, 2, 3],
        "airl": [0, 1, 2, 3],
        "phirl-no-delta": [0, 1],
        "phirl-f0.5": [0, 1],
        "pref": [0, 1],
    }


def test_bad_grids_are_refused_whole_with_nothing_queued(client: TestClient, demo_file: Path) -> None:
    ids = _seed(client, demo_file)
    campaign_id = ids[1]
    grid = _grid(*ids)
    bad: list[tuple[dict[str, Any], int, str]] = [
        ({"base": {"stepz": 5}}, 422, "stepz"),
        ({"base": {"steps": 0}}, 422, "base"),
        ({"per_method": {"airl": {"n_envs": 0}}}, 422, "per_method"),
        ({"base": {"seed": 3}}, 422, "set by the experiment"),
        ({"seeds": [0, 0]}, 422, "each value once"),
        ({"methods": ["gail"]}, 422, "methods"),
        ({"ablations": ["shaping"]}, 422, "ablations"),
        ({"annotated_fractions": [0.0]}, 422, "annotated_fractions"),
        (
            {
                "seeds": list(range(100)),
                "methods": ["phirl", "airl", "pref", "ppo", "rank2reward", "airlpref"],
            },
            422,
            "more than 500",
        ),
        ({"datasets": [{**grid["datasets"][0], "campaign_id": None}]}, 422, "give campaign_id"),
        (
            {"datasets": [{**grid["datasets"][0], "preference_campaign_id": campaign_id}]},
            422,
            "not a preference campaign",
        ),
        ({"datasets": [{**grid["datasets"][0], "dataset_id": 999}]}, 404, "dataset 999"),
        ({"datasets": [{**grid["datasets"][0], "name": "m h"}]}, 422, "name"),
        ({"datasets": []}, 422, "datasets"),
        ({"seeds_by_variant": {"phirl-f0.3": [0, 1]}}, 422, "no such variant"),
        ({"seeds_by_variant": {"airl": []}}, 422, "seeds_by_variant"),
        ({"seeds_by_variant": {"airl": [0, 0]}}, 422, "seeds_by_variant.airl: each value once"),
    ]
    for change, code, text in bad:
        r = client.post("/api/experiments", json={**grid, **change})
        assert r.status_code == code and text in r.text, (change, r.status_code, r.text)
    r = client.post("/api/experiments", json={**grid, "base": {"stepz": 5}})
    assert r.json()["detail"][0]["loc"][:2] == ["body", "base"]
    r = client.post("/api/experiments", json={**grid, "per_method": {"airl": {"n_envs": 0}}})
    assert r.json()["detail"][0]["loc"][:4] == ["body", "per_method", "airl", "n_envs"]
    assert client.get("/api/jobs").json() == [] and client.get("/api/experiments").json() == []
    assert client.get("/api/experiments/5").status_code == 404


def test_the_broker_down_leaves_no_run_looking_queued(
    client: TestClient, demo_file: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import backend.services.jobs as jobs_service

    sent: list[int] = []

    def flaky(_url: str, job_id: int) -> None:
        if len(sent) == 3:
            raise ConnectionError("broker unreachable")
        sent.append(job_id)

    monkeypatch.setattr(jobs_service, "enqueue", flaky)
    r = client.post("/api/experiments", json=_grid(*_seed(client, demo_file)))
    assert r.status_code == 503 and "7 of 10" in r.text
    exp = client.get("/api/experiments").json()[0]
    assert exp["counts"]["queued"] == 3 and exp["counts"]["failed"] == 7
    assert {run["job_id"] for run in exp["runs"] if run["status"] == "queued"} == set(sent)


def test_the_api_knows_every_method_and_ablation_the_library_has() -> None:
    from typing import get_args

    from backend.api.schemas import Ablation, Algo, TrainJob
    from phirl.algos import ALGOS
    from phirl.experiment import ABLATIONS

    assert get_args(Algo) == ALGOS and get_args(TrainJob.model_fields["algo"].annotation) == ALGOS
    assert get_args(Ablation) == tuple(ABLATIONS)


def test_a_grid_with_max_gold_error_records_whom_each_run_leaves_out(
    client: TestClient, demo_file: Path
) -> None:
    # issue 20: an experiment's runs resolve max_gold_error at submission, as a train job does
    ds, progress, prefs = _seed(client, demo_file)
    segments = client.get(f"/api/campaigns/{progress}/label-table").json()
    client.post(
        f"/api/campaigns/{progress}/gold",
        json={"items": [{"segment_id": segments[0]["segment_id"], "value": 90}]},
    )
    r = client.post(
        "/api/experiments", json=_grid(ds, progress, prefs, base={"steps": 4096, "max_gold_error": 10.0})
    )
    assert r.status_code == 422 and "no usable progress labels" in r.text  # the only annotator is 60 off
    r = client.post(
        "/api/experiments", json=_grid(ds, progress, prefs, base={"steps": 4096, "max_gold_error": 70.0})
    )
    assert r.status_code == 202, r.text
    specs = [client.get(f"/api/jobs/{j}").json()["spec"] for j in r.json()["job_ids"]]
    progress_runs = [s for s in specs if s["campaign_id"] is not None]
    assert progress_runs and all(s["excluded_annotators"] == [] for s in progress_runs)
