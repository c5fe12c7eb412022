"""Jobs over REST: submit (202), list, read, metrics as they are written, cancel, artefacts."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

from fastapi import APIRouter, Body, HTTPException, Query, Request, status
from fastapi.responses import FileResponse
from sqlalchemy import func, select

from backend.api.deps import PageDep, PathId, Researcher, SessionDep, SettingsDep
from backend.api.routes.datasets import get_or_404, ready_dataset
from backend.api.schemas import INT_MAX, JobAccepted, JobOut, JobSpec, TrainJob, TuneJob
from backend.db.models import Campaign, Dataset, GoldItem, Job, JobKind, JobStatus, Mode
from backend.services.datasets import sweep_abandoned_imports
from backend.services.jobs import (
    QueueError,
    check_train_seeds,
    create_job,
    dataset_reset_seeds,
    request_cancel,
    send_all,
    tune_spec,
)
from phirl.demos.hdf5 import DatasetFormatError
from phirl.evaluate import SeedOverlapError

router = APIRouter(tags=["jobs"])

#: Files a job may expose, and their types.
ARTIFACTS = {
    "reward_net.pt": "application/octet-stream",
    "policy.zip": "application/zip",
    "summary.json": "application/json",
    "config.json": "application/json",
    "metrics.jsonl": "application/x-ndjson",
    "reward_curves.json": "application/json",
    "policy_best.zip": "application/zip",
    "eval.json": "application/json",
    "best_config.json": "application/json",
    "trials.json": "application/json",
}


def _job(session: SessionDep, job_id: int) -> Job:
    return get_or_404(session, Job, job_id, "job")  # type: ignore[return-value]


def _check_evaluable(
    session: SessionDep, train_job_id: int, policy: str, episodes: int, first_seed: int | None
) -> None:
    """An evaluate job needs a succeeded training job (404 / 409 otherwise, nothing queued).

    Its env seeds (by default the run's own final seeds) must avoid the run's demos' reset seeds
    and its in-training evaluations' (422 naming the overlap).
    """
    from phirl.evaluate import POLICY_FILES, run_eval_seeds

    train = _job(session, train_job_id)
    if train.kind != JobKind.train:
        raise HTTPException(
            status.HTTP_422_UNPROCESSABLE_CONTENT,
            f"job {train.id} is a {train.kind.value} job, not a train job",
        )
    if train.status != JobStatus.succeeded:
        raise HTTPException(
            status.HTTP_409_CONFLICT, f"job {train.id} has not succeeded (it is {train.status.value})"
        )
    if not (Path(train.out_dir or "") / POLICY_FILES[policy]).is_file():
        raise HTTPException(
            status.HTTP_409_CONFLICT, f"job {train.id} left no {POLICY_FILES[policy]} (policy {policy!r})"
        )
    try:
        run_eval_seeds(train.out_dir or "", episodes, first_seed)
    except SeedOverlapError as exc:
        raise HTTPException(status.HTTP_422_UNPROCESSABLE_CONTENT, str(exc)) from exc
    except (FileNotFoundError, DatasetFormatError) as exc:
        raise HTTPException(status.HTTP_409_CONFLICT, f"job {train.id}: {exc}") from exc


def check_campaigns(
    session: SessionDep, dataset_id: int, progress_id: int | None, preference_id: int | None
) -> None:
    """Check the campaigns a training run takes labels from, where given.

    404 for an unknown campaign, 422 for one of another dataset or of the other mode.
    """
    for campaign_id, mode in ((progress_id, Mode.progress), (preference_id, Mode.preference)):
        if campaign_id is None:
            continue
        campaign: Campaign = get_or_404(session, Campaign, campaign_id, "campaign")  # type: ignore[assignment]
        if campaign.dataset_id != dataset_id or campaign.mode != mode:
            raise HTTPException(
                status.HTTP_422_UNPROCESSABLE_CONTENT,
                f"campaign {campaign.id} is not a {mode.value} campaign of dataset {dataset_id}",
            )


def check_labels(session: SessionDep, body: TrainJob | TuneJob) -> None:
    """422 when a campaign the job needs has nothing the job would take (the worker would fail)."""
    from backend.services.labels import count_training_labels
    from backend.services.preferences import count_answers
    from phirl.algos import NEEDS_PROGRESS

    sources = [s.value for s in body.sources]
    progress = body.campaign_id if body.algo in NEEDS_PROGRESS else None
    excluded = body.excluded_annotators
    if progress is not None and not count_training_labels(
        session, progress, body.sources, body.annotators, excluded
    ):
        who = f" by annotators {body.annotators}" if body.annotators is not None else ""
        if excluded:
            who += f" leaving out annotators {excluded}"
        raise HTTPException(
            status.HTTP_422_UNPROCESSABLE_CONTENT,
            f"campaign {progress} has no usable progress labels from sources {sources}{who} "
            "(excluded labels do not count): label its segments first (its members, in the "
            "annotation app), include excluded ones again (dashboard, Labels), or import labels into it "
            "(labels/import with campaign_id); `phirl seed --simulated-labels` labels the seeded "
            "demo campaign",
        )
    prefs = body.preference_campaign_id
    if prefs is not None and not count_answers(session, prefs, body.sources):
        raise HTTPException(
            status.HTTP_422_UNPROCESSABLE_CONTENT,
            f"campaign {prefs} has no usable preference answers from sources {sources} (skips and "
            "excluded answers do not count): answer its pairs first, or include excluded answers "
            "again (dashboard, Labels)",
        )


def leave_out_by_gold(session: SessionDep, body: TrainJob | TuneJob) -> TrainJob | TuneJob:
    """``max_gold_error``: the annotators above it join ``excluded_annotators`` (recorded in the spec).

    422 when the progress campaign has no gold items to judge by.
    """
    if body.max_gold_error is None:
        return body
    from backend.services.gold import annotators_above

    if body.campaign_id is None:
        raise HTTPException(status.HTTP_422_UNPROCESSABLE_CONTENT, "max_gold_error needs campaign_id")
    campaign: Campaign = get_or_404(session, Campaign, body.campaign_id, "campaign")  # type: ignore[assignment]
    if not session.scalar(
        select(func.count()).select_from(GoldItem).where(GoldItem.campaign_id == campaign.id)
    ):
        raise HTTPException(
            status.HTTP_422_UNPROCESSABLE_CONTENT,
            f"campaign {campaign.id} has no gold items to judge annotators by (POST /api/campaigns/"
            f"{campaign.id}/gold)",
        )
    above = annotators_above(session, campaign, body.max_gold_error)
    excluded = sorted(set(body.excluded_annotators or []) | set(above))
    return body.model_copy(update={"excluded_annotators": excluded})


def _check_train_seeds(body: TrainJob, dataset: Dataset) -> None:
    """422 when the job's evaluation seeds overlap the dataset's demo reset seeds or each other."""
    demo_seeds = dataset_reset_seeds(dataset.path)
    try:
        check_train_seeds(body.eval_first_seed, body.eval_episodes, body.selection_first_seed, demo_seeds)
    except SeedOverlapError as exc:
        raise HTTPException(status.HTTP_422_UNPROCESSABLE_CONTENT, f"dataset {dataset.id}: {exc}") from exc


def _check_tune(body: TuneJob, dataset: Dataset) -> None:
    """422 naming what is wrong: a setting TrainConfig does not have, a bad range, seeds that meet."""
    from phirl.tune import TuneSpec, TuneSpecError

    labels = "labels" if body.campaign_id is not None else None
    preferences = "preferences.json" if body.preference_campaign_id is not None else None
    try:
        raw = tune_spec(body.model_dump(mode="json"), "check", dataset.path, labels, preferences)
        TuneSpec.parse(raw, labels_later=True)
    except (TuneSpecError, DatasetFormatError, TypeError, ValueError) as exc:
        # TypeError / ValueError: a base value TrainConfig cannot take (a string for a number, ...)
        raise HTTPException(status.HTTP_422_UNPROCESSABLE_CONTENT, str(exc)) from exc


@router.post(
    "/jobs",
    response_model=JobAccepted,
    status_code=status.HTTP_202_ACCEPTED,
    responses={503: {"description": "the broker could not be reached; nothing was queued"}},
)
def submit_job(
    body: Annotated[JobSpec, Body(discriminator="kind")],
    session: SessionDep,
    settings: SettingsDep,
    who: Researcher,
) -> JobAccepted:
    """Queue a training, rendering or evaluation job for the workers; 202 with its id."""
    if body.kind == "train" and body.online.annotator == "vlm" and settings.vlm_config() is None:
        raise HTTPException(
            status.HTTP_422_UNPROCESSABLE_CONTENT,
            "online.annotator 'vlm' needs a VLM endpoint on the server (PHIRL_VLM_URL and PHIRL_VLM_MODEL)",
        )
    if body.kind == "evaluate":
        _check_evaluable(session, body.train_job_id, body.policy, body.episodes, body.first_seed)
    else:
        dataset = ready_dataset(session, body.dataset_id)
        if body.kind in ("train", "tune"):
            check_campaigns(session, body.dataset_id, body.campaign_id, body.preference_campaign_id)
            body = leave_out_by_gold(session, body)
            check_labels(session, body)
            if body.kind == "train":
                _check_train_seeds(body, dataset)
            else:
                _check_tune(body, dataset)
    job = create_job(session, JobKind(body.kind), body.model_dump(mode="json"), who)
    try:
        send_all(session, settings.resolved_broker_url, [job])
    except QueueError as exc:
        raise HTTPException(status.HTTP_503_SERVICE_UNAVAILABLE, job.error) from exc
    return JobAccepted(id=job.id, status=job.status.value)


@router.get("/jobs", response_model=list[JobOut])
def list_jobs(
    session: SessionDep,
    _who: Researcher,
    page: PageDep,
    status_: Annotated[JobStatus | None, Query(alias="status")] = None,
) -> list[Job]:
    """Every job, newest first (optionally of one status), paged."""
    query = select(Job)
    if status_ is not None:
        query = query.where(Job.status == status_)
    return page.rows(session, query, Job.id, newest_first=True)


@router.get("/jobs/{job_id}", response_model=JobOut)
def read_job(job_id: PathId, session: SessionDep, _who: Researcher) -> Job:
    """One job: status, progress, ETA, the error when it failed, the result when done."""
    return _job(session, job_id)


@router.get("/jobs/{job_id}/metrics")
def job_metrics(
    job_id: PathId,
    session: SessionDep,
    _who: Researcher,
    after: Annotated[int, Query(ge=-1, le=INT_MAX, description="Only rounds after this one.")] = -1,
) -> list[dict]:
    """The learning curve so far, one entry per round (``metrics.jsonl`` as the run writes it)."""
    job = _job(session, job_id)
    path = Path(job.out_dir) / "metrics.jsonl" if job.out_dir else None
    if path is None or not path.is_file():
        return []
    rows = []
    for line in path.read_text().splitlines():
        try:
            row = json.loads(line)
        except json.JSONDecodeError:  # a line being written right now
            continue
        if int(row.get("round", 0)) > after:
            rows.append(row)
    return rows


@router.post("/jobs/{job_id}/cancel", response_model=JobOut)
def cancel_job(
    job_id: PathId, session: SessionDep, settings: SettingsDep, request: Request, _who: Researcher
) -> Job:
    """Stop a job: a queued one at once, a running one within a second."""
    job = _job(session, job_id)
    request_cancel(job)
    session.commit()
    if job.kind == JobKind.import_ and job.status == JobStatus.cancelled:  # never started: its dataset goes
        sweep_abandoned_imports(request.app.state.session_factory, settings.data_dir)
    return job


@router.get("/jobs/{job_id}/artifacts/{name}", response_class=FileResponse)
def job_artifact(job_id: PathId, name: str, session: SessionDep, _who: Researcher) -> FileResponse:
    """A file the job wrote (see ``ARTIFACTS``).

    ``reward_curves.json`` holds the learned reward g at every frame of every demo.
    """
    if name not in ARTIFACTS:
        raise HTTPException(
            status.HTTP_404_NOT_FOUND, f"no artefact {name!r}: use one of {sorted(ARTIFACTS)}"
        )
    job = _job(session, job_id)
    path = Path(job.out_dir) / name if job.out_dir else None
    if path is None or not path.is_file():
        raise HTTPException(status.HTTP_404_NOT_FOUND, f"job {job_id} has no {name} (yet)")
    return FileResponse(path, media_type=ARTIFACTS[name], filename=f"job{job_id}_{name}")


@router.post(
    "/tunes",
    response_model=JobAccepted,
    status_code=status.HTTP_202_ACCEPTED,
    responses={503: {"description": "the broker could not be reached; nothing was queued"}},
)
def submit_tune(body: TuneJob, session: SessionDep, settings: SettingsDep, who: Researcher) -> JobAccepted:
    """Queue a hyperparameter search (a ``tune`` job; ``phirl.tune``); 202 with its id."""
    return submit_job(body, session, settings, who)


@router.get("/tunes/{job_id}")
def read_tune(job_id: PathId, session: SessionDep, _who: Researcher) -> dict[str, object]:
    """A search: its job (status, progress) and its trials so far, with the best one.

    The trials are what the worker last wrote (``trials.json``, refreshed as each trial ends).
    """
    job = _job(session, job_id)
    if job.kind != JobKind.tune:
        raise HTTPException(status.HTTP_404_NOT_FOUND, f"job {job_id} is not a tune job")
    trials: dict[str, object] = {"trials": [], "best": None}
    path = Path(job.out_dir) / "trials.json" if job.out_dir else None
    if path is not None and path.is_file():  # written whole, by a rename
        trials = {"best": None, **json.loads(path.read_text())}
    return {"job": JobOut.model_validate(job).model_dump(mode="json"), **trials}
