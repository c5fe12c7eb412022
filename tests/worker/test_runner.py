"""JobRunner without Celery: a cancel in any phase, and a worker's shutdown, stop a job at once.

Jobs are submitted over the API (TestClient; the broker is a SQLite file nobody reads) and run by
a :class:`JobRunner` in a thread, as a worker would.
"""

from __future__ import annotations

import multiprocessing
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient
from sqlalchemy import text

from backend.core.config import Settings
from backend.db.migrate import upgrade
from backend.db.session import make_engine
from backend.main import create_app
from phirl.demos.generate import generate_fastlift
from phirl.demos.hdf5 import write_dataset
from worker.runner import SHUTTING_DOWN, JobRunner

pytestmark = pytest.mark.slow

ADMIN = "phirl_runner-admin"
TINY = {
    "kind": "train",
    "algo": "airl",
    "n_envs": 2,
    "ppo": {"n_steps": 64, "batch_size": 64, "n_epochs": 1},
    "airl": {"disc_batch_size": 64},
}


@pytest.fixture
def settings(tmp_path: Path) -> Settings:
    url = f"sqlite:///{tmp_path / 'phirl.db'}"
    upgrade(url)
    return Settings(
        data_dir=tmp_path / "data",
        database_url=url,
        admin_token=ADMIN,
        broker_url=f"sqla+sqlite:///{tmp_path / 'broker.db'}",
        worker_cores=2,  # env processes: the worker collector, evaluation inside them
    )


@pytest.fixture
def client(settings: Settings, tmp_path: Path) -> Iterator[TestClient]:
    with TestClient(create_app(settings)) as c:
        c.headers["Authorization"] = f"Bearer {ADMIN}"
        demos = tmp_path / "fl4.hdf5"
        write_dataset(demos, generate_fastlift("mh", 4, seed=0))
        c.post("/api/datasets", json={"path": str(demos), "name": "fl4"}).raise_for_status()
        yield c


class Running:
    """``JobRunner.run(job_id)`` in a thread; ``status`` once it returned."""

    def __init__(self, runner: JobRunner, job_id: int) -> None:
        self.status: Any = None
        self.thread = threading.Thread(target=self._run, args=(runner, job_id), daemon=True)
        self.thread.start()

    def _run(self, runner: JobRunner, job_id: int) -> None:
        self.status = runner.run(job_id)

    def ended_within(self, seconds: float) -> float:
        """Seconds it took to return (fails the test after ``seconds``)."""
        t0 = time.monotonic()
        self.thread.join(timeout=seconds)
        assert not self.thread.is_alive(), f"the job did not stop within {seconds} s"
        return time.monotonic() - t0  # 0.1-0.35 s measured beside a training study and CI


def wait_until(predicate: Any, timeout: float = 60.0) -> None:
    end = time.monotonic() + timeout
    while not predicate():
        assert time.monotonic() < end, "timed out"
        time.sleep(0.05)


def submit(client: TestClient, **spec: Any) -> int:
    ds = client.get("/api/datasets").json()[0]["id"]
    r = client.post("/api/jobs", json={**TINY, "dataset_id": ds, **spec})
    assert r.status_code == 202, r.text
    return int(r.json()["id"])


def test_a_cancel_during_the_final_evaluation_stops_it_within_a_second(
    client: TestClient, settings: Settings
) -> None:
    # issue 17, 6: 10,000 final evaluation episodes, cancelled 3 s in, ran 202 s more and "succeeded"
    job_id = submit(client, steps=128, eval_episodes=10_000)
    running = Running(JobRunner(settings), job_id)
    wait_until(lambda: client.get(f"/api/jobs/{job_id}").json()["progress"] == 1.0)  # training done
    time.sleep(1.0)  # well into the evaluation
    assert running.thread.is_alive()
    assert client.post(f"/api/jobs/{job_id}/cancel").status_code == 200
    took = running.ended_within(10)
    job = client.get(f"/api/jobs/{job_id}").json()
    assert running.status.value == "cancelled" and job["status"] == "cancelled" and job["result"] is None
    assert took < 2.5  # the watcher reads the row every 0.5 s; a fastlift episode is milliseconds
    assert multiprocessing.active_children() == []  # its env processes ended with it


def test_a_cancel_stops_an_evaluate_job_and_a_long_round(client: TestClient, settings: Settings) -> None:
    trained = submit(client, steps=128, eval_episodes=1)
    assert JobRunner(settings).run(trained).value == "succeeded"
    # an evaluate job between its episodes
    eval_id = client.post(
        "/api/jobs", json={"kind": "evaluate", "train_job_id": trained, "episodes": 10_000}
    ).json()["id"]
    running = Running(JobRunner(settings), eval_id)
    wait_until(lambda: client.get(f"/api/jobs/{eval_id}").json()["progress"] > 0)
    client.post(f"/api/jobs/{eval_id}/cancel").raise_for_status()
    assert running.ended_within(10) < 2.5 and running.status.value == "cancelled"
    # a round far longer than a second (one env, 60k steps): stopped inside it, not after it
    long_id = submit(
        client, steps=10_000_000, n_envs=1, ppo={"n_steps": 64_000, "batch_size": 64, "n_epochs": 1}
    )
    running = Running(JobRunner(settings), long_id)
    wait_until(lambda: client.get(f"/api/jobs/{long_id}").json()["status"] == "running")
    time.sleep(1.0)
    client.post(f"/api/jobs/{long_id}/cancel").raise_for_status()
    assert running.ended_within(10) < 2.5 and running.status.value == "cancelled"
    assert client.get(f"/api/jobs/{long_id}/metrics").json() == []  # still in its first round
    assert multiprocessing.active_children() == []


def test_a_shutdown_puts_the_job_back_and_the_next_worker_resumes_it(
    client: TestClient, settings: Settings
) -> None:
    job_id = submit(client, steps=40 * 128, eval_episodes=2)
    running = Running(JobRunner(settings), job_id)
    wait_until(lambda: len(client.get(f"/api/jobs/{job_id}/metrics").json()) >= 3)
    SHUTTING_DOWN.set()  # what worker.tasks does on SIGTERM
    try:
        took = running.ended_within(10)
    finally:
        SHUTTING_DOWN.clear()
    job = client.get(f"/api/jobs/{job_id}").json()
    assert running.status.value == "queued" and job["status"] == "queued" and job["attempts"] == 0
    assert took < 2.5
    # a message for it is in the broker again (kombu's SQLAlchemy transport: table kombu_message)
    broker = make_engine(settings.resolved_broker_url.removeprefix("sqla+"))
    with broker.connect() as conn:
        messages = [m for (m,) in conn.execute(text("SELECT payload FROM kombu_message"))]
    assert sum(f"[{job_id}]" in m for m in messages) == 2  # the submit's, and the shutdown's
    rounds_before = len(client.get(f"/api/jobs/{job_id}/metrics").json())

    assert JobRunner(settings).run(job_id).value == "succeeded"
    job = client.get(f"/api/jobs/{job_id}").json()
    assert job["attempts"] == 1 and job["result"]["steps"] >= 40 * 128
    rounds = [m["round"] for m in client.get(f"/api/jobs/{job_id}/metrics").json()]
    assert rounds == list(range(1, 41)) and rounds_before >= 3  # resumed: no round twice


def test_a_cancelled_job_that_was_put_back_is_not_run_again(client: TestClient, settings: Settings) -> None:
    job_id = submit(client, steps=10_000_000)
    running = Running(JobRunner(settings), job_id)
    wait_until(lambda: len(client.get(f"/api/jobs/{job_id}/metrics").json()) >= 1)
    client.post(f"/api/jobs/{job_id}/cancel").raise_for_status()
    SHUTTING_DOWN.set()
    try:
        running.ended_within(10)
    finally:
        SHUTTING_DOWN.clear()
    assert client.get(f"/api/jobs/{job_id}").json()["status"] == "cancelled"


def test_a_stop_lands_inside_a_subprocess_rollout_and_leaves_no_env_process(tmp_path: Path) -> None:
    # Lift and Can jobs run their envs in processes and collect whole rollouts there; a stop must
    # land while the job's thread waits for one (the waits poll in 0.1 s slices) and the clean-up
    # must end every env process. The fast task on a subprocess vec env stands in for robosuite.
    from phirl.train import PPOConfig, TrainConfig, Trainer
    from worker.stopping import JobCancelled, raise_in_thread

    demos = tmp_path / "fl2.hdf5"
    write_dataset(demos, generate_fastlift("mh", 2, seed=0))
    config = TrainConfig(
        algo="airl",
        demos=str(demos),
        total_steps=10_000_000,
        n_envs=2,
        vec_env="subproc",
        vec_processes=2,
        collector="workers",
        eval_every=0,
        ppo=PPOConfig(n_steps=60_000, batch_size=64, n_epochs=1),  # a round of seconds
    )
    trainer = Trainer(config, tmp_path / "run")
    assert trainer.collector_kind == "workers" and multiprocessing.active_children()
    outcome: list[str] = []

    def run() -> None:
        try:
            trainer.run()
        except JobCancelled:
            outcome.append("cancelled")
        finally:
            trainer.close()

    thread = threading.Thread(target=run)
    thread.start()
    time.sleep(1.5)  # inside the first rollout
    t0 = time.monotonic()
    raise_in_thread(thread.ident, JobCancelled)  # type: ignore[arg-type]
    thread.join(timeout=20)
    assert outcome == ["cancelled"] and time.monotonic() - t0 < 5.0
    assert multiprocessing.active_children() == []
    assert not (tmp_path / "run" / "metrics.jsonl").read_text()  # still in its first round


def test_a_cancel_that_a_library_turned_into_its_own_error_ends_the_job_cancelled(
    client: TestClient, settings: Settings, monkeypatch: pytest.MonkeyPatch
) -> None:
    # CI: a cancel landed in a Postgres write, the write's rollback then raised, and the job was
    # reported "failed". The stop, not the error it became, is the job's end.
    def train(self: JobRunner, job_id: int, spec: dict[str, Any], out: Path) -> dict[str, Any]:
        try:
            while True:
                self._update(job_id, progress=0.001)
                time.sleep(0.01)
        except BaseException as exc:
            raise RuntimeError("can't rollback: the connection is in a bad state") from exc

    monkeypatch.setattr(JobRunner, "_train", train)
    job_id = submit(client, steps=128)
    running = Running(JobRunner(settings), job_id)
    wait_until(lambda: client.get(f"/api/jobs/{job_id}").json()["progress"] > 0)
    client.post(f"/api/jobs/{job_id}/cancel").raise_for_status()
    running.ended_within(10)
    job = client.get(f"/api/jobs/{job_id}").json()
    assert running.status.value == "cancelled" and job["status"] == "cancelled" and job["error"] is None


def test_a_sac_job_trains_with_sac_and_keeps_its_buffer(client: TestClient, settings: Settings) -> None:
    sac = {"steps_per_round": 32, "learning_starts": 64, "batch_size": 32, "net_arch": [32, 32]}
    job_id = submit(client, steps=4 * 64, eval_episodes=1, learner="sac", sac=sac)
    assert JobRunner(settings).run(job_id).value == "succeeded"
    job = client.get(f"/api/jobs/{job_id}").json()
    assert job["result"]["steps"] == 256
    config = client.get(f"/api/jobs/{job_id}/artifacts/config.json").json()
    assert config["learner"] == "sac" and config["sac"]["net_arch"] == [32, 32]
    assert config["sac"]["learning_starts"] == 64 and config["sac"]["buffer_size"] == 1_000_000
    assert len(client.get(f"/api/jobs/{job_id}/metrics").json()) == 4  # 4 rounds of 2 envs x 32
    run = settings.data_dir / "jobs" / str(job_id)
    assert (run / "checkpoint" / "replay_buffer.pkl").exists()  # a resumed job keeps what it saw
    # its policy is SAC's: an evaluate job loads it as such and plays the run's final episode again
    eval_id = client.post(
        "/api/jobs", json={"kind": "evaluate", "train_job_id": job_id, "episodes": 1}
    ).json()["id"]
    assert JobRunner(settings).run(eval_id).value == "succeeded"
    again = client.get(f"/api/jobs/{eval_id}").json()["result"]
    assert again["eval_return"] == pytest.approx(job["result"]["eval_return"], rel=1e-5)
