"""Experiments: a grid of training jobs submitted, followed and reported as one.

The grid is the core library's (``phirl.experiment.grid_runs``: the same cells as ``phirl
experiment run``); each cell becomes a train job with the experiment's id and the cell's path
(``<dataset>/<variant>/seed<k>``), run by the workers like any other job. The report aggregates
the finished jobs' summaries with ``phirl.experiment.aggregate``.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from pydantic import ValidationError

from backend.api.schemas import ExperimentCreate, ExperimentRunOut, TrainJob
from backend.db.models import Experiment, Job, JobStatus
from backend.services.jobs import check_train_seeds
from phirl.algos import NEEDS_PREFERENCES, NEEDS_PROGRESS
from phirl.evaluate import SeedOverlapError
from phirl.experiment import ABLATIONS, Run, aggregate, grid_runs

#: The most runs one experiment may hold (a typo in ``seeds`` should not queue ten thousand jobs).
MAX_RUNS = 500
#: ``base`` keys an experiment sets itself, per run.
PER_RUN = (
    "kind",
    "algo",
    "dataset_id",
    "campaign_id",
    "preference_campaign_id",
    "seed",
    "annotated_fraction",
)


class ExperimentError(ValueError):
    """An experiment that cannot be planned; ``errors`` are pydantic-style {loc, msg} entries."""

    def __init__(self, errors: list[dict[str, Any]]) -> None:
        super().__init__("; ".join(f"{'.'.join(map(str, e['loc']))}: {e['msg']}" for e in errors))
        self.errors = errors


@dataclass(frozen=True)
class PlannedRun:
    """A cell of the grid and the validated train-job spec it runs."""

    run: Run
    spec: TrainJob


def _merge(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    """``base`` updated by ``over``; nested settings (ppo, airl, align, ...) merged key by key."""
    out = dict(base)
    for key, value in over.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = {**out[key], **value}
        else:
            out[key] = value
    return out


def plan(body: ExperimentCreate) -> list[PlannedRun]:
    """Every run of ``body`` with its train-job spec.

    Raises :class:`ExperimentError` naming the field (``base.steps``, ``per_method.ppo.n_envs``,
    ``datasets.0.campaign_id``) of the first run that is not a valid job.
    """
    errors: list[dict[str, Any]] = []
    sources = [(("base",), body.base)] + [(("per_method", m), s) for m, s in body.per_method.items()]
    for where, settings in sources:
        for key in sorted(set(settings) & set(PER_RUN)):
            errors.append({"loc": ["body", *where, key], "msg": "set by the experiment for each run"})
    if errors:
        raise ExperimentError(errors)
    planned: list[PlannedRun] = []
    for i, ds in enumerate(body.datasets):
        runs = grid_runs(
            ds.name, body.methods, body.seeds, body.annotated_fractions, body.ablations, body.seeds_by_variant
        )
        unknown = sorted(set(body.seeds_by_variant) - {r.variant for r in runs})
        if unknown:
            raise ExperimentError(
                [{"loc": ["body", "seeds_by_variant"], "msg": f"no such variant in the grid: {unknown}"}]
            )
        if len(planned) + len(runs) > MAX_RUNS:
            raise ExperimentError(
                [{"loc": ["body"], "msg": f"more than {MAX_RUNS} runs; split the grid into experiments"}]
            )
        for run in runs:
            over = body.per_method.get(run.method, {})  # type: ignore[call-overload]
            spec = _merge(body.base, over)
            spec |= {"kind": "train", "algo": run.method, "dataset_id": ds.dataset_id, "seed": run.seed}
            spec["campaign_id"] = ds.campaign_id if run.method in NEEDS_PROGRESS else None
            if run.method in NEEDS_PREFERENCES:
                spec["preference_campaign_id"] = ds.preference_campaign_id
            if run.fraction is not None:
                spec["annotated_fraction"] = run.fraction
            if ABLATIONS[run.ablation] is not None:
                spec["align"] = {**spec.get("align", {}), ABLATIONS[run.ablation]: 0.0}
            try:
                planned.append(PlannedRun(run, TrainJob.model_validate(spec)))
            except ValidationError as exc:
                for e in exc.errors():
                    loc = [str(x) for x in e["loc"]]
                    if loc and loc[0] in over:
                        where = ["per_method", run.method]
                    elif loc and loc[0] in body.base:
                        where = ["base"]
                    else:
                        where = ["datasets", str(i)]
                    errors.append({"loc": ["body", *where, *loc], "msg": f"{run.path}: {e['msg']}"})
                raise ExperimentError(errors) from exc
    return planned


def check_seeds(
    body: ExperimentCreate, planned: list[PlannedRun], demo_seeds: Mapping[int, list[int] | None]
) -> None:
    """Every run's evaluation seeds apart from its dataset's demo reset seeds and from each other.

    ``demo_seeds`` maps dataset ids to their files' reset seeds (None: not recorded). Raises
    :class:`ExperimentError` naming the dataset, the run and the overlap.
    """
    index = {ds.name: i for i, ds in enumerate(body.datasets)}
    for p in planned:
        spec = p.spec
        try:
            check_train_seeds(
                spec.eval_first_seed,
                spec.eval_episodes,
                spec.selection_first_seed,
                demo_seeds.get(spec.dataset_id),
            )
        except SeedOverlapError as exc:
            loc = ["body", "datasets", str(index[p.run.dataset])]
            msg = f"dataset {p.run.dataset!r} (id {spec.dataset_id}), run {p.run.path}: {exc}"
            raise ExperimentError([{"loc": loc, "msg": msg}]) from exc


def run_out(job: Job) -> ExperimentRunOut:
    """One run of an experiment as the API shows it."""
    dataset, variant, seed = (job.experiment_run or "?/?/seed0").split("/")
    result = job.result or {}
    return ExperimentRunOut(
        job_id=job.id,
        dataset=dataset,
        variant=variant,
        seed=int(seed.removeprefix("seed")),
        status=job.status.value,
        progress=job.progress,
        eval_return=result.get("eval_return"),
        eval_success=result.get("eval_success"),
        error=job.error,
    )


def counts(experiment: Experiment) -> dict[str, int]:
    """Runs per status (every status, zeros included)."""
    seen = Counter(job.status.value for job in experiment.jobs)
    return {s.value: seen.get(s.value, 0) for s in JobStatus}


def report(experiment: Experiment) -> dict[str, Any]:
    """``phirl.experiment.aggregate`` over the runs that succeeded (the others count as missing).

    A summary without its ``seed`` gets the run's (from its cell), so the paired comparison by
    seed covers every finished run.
    """
    entries = []
    for job in experiment.jobs:
        out = run_out(job)
        summary = {"seed": out.seed, **(job.result or {})} if job.status == JobStatus.succeeded else None
        entries.append((out.dataset, out.variant, summary))
    return aggregate(experiment.name, entries, default_fraction=experiment.spec["annotated_fractions"][0])
