"""The Celery app and its one task, ``phirl.run_job``.

acks_late with reject-on-worker-lost: a message is acknowledged only after the job ends, so a
worker killed mid-job (SIGKILL) leaves it on the broker for another worker, which resumes the
run from its last checkpoint. One job per worker process at a time (prefetch 1).
"""

from __future__ import annotations

from celery import Celery

from backend.core.config import get_settings
from backend.services.jobs import QUEUE, RUN_JOB
from worker.runner import JobRunner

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

_runner: JobRunner | None = None


@app.task(name=RUN_JOB)
def run_job(job_id: int) -> str:
    """Run one job from the database; returns its final status."""
    global _runner
    if _runner is None:
        _runner = JobRunner(settings)
    return _runner.run(job_id).value
