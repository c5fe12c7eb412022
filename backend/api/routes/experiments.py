"""Experiments over REST: a grid of training jobs submitted at once, followed, reported, plotted."""

from __future__ import annotations

import io
from typing import Any

from fastapi import APIRouter, HTTPException, status
from fastapi.responses import Response
from sqlalchemy import select
from sqlalchemy.orm import selectinload

from backend.api.deps import PageDep, PathId, Researcher, SessionDep, SettingsDep
from backend.api.routes.datasets import get_or_404, ready_dataset
from backend.api.routes.jobs import check_campaigns, check_labels, leave_out_by_gold
from backend.api.schemas import ExperimentAccepted, ExperimentCreate, ExperimentOut
from backend.db.models import Experiment, JobKind
from backend.services import experiments as svc
from backend.services.jobs import QueueError, create_job, dataset_reset_seeds, request_cancel, send_all

router = APIRouter(tags=["experiments"])


def _experiment(session: SessionDep, experiment_id: int) -> Experiment:
    return get_or_404(session, Experiment, experiment_id, "experiment")  # type: ignore[return-value]


def _out(experiment: Experiment) -> ExperimentOut:
    runs = [svc.run_out(j) for j in experiment.jobs]
    return ExperimentOut(
        id=experiment.id,
        name=experiment.name,
        spec=experiment.spec,
        created_at=experiment.created_at,
        counts=svc.counts(experiment),
        progress=sum(r.progress for r in runs) / len(runs) if runs else 0.0,
        runs=runs,
    )


@router.post(
    "/experiments",
    response_model=ExperimentAccepted,
    status_code=status.HTTP_202_ACCEPTED,
    responses={503: {"description": "the broker could not be reached; no run was queued"}},
)
def submit_experiment(
    body: ExperimentCreate, session: SessionDep, settings: SettingsDep, who: Researcher
) -> ExperimentAccepted:
    """Queue every run of a grid as a training job; 202 with the experiment's id and the jobs'.

    A grid with any invalid run is refused whole (422 naming the field), with nothing queued; so is
    one whose evaluation seeds overlap a dataset's demo reset seeds (or each other).
    """
    demo_seeds = {}
    for ds in body.datasets:
        dataset = ready_dataset(session, ds.dataset_id)
        check_campaigns(session, ds.dataset_id, ds.campaign_id, ds.preference_campaign_id)
        demo_seeds[ds.dataset_id] = dataset_reset_seeds(dataset.path)
    try:
        planned = svc.plan(body)
        svc.check_seeds(body, planned, demo_seeds)
    except svc.ExperimentError as exc:
        raise HTTPException(status.HTTP_422_UNPROCESSABLE_CONTENT, exc.errors) from exc
    checked = set()
    # max_gold_error: each run's spec records whom it leaves out, as a train job's does
    specs = [
        leave_out_by_gold(session, p.spec) if p.spec.campaign_id is not None else p.spec for p in planned
    ]
    for spec in specs:  # a run whose campaign has no labels it would take: the whole grid is refused
        key = (
            spec.algo,
            spec.campaign_id,
            spec.preference_campaign_id,
            str(spec.sources),
            str(spec.excluded_annotators),
        )
        if key not in checked:
            checked.add(key)
            check_labels(session, spec)
    experiment = Experiment(name=body.name, spec=body.model_dump(mode="json"), created_by=who.id)
    session.add(experiment)
    session.flush()
    jobs = []
    for p, spec in zip(planned, specs, strict=True):
        job = create_job(session, JobKind.train, spec.model_dump(mode="json"), who)
        job.experiment_id, job.experiment_run = experiment.id, p.run.path
        jobs.append(job)
    try:
        send_all(session, settings.resolved_broker_url, jobs)
    except QueueError as exc:
        raise HTTPException(
            status.HTTP_503_SERVICE_UNAVAILABLE,
            f"could not queue {exc.total - exc.sent} of {exc.total} runs: {exc.cause}",
        ) from exc
    return ExperimentAccepted(id=experiment.id, job_ids=[j.id for j in jobs])


@router.get("/experiments", response_model=list[ExperimentOut])
def list_experiments(session: SessionDep, _who: Researcher, page: PageDep) -> list[ExperimentOut]:
    """Every experiment, newest first, with its runs; paged."""
    query = select(Experiment).options(selectinload(Experiment.jobs))
    return [_out(e) for e in page.rows(session, query, Experiment.id, newest_first=True)]


@router.get("/experiments/{experiment_id}", response_model=ExperimentOut)
def read_experiment(experiment_id: PathId, session: SessionDep, _who: Researcher) -> ExperimentOut:
    """One experiment: its spec, runs per status, and each run's job, status and final result."""
    return _out(_experiment(session, experiment_id))


@router.get("/experiments/{experiment_id}/report")
def experiment_report(experiment_id: PathId, session: SessionDep, _who: Researcher) -> dict[str, Any]:
    """The table: per dataset and variant, the final evaluations over the finished runs.

    The primary metric is the final policy's evaluation (``primary_metric``): mean and std (ddof
    1) of return and success; against phirl on the same dataset, the difference with its 95% CI
    (``diff``, ``ci_low``, ``ci_high``; ``success_*`` for the success rate), Welch's ``t``, ``p``
    and ``df``, ``hedges_g``, ``seeds_needed`` per arm for 80% power, and the paired test over the
    seeds both have (``paired_n``, ``paired_diff``, ``paired_p``); secondary, the in-training best
    (``best_return_mean``, ``best_success_mean`` over ``best_runs``). See
    ``phirl.experiment.aggregate``; runs not finished count as missing.
    """
    return svc.report(_experiment(session, experiment_id))


@router.get(
    "/experiments/{experiment_id}/report.png",
    response_class=Response,
    responses={200: {"content": {"image/png": {}}}, 409: {"description": "no run has finished yet"}},
)
def experiment_plot(experiment_id: PathId, session: SessionDep, _who: Researcher) -> Response:
    """The report as the paper's figure (PNG).

    Bars with error bars per dataset; a row each for the methods, the ablations and the annotated
    shares that the grid has (``phirl.experiment.plot_report``).
    """
    from phirl.experiment import plot_report

    result = svc.report(_experiment(session, experiment_id))
    if not result["rows"]:
        raise HTTPException(status.HTTP_409_CONFLICT, f"experiment {experiment_id} has no finished run yet")
    buffer = io.BytesIO()
    plot_report(result, buffer)
    return Response(buffer.getvalue(), media_type="image/png")


@router.post("/experiments/{experiment_id}/cancel", response_model=ExperimentOut)
def cancel_experiment(experiment_id: PathId, session: SessionDep, _who: Researcher) -> ExperimentOut:
    """Cancel every run not finished: queued ones at once, running ones within a round."""
    experiment = _experiment(session, experiment_id)
    for job in experiment.jobs:
        request_cancel(job)
    session.flush()
    return _out(experiment)
