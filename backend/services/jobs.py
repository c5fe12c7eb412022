"""Jobs: stored in our database, handed to the workers through the Celery broker by name.

The API never imports ``worker/``: it sends the task ``phirl.run_job`` with the job's id, and the
worker reads everything else from the database.
"""

from __future__ import annotations

import threading
from collections.abc import Mapping
from datetime import timedelta
from functools import lru_cache
from typing import Any

from celery import Celery
from sqlalchemy import select, update
from sqlalchemy.orm import Session

from backend.core.config import Settings
from backend.db.models import Annotator, Job, JobKind, JobStatus, utcnow
from backend.db.session import make_engine, make_session_factory, session_scope
from backend.services.datasets import sweep_abandoned_imports
from phirl.demos.hdf5 import DatasetFormatError, read_reset_seeds
from phirl.evaluate import SELECTION_EPISODES, check_seeds, seed_range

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


def dataset_reset_seeds(path: str) -> list[int] | None:
    """The reset seeds a dataset's file records for its demos (attributes only).

    None when it does not record them (imported robomimic files) or cannot be read now (the
    worker then reports the file's error).
    """
    try:
        return read_reset_seeds(path)
    except DatasetFormatError:
        return None


def check_train_seeds(
    eval_first_seed: int, eval_episodes: int, selection_first_seed: int, demo_seeds: list[int] | None
) -> None:
    """A train job's final and selection seeds apart from the demos' and each other.

    Raises ``phirl.evaluate.SeedOverlapError`` naming the overlap. Selection seeds count as many as
    an in-training evaluation of the worker's runs has (``SELECTION_EPISODES``).
    """
    check_seeds(
        seed_range(eval_first_seed, eval_episodes),
        demo_seeds,
        seed_range(selection_first_seed, SELECTION_EPISODES),
    )


def enqueue(broker_url: str, job_id: int) -> None:
    """Send the job to the workers; raises if the broker cannot be reached."""
    broker_client(broker_url).send_task(RUN_JOB, args=[job_id], queue=QUEUE)


class QueueError(RuntimeError):
    """The broker could not take every job; ``sent`` of ``jobs`` were queued, the rest failed."""

    def __init__(self, sent: int, total: int, cause: Exception) -> None:
        super().__init__(f"could not queue {total - sent} of {total} jobs: {cause}")
        self.sent, self.total, self.cause = sent, total, cause


def send_all(session: Session, broker_url: str, jobs: list[Job]) -> None:
    """Commit ``jobs`` (the workers must find the rows when the messages arrive), then enqueue each.

    If the broker fails, the jobs not sent are marked failed (they must not look queued), that is
    committed, and :class:`QueueError` says how many went.
    """
    session.commit()
    sent = 0
    try:
        for job in jobs:
            enqueue(broker_url, job.id)
            sent += 1
    except Exception as exc:
        for job in jobs[sent:]:
            job.status, job.finished_at = JobStatus.failed, utcnow()
            job.error = f"could not queue the job: {exc}"
        session.commit()
        raise QueueError(sent, len(jobs), exc) from exc


def request_cancel(job: Job) -> None:
    """Ask the job to stop: a queued job is cancelled now, a running one within a round."""
    if job.status == JobStatus.queued:
        job.status = JobStatus.cancelled
        job.finished_at = utcnow()
    if job.status == JobStatus.running:
        job.cancel_requested = True


def reap_stale(session: Session, stale_s: float, max_attempts: int) -> list[int]:
    """Take back running jobs whose worker stopped sending heartbeats; returns the ids to re-send.

    Each goes back to ``queued`` (the caller commits, then :func:`enqueue` s them), or, after
    ``max_attempts`` attempts, to ``failed`` with a message saying so.
    """
    cutoff = utcnow() - timedelta(seconds=stale_s)
    requeue = []
    stale = session.scalars(
        select(Job).where(Job.status == JobStatus.running, Job.heartbeat_at < cutoff).with_for_update()
    )
    for job in stale:
        if job.cancel_requested:
            job.status, job.finished_at = JobStatus.cancelled, utcnow()
        elif job.attempts >= max_attempts:
            job.status, job.finished_at = JobStatus.failed, utcnow()
            job.error = f"its worker was lost {job.attempts} times (no heartbeat for {stale_s:.0f} s)"
        else:
            job.status = JobStatus.queued
            job.worker = None
            requeue.append(job.id)
    session.flush()
    return requeue


def reaper_loop(settings: Settings, stop: threading.Event, every_s: float | None = None) -> None:
    """Until ``stop``: take back jobs whose worker died (stale heartbeat) and send them again.

    Every worker runs one, and so does ``phirl up`` (its embedded worker may be the one that died).
    """
    factory = make_session_factory(make_engine(settings.resolved_database_url, settings.sqlite_synchronous))
    period = every_s if every_s is not None else max(0.5, settings.job_stale_s / 4)
    while not stop.wait(period):
        try:
            with session_scope(factory) as session:
                ids = reap_stale(session, settings.job_stale_s, settings.job_max_attempts)
            sweep_abandoned_imports(factory, settings.data_dir)  # imports whose job ended elsewhere
        except Exception:  # the database is away for a moment: try again next period
            continue
        for job_id in ids:
            try:
                enqueue(settings.resolved_broker_url, job_id)
            except Exception:  # the broker is away: the next pass takes the job back again
                try:
                    hand_to_reaper(factory, job_id, settings.job_stale_s)
                except Exception:
                    continue


def hand_to_reaper(factory: Any, job_id: int, stale_s: float) -> None:
    """Leave a queued job whose message could not be sent to the reapers.

    It becomes running with a stale heartbeat, so a reaper takes it back (and sends it) on its
    next pass; only if it is still queued: a job cancelled meanwhile stays cancelled.
    """
    stale = utcnow() - timedelta(seconds=2 * stale_s)
    with session_scope(factory) as session:
        session.execute(
            update(Job)
            .where(Job.id == job_id, Job.status == JobStatus.queued)
            .values(status=JobStatus.running, heartbeat_at=stale)
        )


def tune_spec(
    job: Mapping[str, Any], name: str, demos: str, labels: str | None, preferences: str | None
) -> dict[str, Any]:
    """The ``phirl.tune`` spec of a tune job's settings (``TuneJob``, as stored) and its files."""
    dataset = {"demos": demos}
    if labels is not None:
        dataset["labels"] = labels
    if preferences is not None:
        dataset["preferences"] = preferences
    params = {k: {f: v for f, v in p.items() if v is not None} for k, p in job["params"].items()}
    return {
        "name": name,
        "method": job["algo"],
        "dataset": dataset,
        "seed": job["seed"],
        "trials": job["trials"],
        "base": dict(job.get("base") or {}),
        "params": params,
        "validation_episodes": job["validation_episodes"],
        "sampler_seed": job["sampler_seed"],
        "pruner": job.get("pruner"),
    }
