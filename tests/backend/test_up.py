"""`phirl up` (the README's default): a killed worker comes back and its job ends; no orphans.

Issue 17, 7: the job stayed "running" forever after its worker was killed, and killing `phirl up`
left the worker running (each restart added another).
"""

from __future__ import annotations

import itertools
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import httpx
import pytest

from backend.core.supervisor import Supervisor
from backend.db.migrate import upgrade
from phirl.demos.generate import generate_fastlift
from phirl.demos.hdf5 import write_dataset
from tests.frontend.live import free_port

pytestmark = pytest.mark.slow

ADMIN = "phirl_up-admin-token-long-enough"


def alive(pid: int) -> bool:
    """Whether ``pid`` runs (a zombie nobody reaped yet counts as gone)."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, ProcessLookupError):
        return False
    return state not in ("Z", "X")


def worker_pids(log: Path) -> list[int]:
    return [int(p) for p in re.findall(r"worker started \(pid (\d+)\)", log.read_text())]


def wait_until(predicate, timeout: float, what: str) -> None:  # type: ignore[no-untyped-def]
    end = time.monotonic() + timeout
    while not predicate():
        assert time.monotonic() < end, f"timed out waiting for {what}"
        time.sleep(0.1)


def test_up_restarts_a_killed_worker_and_its_worker_dies_with_it(tmp_path: Path) -> None:
    url = f"sqlite:///{tmp_path / 'phirl.db'}"
    upgrade(url)
    port = free_port()
    env = {
        **os.environ,
        "PHIRL_DATA_DIR": str(tmp_path / "data"),
        "PHIRL_DATABASE_URL": url,
        "PHIRL_ADMIN_TOKEN": ADMIN,
        "PHIRL_JOB_STALE_S": "3",
        "PHIRL_WORKER_WARMUP": "false",
    }
    log = tmp_path / "up.log"
    with log.open("w") as out:
        up = subprocess.Popen(
            [sys.executable, "-m", "backend.cli", "up", "--port", str(port)], env=env, stdout=out, stderr=out
        )
    api = httpx.Client(base_url=f"http://127.0.0.1:{port}", headers={"Authorization": f"Bearer {ADMIN}"})
    try:
        wait_until(lambda: worker_pids(log), 30, "the worker")

        def healthy() -> bool:
            try:
                return api.get("/api/health").status_code == 200
            except httpx.HTTPError:
                return False

        wait_until(healthy, 60, "the API")
        demos = tmp_path / "fl4.hdf5"
        write_dataset(demos, generate_fastlift("mh", 4, seed=0))
        ds = api.post("/api/datasets", json={"path": str(demos), "name": "fl4"}).raise_for_status().json()
        spec = {
            "kind": "train",
            "algo": "airl",
            "dataset_id": ds["id"],
            "steps": 40 * 256,
            "n_envs": 2,
            "eval_episodes": 2,
            "ppo": {"n_steps": 128, "batch_size": 64, "n_epochs": 1},
            "airl": {"disc_batch_size": 64},
        }
        job_id = api.post("/api/jobs", json=spec).raise_for_status().json()["id"]
        wait_until(lambda: len(api.get(f"/api/jobs/{job_id}/metrics").json()) >= 2, 90, "two rounds")

        # SIGKILL the worker mid-job: `up` starts another, and the job ends on it
        first = worker_pids(log)[0]
        os.kill(first, signal.SIGKILL)
        wait_until(lambda: len(worker_pids(log)) == 2, 30, "a new worker")
        assert "worker died (signal 9)" in log.read_text()
        end = time.monotonic() + 120
        while (job := api.get(f"/api/jobs/{job_id}").json())["status"] not in ("succeeded", "failed"):
            assert time.monotonic() < end, f"job still {job['status']}"
            time.sleep(0.3)
        assert job["status"] == "succeeded" and job["attempts"] == 2, job["error"]

        # SIGKILL `up` itself (no clean-up runs): its worker notices and exits
        second = worker_pids(log)[1]
        assert alive(second)
        up.kill()
        up.wait()
        wait_until(lambda: not alive(second), 20, "the orphaned worker to exit")
    finally:
        api.close()
        if up.poll() is None:
            up.kill()
        for pid in worker_pids(log):
            if alive(pid):
                os.kill(pid, signal.SIGKILL)


def test_the_supervisor_backs_off_a_child_that_keeps_dying_and_stops_on_close(tmp_path: Path) -> None:
    events: list[str] = []
    dying = Supervisor([sys.executable, "-c", "raise SystemExit(3)"], on_event=events.append, backoff_s=0.1)
    dying.start()
    wait_until(lambda: dying.starts >= 4, 15, "four starts")
    dying.close()
    died = [e for e in events if "died" in e]
    delays = [float(re.search(r"again in ([\d.]+) s", e).group(1)) for e in died]  # type: ignore[union-attr]
    assert "exit 3" in died[0] and delays[0] == 0.1
    assert all(b > a for a, b in itertools.pairwise(delays[:3]))  # ever more slowly
    starts = dying.starts
    time.sleep(0.5)
    assert dying.starts == starts  # closed: never started again

    # a child that ends "cleanly" without being asked (a plain kill: Celery exits 0) comes back too
    events.clear()
    clean = Supervisor([sys.executable, "-c", "pass"], on_event=events.append, backoff_s=0.1)
    clean.start()
    wait_until(lambda: clean.starts >= 2, 10, "a restart")
    clean.close()
    assert any("exit 0" in e for e in events)
