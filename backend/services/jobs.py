"""Jobs: stored in our database, handed to the workers through the Celery broker by name.

The API never imports ``worker/``: it sends the task ``phirl.run_job`` with the job's id, and the
worker reads everything else from the database.
"""

from __future__ import annotations

from functools import lru_cache
from typing import Any

from celery import Celery
from sqlalchemy.orm import Session

from backend.db.models import Annotator, Job, JobKind, JobStatus, utcnow

#: The task every job runs as (defined in ``worker/tasks.py``).
RUN_JOB = "phirl.run_job"
#: The queue the workers listen on.
QUEUE = "phirl"


@lru_cache(maxsize=8)
def broker_client(broker_url: str) -> Celery:
    """A Celery app that only sends (the API side)."""
    return Celery("phirl-api", broker=broker_url, set_as_current=False)


def create_job(session: Session, kind: JobKind, spec: dict[str, Any], who: Annotator) -> Job:
    """Add a queued job (the caller commits, then :func:`enqueue`)."""
    job = Job(kind=kind, spec=spec, created_by=who.id, status=JobStatus.queued)
    session.add(job)
    session.flush()
    return job


def enqueue(broker_url: str, job_id: int) -> None:
    """Send the job to the workers; raises if the broker cannot be reached."""
    broker_client(broker_url).send_task(RUN_JOB, args=[job_id], queue=QUEUE)


def request_cancel(job: Job) -> None:
    """Ask the job to stop: a queued job is cancelled now, a running one within a round."""
    if job.status == JobStatus.queued:
        job.status = JobStatus.cancelled
        job.finished_at = utcnow()
    if job.status == JobStatus.running:
        job.cancel_requested = True
