"""The Celery app and its one task, ``phirl.run_job``.

acks_late with reject-on-worker-lost: a message is acknowledged only after the job ends. Brokers
differ in when an unacknowledged message comes back, so recovery does not rely on it: a running
job writes a heartbeat, and every worker's reaper thread queues again any job whose heartbeat is
older than ``PHIRL_JOB_STALE_S`` (default 45 s); the next worker resumes it from its last
checkpoint, and after ``PHIRL_JOB_MAX_ATTEMPTS`` it fails with a message. One job per worker
process at a time (prefetch 1). A worker told to stop (SIGTERM, Ctrl-C) puts its running job back
in the queue within a second and exits; the next worker resumes it.
"""

from __future__ import annotations

import threading

from celery import Celery
from celery.signals import worker_init, worker_ready, worker_shutdown, worker_shutting_down

from backend.core.config import get_settings
from backend.services.jobs import QUEUE, RUN_JOB, reaper_loop
from worker.ranker import ranker_loop
from worker.runner import SHUTTING_DOWN, JobRunner, warm_up

settings = get_settings()
app = Celery("phirl", broker=settings.resolved_broker_url)
app.conf.update(
    task_acks_late=True,
    task_reject_on_worker_lost=True,
    worker_prefetch_multiplier=1,
    task_default_queue=QUEUE,
    broker_connection_retry_on_startup=True,
    worker_hijack_root_logger=False,
)

if app.conf.broker_url.startswith("sqla+"):
    # kombu's SQLAlchemy transport polls its table (default every 1 s, a second added to every job's
    # start). Its ``polling_interval`` transport option would also be handed to create_engine, which
    # refuses it, so the transport's class default is lowered instead.
    from kombu.transport.sqlalchemy import Transport as _SqlaTransport

    _SqlaTransport.polling_interval = 0.1

_runner: JobRunner | None = None
_reaper_stop = threading.Event()


@worker_init.connect
def _warm_up(**_kwargs: object) -> None:
    # Before the worker takes messages: its first job then starts as fast as later ones.
    if settings.worker_warmup:
        print(f"phirl: warmed up in {warm_up():.1f} s", flush=True)


@worker_ready.connect
def _start_reaper(**_kwargs: object) -> None:
    # Every worker watches for jobs whose worker died (no heartbeat) and queues them again, so
    # no job stays "running" without a live worker for longer than PHIRL_JOB_STALE_S.
    threading.Thread(
        target=reaper_loop, args=(settings, _reaper_stop), name="phirl-reaper", daemon=True
    ).start()
    # Active campaigns' rounds (issue 20), in the background as their labels arrive.
    threading.Thread(
        target=ranker_loop, args=(settings, _reaper_stop), name="phirl-ranker", daemon=True
    ).start()


@worker_shutting_down.connect
def _stop_jobs(**_kwargs: object) -> None:
    # SIGTERM/SIGINT (docker stop, Ctrl-C, `phirl up` ending): the running job stops within a
    # second and goes back to the queue, instead of Celery's warm shutdown waiting for its end.
    SHUTTING_DOWN.set()


@worker_shutdown.connect
def _stop_reaper(**_kwargs: object) -> None:
    _reaper_stop.set()


@app.task(name=RUN_JOB)
def run_job(job_id: int) -> str:
    """Run one job from the database; returns its final status."""
    global _runner
    if _runner is None:
        _runner = JobRunner(settings)
    return _runner.run(job_id).value
