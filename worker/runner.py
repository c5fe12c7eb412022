"""Running one job: read it from the database, do the work with the core library, write back.

Celery-free, so it can be tested and called directly; ``worker.tasks`` wraps it in a task. Job state
is ours (the ``jobs`` table): ``running`` with a heartbeat and progress while it works, then
``succeeded`` (with the run's summary), ``failed`` (with the error) or ``cancelled``.
"""

from __future__ import annotations

import json
import os
import socket
import time
import traceback
from collections.abc import Iterator
from contextlib import contextmanager, nullcontext
from datetime import timedelta
from pathlib import Path
from typing import Any

from sqlalchemy.orm import Session, sessionmaker

from backend.core.config import Settings
from backend.db.models import Dataset, Job, JobKind, JobStatus, utcnow
from backend.db.session import make_engine, make_session_factory, session_scope
from backend.services.clips import link_clips
from backend.services.datasets import abandon_import, ingest_dataset, sweep_abandoned_imports
from backend.services.labels import training_labels
from phirl.common.vec_env import available_cores
from phirl.evaluate import FINAL_FIRST_SEED, SELECTION_FIRST_SEED
from phirl.labels.reference_json import write_labels
from phirl.train import TrainConfig, Trainer, code_version, has_checkpoint, label_set_hash, make_trainer
from worker.online import CampaignLabelQueue, store_online_round
from worker.stopping import SHUTTING_DOWN, JobCancelled, JobInterrupted, StopWatch

#: robosuite env names in dataset files -> phirl task aliases.
ROBOSUITE_TASKS = {"Lift": "lift", "PickPlaceCan": "can"}


class JobRunner:
    """Runs jobs against one database and data dir."""

    def __init__(self, settings: Settings, heartbeat_s: float | None = None) -> None:
        self.settings = settings
        self.factory: sessionmaker[Session] = make_session_factory(
            make_engine(settings.resolved_database_url, settings.sqlite_synchronous)
        )
        self.worker = f"{socket.gethostname()}:{os.getpid()}"
        #: How often a running job's heartbeat is written (well inside the stale limit).
        self.heartbeat_s = heartbeat_s if heartbeat_s is not None else max(0.5, settings.job_stale_s / 6)
        #: How often a running job's row is read for a cancel request (and the shutdown flag looked at).
        self.poll_s = min(0.5, self.heartbeat_s)
        #: The running job's stop watch (see :meth:`_stop_watch`, :meth:`_calm`).
        self._watch: StopWatch | None = None

    def _stop_watch(self, job_id: int) -> StopWatch:
        """While the job runs: its heartbeat, and a stop within ``poll_s`` of a cancel or a shutdown.

        The watch reads the job row every ``poll_s`` (writing the heartbeat every ``heartbeat_s``)
        and, on a cancel request or :data:`SHUTTING_DOWN`, raises :class:`JobCancelled` or
        :class:`JobInterrupted` in the job's thread, whatever phase the job is in (building,
        training, evaluating, rendering); the job's own clean-up (``finally``) still runs.
        """
        last_beat = [time.monotonic()]

        def check() -> type[BaseException] | None:
            if SHUTTING_DOWN.is_set():
                return JobInterrupted
            if time.monotonic() - last_beat[0] >= self.heartbeat_s:
                job = self._write(job_id, heartbeat_at=utcnow())
                last_beat[0] = time.monotonic()
            else:
                job = self._read(job_id)
            return JobCancelled if job.cancel_requested else None

        return StopWatch(check, self.poll_s)

    @contextmanager
    def _calm(self) -> Iterator[None]:
        """A job's clean-up (closing env processes), which no cancel or shutdown may interrupt."""
        if self._watch is not None:
            self._watch.disarm()
        yield

    # -- state ----------------------------------------------------------------------------------
    def _read(self, job_id: int) -> Job:
        with session_scope(self.factory) as session:
            job = session.get(Job, job_id)
            if job is None:
                raise LookupError(f"job {job_id} not found")
            session.expunge(job)
            return job

    def _update(self, job_id: int, **fields: Any) -> Job:
        """Write ``fields`` to the job's row; from the job's thread, never cut short by a stop."""
        if self._watch is None:
            return self._write(job_id, **fields)
        with self._watch.shield():
            return self._write(job_id, **fields)

    def _write(self, job_id: int, **fields: Any) -> Job:
        with session_scope(self.factory) as session:
            job = session.get(Job, job_id)
            if job is None:
                raise LookupError(f"job {job_id} not found")
            for key, value in fields.items():
                setattr(job, key, value)
            session.flush()
            session.expunge(job)
            return job

    def run(self, job_id: int) -> JobStatus:
        """Run ``job_id`` to its end; returns its final status (never raises for the job's errors)."""
        with session_scope(self.factory) as session:
            job = session.get(Job, job_id)
            if job is None:
                raise LookupError(f"job {job_id} not found")
            if job.status in (JobStatus.succeeded, JobStatus.failed, JobStatus.cancelled):
                return job.status  # a redelivered message for a finished job
            fresh = utcnow() - timedelta(seconds=self.settings.job_stale_s)
            beat = job.heartbeat_at
            if beat is not None and beat.tzinfo is None:
                fresh = fresh.replace(tzinfo=None)  # SQLite hands datetimes back without a zone
            if job.status == JobStatus.running and beat is not None and beat > fresh:
                return job.status  # a duplicate delivery while a live worker has it
            job.status = JobStatus.running
            job.started_at = job.started_at or utcnow()
            job.attempts += 1
            job.worker = self.worker
            job.heartbeat_at = utcnow()
            job.out_dir = str((self.settings.data_dir / "jobs" / str(job.id)).resolve())
            job.code_version = code_version()
            kind, spec, out = job.kind, dict(job.spec), Path(job.out_dir)
        watch = self._stop_watch(job_id)
        try:
            with watch:
                self._watch = watch
                if kind == JobKind.train:
                    result = self._train(job_id, spec, out)
                elif kind == JobKind.render:
                    result = self._render(job_id, spec, out)
                elif kind == JobKind.evaluate:
                    result = self._evaluate(job_id, spec, out)
                elif kind == JobKind.tune:
                    result = self._tune(job_id, spec, out)
                elif kind == JobKind.import_:
                    result = self._import(job_id, spec)
                else:
                    raise ValueError(f"jobs of kind {kind.value!r} are not supported yet")
        except JobCancelled:
            return self._cancelled(job_id)
        except JobInterrupted:
            return self._requeue(job_id)
        except Exception as exc:  # the job failed; the worker goes on
            # A stop that landed in a library may come out as its error (a rollback that failed):
            # the stop was asked for, and it is what the job's end says.
            if watch.fired is JobCancelled:
                return self._cancelled(job_id)
            if watch.fired is JobInterrupted:
                return self._requeue(job_id)
            message = f"{type(exc).__name__}: {exc}"
            (out / "error.txt").parent.mkdir(parents=True, exist_ok=True)
            (out / "error.txt").write_text(traceback.format_exc())
            self._update(job_id, status=JobStatus.failed, error=message, finished_at=utcnow())
            return JobStatus.failed
        finally:
            self._watch = None
        self._update(
            job_id, status=JobStatus.succeeded, progress=1.0, eta_s=0.0, result=result, finished_at=utcnow()
        )
        return JobStatus.succeeded

    def _cancelled(self, job_id: int) -> JobStatus:
        self._update(job_id, status=JobStatus.cancelled, finished_at=utcnow())
        return JobStatus.cancelled

    def _requeue(self, job_id: int) -> JobStatus:
        """A job stopped by its worker's shutdown goes back to the queue (not counted as an attempt).

        The next worker goes on from its last checkpoint (train), its study (tune) or from the
        start (render, evaluate). Where the broker cannot take the message now, the job is left to
        the reaper: running, with a heartbeat old enough to be taken back at once.
        """
        from backend.services.jobs import enqueue, hand_to_reaper

        with session_scope(self.factory) as session:
            job = session.get(Job, job_id)
            if job is None:
                raise LookupError(f"job {job_id} not found")
            if job.cancel_requested:  # asked to stop as well: it stays stopped
                job.status, job.finished_at = JobStatus.cancelled, utcnow()
                ended = True
            else:
                ended = False
                job.status, job.worker, job.attempts = JobStatus.queued, None, max(0, job.attempts - 1)
        if ended:
            sweep_abandoned_imports(self.factory, self.settings.data_dir)  # an import's leftovers
            return JobStatus.cancelled
        try:
            enqueue(self.settings.resolved_broker_url, job_id)
        except Exception:
            hand_to_reaper(self.factory, job_id, self.settings.job_stale_s)
            return JobStatus.running
        return JobStatus.queued

    # -- kinds ----------------------------------------------------------------------------------
    def _dataset(self, dataset_id: int) -> tuple[str, str, int]:
        """The dataset's file, env name and number of demos."""
        with session_scope(self.factory) as session:
            ds = session.get(Dataset, dataset_id)
            if ds is None:
                raise LookupError(f"dataset {dataset_id} not found")
            return ds.path, ds.env_name, ds.num_demos

    def _label_files(
        self, job_id: int, spec: dict[str, Any], out: Path
    ) -> tuple[str | None, str | None, list[int] | None]:
        """The job's campaigns' labels and preference answers, written under ``out``.

        Returns the labels folder, the preferences file and the preference label ids (None where
        the job names no such campaign); the label ids and hash are recorded on the job.
        """
        labels_dir: str | None = None
        if spec.get("max_gold_error") is not None and spec.get("excluded_annotators") is None:
            # the API resolves the threshold into whom it leaves out; a spec without it was not
            raise ValueError("max_gold_error was not resolved into excluded_annotators at submission")
        if spec.get("campaign_id") is not None:
            with session_scope(self.factory) as session:
                labels, ids = training_labels(
                    session,
                    spec["campaign_id"],
                    spec["sources"],
                    spec.get("annotators"),
                    spec.get("excluded_annotators"),
                )
            if not labels and spec["algo"] == "phirl":
                raise ValueError(f"campaign {spec['campaign_id']} has no labels from {spec['sources']}")
            labels_dir = str(out / "labels")
            write_labels(labels_dir, list(labels.values()))
            self._update(job_id, label_ids=ids, label_hash=label_set_hash(labels))
        preferences: str | None = None
        if spec.get("preference_campaign_id") is not None:
            from backend.services.preferences import preference_rows

            with session_scope(self.factory) as session:
                rows, pref_ids = preference_rows(session, spec["preference_campaign_id"], spec["sources"])
            if not rows:
                campaign = spec["preference_campaign_id"]
                raise ValueError(f"campaign {campaign} has no preference answers from {spec['sources']}")
            preferences = str(out / "preferences.json")
            Path(preferences).write_text(json.dumps({"pairs": rows}, indent=1))
        return labels_dir, preferences, pref_ids if preferences is not None else None

    def _train(self, job_id: int, spec: dict[str, Any], out: Path) -> dict[str, Any]:
        path, env_name, _num = self._dataset(spec["dataset_id"])
        out.mkdir(parents=True, exist_ok=True)
        labels_dir, preferences, pref_ids = self._label_files(job_id, spec, out)
        config = TrainConfig.from_dict(
            {
                "algo": spec["algo"],
                "task": ROBOSUITE_TASKS.get(env_name, env_name),
                "demos": path,
                "labels": labels_dir if spec["algo"] == "phirl" else None,
                "preferences": preferences,
                "annotated_fraction": spec["annotated_fraction"],
                "total_steps": spec["steps"],
                "seed": spec["seed"],
                "n_envs": spec["n_envs"],
                "vec_processes": self.settings.worker_cores or available_cores(),
                "eval_episodes": spec["eval_episodes"],
                # Jobs stored before these fields existed get the defaults, as new ones do.
                "eval_first_seed": spec.get("eval_first_seed", FINAL_FIRST_SEED),
                "selection_first_seed": spec.get("selection_first_seed", SELECTION_FIRST_SEED),
                "bc_epochs": spec["bc_epochs"],
                "normalize_reward": spec.get("normalize_reward", True),
                "checkpoint_every": 1,
                "eval_every": 0,
                "learner": spec.get("learner", "ppo"),
                "ppo": spec["ppo"],
                "sac": spec.get("sac", {}),
                "airl": spec["airl"],
                "align": spec["align"],
                "pref": spec.get("pref", {}),
                "rank2reward": spec.get("rank2reward", {}),
                "online": spec.get("online", {}),
            }
        )
        trainer = make_trainer(config, out)
        try:
            queue = self._online_hooks(trainer, config, spec, job_id, out)
            started = time.monotonic()

            def on_round(line: dict[str, Any]) -> None:
                # Every round: progress, ETA and the heartbeat (a cancel is the watcher's).
                done = min(1.0, line["steps"] / config.total_steps)
                fields: dict[str, Any] = {"progress": done, "heartbeat_at": utcnow()}
                if done > 0:
                    fields["eta_s"] = (time.monotonic() - started) / done * (1.0 - done)
                self._update(job_id, **fields)

            summary = trainer.run(resume=has_checkpoint(out), on_round=on_round)
        finally:
            with self._calm():  # no stop may cut the env processes' shut-down short
                trainer.close()
        online = trainer.online
        (out / "reward_curves.json").write_text(json.dumps({"reward": "g", "demos": trainer.reward_curves()}))
        result = {k: v for k, v in summary.items() if k != "eval_returns"}
        if preferences is not None:
            result["preference_label_ids"] = pref_ids
        if queue is not None:
            result["online_label_ids"] = sorted(queue.label_ids)
            assert online is not None  # a label queue is an online run's
            result["online_labelled"] = sorted(online.labels)
        return result

    def _online_hooks(
        self, trainer: Trainer, config: TrainConfig, spec: dict[str, Any], job_id: int, out: Path
    ) -> CampaignLabelQueue | None:
        """Online PHIRL's annotator and where its labels go; the campaign's queue for humans."""
        online = trainer.online
        if online is None:
            return None
        online.vlm = self.settings.vlm_config()
        annotator = config.online.annotator
        if annotator == "human":
            size, camera = self._clip_look(spec["dataset_id"])
            queue = CampaignLabelQueue(
                self.factory,
                job_id,
                out,
                self.settings.data_dir / "clips",
                spec["campaign_id"],
                render_size=size,
                camera=camera,
            )
            online.label_queue = queue  # the queue stores the rounds and reads their labels itself
            return queue
        online.on_labelled = lambda rnd, dataset, labels: store_online_round(
            self.factory, job_id, out, rnd, dataset, labels, annotator
        )
        return None

    def _tune(self, job_id: int, spec: dict[str, Any], out: Path) -> dict[str, Any]:
        """A hyperparameter search (``phirl.tune``) in this worker.

        ``spec["workers"]`` trial processes share its cores; the study lives in ``out/study.db``
        and ``trials.json`` is refreshed as trials end (``GET /api/tunes/{id}``); a resumed job
        goes on with the study.
        """
        from backend.services.jobs import tune_spec as make_spec
        from phirl.tune import TuneSpec, open_study, run_tune, write_best

        path, env_name, _num = self._dataset(spec["dataset_id"])
        out.mkdir(parents=True, exist_ok=True)
        labels_dir, preferences, _pref_ids = self._label_files(job_id, spec, out)
        workers = int(spec.get("workers", 1))
        raw = make_spec(spec, f"job{job_id}", path, labels_dir, preferences)
        raw["task"] = ROBOSUITE_TASKS.get(env_name, env_name)
        cores = self.settings.worker_cores or available_cores()
        raw["base"] = {"vec_processes": max(1, cores // workers), **raw["base"]}
        tune_spec = TuneSpec.parse(raw, out)
        url = f"sqlite:///{(out / 'study.db').resolve()}"
        started = time.monotonic()
        written, asked = [-1], [0.0]

        def on_progress(finished: int) -> None:  # about every second
            if finished == written[0] and time.monotonic() - asked[0] < 3.0:
                return  # nothing new: the job row is read (for a cancel) every few seconds
            if finished != written[0]:
                write_best(tune_spec, open_study(tune_spec, url), out)
                written[0] = finished
            asked[0] = time.monotonic()
            done = min(1.0, finished / tune_spec.trials)
            fields: dict[str, Any] = {"progress": done, "heartbeat_at": utcnow()}
            if done > 0:
                fields["eta_s"] = (time.monotonic() - started) / done * (1.0 - done)
            self._update(job_id, **fields)  # a cancel is the watcher's

        study = run_tune(tune_spec, out, url, workers=workers, on_progress=on_progress)
        summary = write_best(tune_spec, study, out)
        if "best" not in summary:
            errors = [t["error"] for t in summary["trials"] if "error" in t]
            raise RuntimeError(f"no trial finished{': ' + errors[-1] if errors else ''}")
        states = [t["state"] for t in summary["trials"]]
        return {
            "best": summary["best"],
            "trials": {state: states.count(state) for state in sorted(set(states))},
            "objective": summary["objective"],
        }

    def _clip_look(self, dataset_id: int) -> tuple[int, str]:
        """Size and camera of the dataset's own clips (what its annotators know), or 256, agentview."""
        with session_scope(self.factory) as session:
            ds = session.get(Dataset, dataset_id)
            clips_dir = ds.clips_dir if ds is not None else None
        manifest = Path(clips_dir) / "manifest.json" if clips_dir else None
        if manifest is not None and manifest.is_file():
            data = json.loads(manifest.read_text())
            return int(data.get("size", 256)), str(data.get("camera", "agentview"))
        return 256, "agentview"

    def _render(self, job_id: int, spec: dict[str, Any], out: Path) -> dict[str, Any]:
        from phirl.render.clips import RenderSpec, render_dataset

        path, _env_name, num = self._dataset(spec["dataset_id"])
        clips = self.settings.data_dir / "clips" / f"dataset_{spec['dataset_id']}"
        done = [0]

        def on_demo(_name: str) -> None:
            done[0] += 1
            self._update(job_id, progress=done[0] / max(1, num), heartbeat_at=utcnow())

        manifest = render_dataset(
            path, clips, RenderSpec(camera=spec["camera"], size=spec["size"]), on_demo=on_demo
        )
        with session_scope(self.factory) as session:
            linked = link_clips(session, session.get(Dataset, spec["dataset_id"]), clips)  # type: ignore[arg-type]
        out.mkdir(parents=True, exist_ok=True)
        (out / "summary.json").write_text(json.dumps({"clips": str(clips), "linked": linked}, indent=2))
        return {"clips": str(clips), "linked": linked, "demos": len(manifest["demos"])}

    def _import(self, job_id: int, spec: dict[str, Any]) -> dict[str, Any]:
        """A large dataset file into its reserved dataset, in bounded transactions.

        See :mod:`backend.services.datasets`. A refused file or a cancel leaves nothing (the rows,
        the registry copy and an upload go; the name is free); a shutdown leaves it to the next
        worker, which starts over.
        """
        dataset_id, source = int(spec["dataset_id"]), Path(spec["source"])
        started = time.monotonic()

        def on_progress(done: int, total: int) -> None:
            fraction = done / max(1, total)
            eta = (time.monotonic() - started) / fraction * (1 - fraction) if fraction else None
            self._update(job_id, progress=fraction, eta_s=eta, heartbeat_at=utcnow())

        atomic = self._watch.shield if self._watch is not None else nullcontext
        try:
            ingest_dataset(
                self.factory,
                dataset_id,
                source,
                self.settings.data_dir,
                max_bytes=self.settings.max_dataset_gb << 30,
                on_progress=on_progress,
                atomic=atomic,
            )
        except BaseException as exc:
            if isinstance(exc, JobInterrupted) or (
                self._watch is not None and self._watch.fired is JobInterrupted
            ):
                raise  # the next worker imports it again
            with self._calm():
                abandon_import(self.factory, self.settings.data_dir, dataset_id, spec)
            raise
        with self._calm():  # the dataset is ready: a stop from here on changes nothing
            if spec.get("delete_source"):
                source.unlink(missing_ok=True)
            with session_scope(self.factory) as session:
                dataset = session.get(Dataset, dataset_id)
                assert dataset is not None
                return {"dataset_id": dataset_id, "name": dataset.name, "demos": dataset.num_demos}

    def _evaluate(self, job_id: int, spec: dict[str, Any], out: Path) -> dict[str, Any]:
        from phirl.evaluate import evaluate_run

        with session_scope(self.factory) as session:
            train = session.get(Job, spec["train_job_id"])
            if train is None or train.out_dir is None:
                raise LookupError(f"training job {spec['train_job_id']} has no output folder")
            run_dir = Path(train.out_dir)
        episodes = int(spec["episodes"])

        def on_episode(n: int) -> None:
            self._update(job_id, progress=n / episodes, heartbeat_at=utcnow())

        # first_seed None: the run's own final seeds (checked against its demos' reset seeds).
        first_seed = spec.get("first_seed")
        result = evaluate_run(run_dir, episodes, spec["policy"], first_seed, on_episode=on_episode)
        out.mkdir(parents=True, exist_ok=True)
        (out / "eval.json").write_text(json.dumps(result.to_dict(), indent=2))
        summary = {
            "train_job_id": spec["train_job_id"],
            "policy": spec["policy"],
            **result.summary(),
            "eval_seeds": {"first": (result.seeds or [None])[0], "count": len(result.returns)},
        }
        (out / "summary.json").write_text(json.dumps(summary, indent=2))
        return summary


def warm_up() -> float:
    """Train a tiny run once, so that a worker's first real job does not pay for lazy set-up.

    A fresh process's first training costs about 1.5-2 s more than later ones (imports, torch's
    first kernels, gymnasium registration, HDF5). Returns the seconds it took.
    """
    import tempfile

    from phirl.algos.airl import AIRLConfig
    from phirl.demos.generate import generate_fastlift
    from phirl.demos.hdf5 import write_dataset
    from phirl.train import PPOConfig

    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="phirl-warmup-") as tmp:
        demos = Path(tmp) / "warmup.hdf5"
        write_dataset(demos, generate_fastlift("better", 2, seed=0))
        config = TrainConfig(
            algo="airl",
            demos=str(demos),
            total_steps=128,
            n_envs=2,
            eval_every=0,
            eval_episodes=1,
            checkpoint_every=0,
            ppo=PPOConfig(n_steps=64, batch_size=64, n_epochs=1),
            airl=AIRLConfig(disc_batch_size=64),
        )
        Trainer(config, Path(tmp) / "run").run()
    return time.perf_counter() - t0
