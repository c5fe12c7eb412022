"""Jobs on the workers: submit -> running latency, and a batch on one worker against two.

    python bench/jobs_throughput.py [--jobs 4] [--steps 20480] [--latency-runs 5]

A fresh SQLite database and embedded broker (kombu's SQLAlchemy transport) in a temporary folder,
the API in-process, ``phirl worker`` processes as in production. Latency: an idle worker, one
tiny job at a time, from the 202 to the job's ``running`` (polled every 10 ms). Throughput: the
same batch of equal AIRL jobs on the fast task, first with one worker, then with two; reports
each wall time and their ratio (goal on two cores: two workers <= 0.55x one). Writes
``bench/out/jobs_throughput.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
OUT = ROOT / "bench" / "out"
ADMIN = "phirl_bench-admin"


def spec(dataset_id: int, steps: int) -> dict:
    return {
        "kind": "train",
        "algo": "airl",
        "dataset_id": dataset_id,
        "steps": steps,
        "n_envs": 2,
        "eval_episodes": 5,
        "ppo": {"n_steps": 256, "batch_size": 128, "n_epochs": 4},
    }


def run_batch(client, dataset_id: int, jobs: int, steps: int, verbose: bool = False) -> float:  # type: ignore[no-untyped-def]
    t0 = time.perf_counter()
    ids = [client.post("/api/jobs", json=spec(dataset_id, steps)).json()["id"] for _ in range(jobs)]
    while True:
        # One list call every 0.25 s: the bench's own polling must not take CPU from the workers
        # (four GETs every 0.1 s cost them about a tenth of a core on two cores).
        states = {j["id"]: j for j in client.get("/api/jobs").json() if j["id"] in ids}
        if all(j["status"] in ("succeeded", "failed", "cancelled") for j in states.values()):
            assert {j["status"] for j in states.values()} == {"succeeded"}, states
            if verbose:  # which worker ran what, when
                for i in ids:
                    j = states[i]
                    print(i, j["worker"], j["started_at"], j["finished_at"], j["result"]["train_time_s"])
            return time.perf_counter() - t0
        time.sleep(0.25)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--jobs", type=int, default=4)
    ap.add_argument("--steps", type=int, default=20_480)
    ap.add_argument("--latency-runs", type=int, default=5)
    ap.add_argument("--verbose", action="store_true", help="print each job's worker and times")
    ap.add_argument("--settle", type=float, default=0.0, help="seconds after the second worker is ready")
    args = ap.parse_args()
    from fastapi.testclient import TestClient

    from backend.core.config import Settings
    from backend.db.migrate import upgrade
    from backend.main import create_app
    from phirl.demos.generate import generate_fastlift
    from phirl.demos.hdf5 import write_dataset

    OUT.mkdir(exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        url = f"sqlite:///{root / 'phirl.db'}"
        broker = f"sqla+sqlite:///{root / 'broker.db'}"
        upgrade(url)
        env = {
            **os.environ,
            "PHIRL_DATA_DIR": str(root / "data"),
            "PHIRL_DATABASE_URL": url,
            "PHIRL_BROKER_URL": broker,
        }
        demos = root / "fl12.hdf5"
        write_dataset(demos, generate_fastlift("mh", 12, seed=0))
        settings = Settings(data_dir=root / "data", database_url=url, admin_token=ADMIN, broker_url=broker)
        workers: list[subprocess.Popen] = []

        def start_worker() -> None:
            log = open(root / f"worker{len(workers)}.log", "w")  # noqa: SIM115
            workers.append(
                subprocess.Popen(
                    [sys.executable, "-m", "backend.cli", "worker"], env=env, stdout=log, stderr=log
                )
            )

        try:
            with TestClient(create_app(settings)) as client:
                client.headers["Authorization"] = f"Bearer {ADMIN}"
                ds = client.post("/api/datasets", json={"path": str(demos), "name": "fl12"}).json()
                start_worker()
                run_batch(client, ds["id"], 1, 512)  # warm: imports, first connection
                latencies = []
                for _ in range(args.latency_runs):
                    t0 = time.perf_counter()
                    job = client.post("/api/jobs", json=spec(ds["id"], 512)).json()["id"]
                    while client.get(f"/api/jobs/{job}").json()["status"] == "queued":
                        time.sleep(0.01)
                    latencies.append(time.perf_counter() - t0)
                    while client.get(f"/api/jobs/{job}").json()["status"] == "running":
                        time.sleep(0.05)
                one = run_batch(client, ds["id"], args.jobs, args.steps, args.verbose)
                start_worker()
                log = root / f"worker{len(workers) - 1}.log"
                end = time.monotonic() + 60
                while "ready." not in log.read_text() and time.monotonic() < end:
                    time.sleep(0.05)
                time.sleep(args.settle)
                two = run_batch(client, ds["id"], args.jobs, args.steps, args.verbose)
        finally:
            for w in workers:
                w.terminate()
                w.wait(timeout=30)
    result = {
        "submit_to_running_median_s": round(float(np.median(latencies)), 3),
        "submit_to_running_max_s": round(float(np.max(latencies)), 3),
        "jobs": args.jobs,
        "steps_per_job": args.steps,
        "one_worker_s": round(one, 2),
        "two_workers_s": round(two, 2),
        "ratio_two_over_one": round(two / one, 3),
    }
    (OUT / "jobs_throughput.json").write_text(json.dumps(result, indent=2))
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
