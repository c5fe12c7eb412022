"""Hyperparameter search for one method on one dataset, as the paper did: Optuna, TPE, pruning.

A spec (YAML or JSON)::

    name: fastlift-phirl
    task: fastlift
    method: phirl
    dataset: {demos: data/mh.hdf5, labels: data/mh-labels}   # relative to the spec's folder
    seed: 0                       # every trial trains with this seed
    trials: 20                    # trials in all (finished or pruned), over every worker
    base: {total_steps: 100000, eval_every: 5, eval_episodes_during: 10}   # TrainConfig fields
    params:                       # any TrainConfig field, nested ones dotted
      ppo.learning_rate: {low: 1.0e-5, high: 1.0e-3, log: true}
      gamma: {low: 0.95, high: 0.999}
      ppo.clip_range: {choices: [0.1, 0.2, 0.3]}
      airl.disc_batch_size: {choices: [128, 256, 512]}
    validation_episodes: 20       # the final policy's evaluation that scores a trial
    sampler_seed: 0
    pruner: {startup_trials: 5, warmup_evaluations: 1}          # MedianPruner; null: none

Each trial trains one run with the base settings and its sampled values. It is scored on
**validation** episodes only: its in-training evaluations (reported to the pruner, which stops a
trial whose evaluation falls below the median of earlier trials at the same round) and, at the
end, ``validation_episodes`` episodes of its final policy, all on the selection seeds (from
``selection_first_seed``, 1,000,000,000 by default), which the trainer checks are apart from the
demos' reset seeds. A trial plays no final-evaluation episode (``eval_episodes`` 0): the final
seeds stay for the study that uses the tuned settings.

The study lives in an Optuna storage (:func:`storage`): a SQLite file by default, a Postgres
database shared by several machines; each worker process of :func:`run_tune` runs trials of the
same study. Trials send a heartbeat, so one whose worker was killed is marked failed when a
worker next asks for a trial and is run again with the same values (once). :func:`write_best`
writes the best trial's full :class:`~phirl.train.TrainConfig` as JSON, which ``phirl train
--config`` and experiment specs (``base``) take.
"""

from __future__ import annotations

import json
import multiprocessing
import os
import warnings
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

#: Keys a tuning spec may have.
SPEC_KEYS = {
    "name",
    "task",
    "method",
    "dataset",
    "seed",
    "trials",
    "base",
    "params",
    "validation_episodes",
    "sampler_seed",
    "pruner",
}


class TuneSpecError(ValueError):
    """A tuning spec that cannot run; the message says what to fix."""


@dataclass(frozen=True)
class Param:
    """One searched field: a float or int range (optionally log-scaled) or a list of choices."""

    #: TrainConfig field, nested ones dotted (``ppo.learning_rate``).
    name: str
    low: float | None = None
    high: float | None = None
    log: bool = False
    choices: tuple[Any, ...] | None = None
    integer: bool = False

    @classmethod
    def parse(cls, name: str, raw: Any) -> Param:
        """From a spec's ``params`` entry; raises :class:`TuneSpecError` on a bad one."""
        if not isinstance(raw, Mapping):
            raise TuneSpecError(f"params.{name}: give {{low: .., high: ..}} or {{choices: [..]}}")
        unknown = sorted(set(raw) - {"low", "high", "log", "choices", "int"})
        if unknown:
            raise TuneSpecError(f"params.{name}: unknown keys {unknown}")
        if "choices" in raw:
            choices = raw["choices"]
            if not isinstance(choices, list) or not choices:
                raise TuneSpecError(f"params.{name}: choices must be a non-empty list")
            return cls(name, choices=tuple(choices))
        if "low" not in raw or "high" not in raw:
            raise TuneSpecError(f"params.{name}: a range needs low and high")
        try:
            low, high = float(raw["low"]), float(raw["high"])
        except (TypeError, ValueError) as exc:
            raise TuneSpecError(f"params.{name}: low and high must be numbers") from exc
        if not low < high:
            raise TuneSpecError(f"params.{name}: low must be below high")
        log = bool(raw.get("log", False))
        if log and low <= 0:
            raise TuneSpecError(f"params.{name}: a log range must be positive")
        return cls(name, low, high, log, integer=bool(raw.get("int", False)))

    def suggest(self, trial: Any) -> Any:
        """The field's value for an Optuna trial."""
        if self.choices is not None:
            return trial.suggest_categorical(self.name, list(self.choices))
        assert self.low is not None and self.high is not None
        if self.integer:
            return trial.suggest_int(self.name, int(self.low), int(self.high), log=self.log)
        return trial.suggest_float(self.name, self.low, self.high, log=self.log)

    def example(self) -> Any:
        """A value in range, to check the spec before any trial."""
        if self.choices is not None:
            return self.choices[0]
        return int(self.low) if self.integer else self.low  # type: ignore[arg-type]


def _set(config: dict[str, Any], dotted: str, value: Any) -> None:
    """``config["ppo"]["learning_rate"] = value`` for ``ppo.learning_rate``."""
    *parents, leaf = dotted.split(".")
    node = config
    for key in parents:
        node = node.setdefault(key, {})
        if not isinstance(node, dict):
            raise TuneSpecError(f"params.{dotted}: {key} is not a group of settings")
    node[leaf] = value


@dataclass
class TuneSpec:
    """A checked tuning spec (see the module docstring)."""

    name: str
    method: str
    task: str
    files: dict[str, str]
    seed: int
    trials: int
    base: dict[str, Any]
    params: list[Param]
    validation_episodes: int
    sampler_seed: int
    pruner: dict[str, int] | None

    @classmethod
    def parse(cls, raw: Mapping[str, Any], root: str | os.PathLike[str] = ".") -> TuneSpec:
        """Check a spec (relative file paths from ``root``) and every trial's config shape."""
        from phirl.algos import ALGOS, NEEDS_PREFERENCES, NEEDS_PROGRESS

        unknown = sorted(set(raw) - SPEC_KEYS)
        if unknown:
            raise TuneSpecError(f"unknown spec keys: {unknown}")
        method = str(raw.get("method", "phirl"))
        if method not in ALGOS:
            raise TuneSpecError(f"unknown method {method!r}: use one of {list(ALGOS)}")
        dataset = raw.get("dataset")
        if not isinstance(dataset, Mapping) or "demos" not in dataset:
            raise TuneSpecError("dataset: give {demos: ..., labels: ...} (labels for phirl)")
        files = {
            k: str((Path(root) / str(v)).resolve())
            for k, v in dataset.items()
            if k in ("demos", "labels", "preferences")
        }
        for key, value in files.items():
            if not Path(value).exists():
                raise TuneSpecError(f"dataset: {key} {value} does not exist")
        if method in NEEDS_PROGRESS and "labels" not in files:
            raise TuneSpecError(f"dataset: {method} needs labels")
        if method in NEEDS_PREFERENCES and "preferences" not in files:
            raise TuneSpecError(f"dataset: {method} needs preferences")
        params_raw = raw.get("params")
        if not isinstance(params_raw, Mapping) or not params_raw:
            raise TuneSpecError("params: name at least one TrainConfig field to search")
        trials = raw.get("trials", 20)
        if not isinstance(trials, int) or trials < 1:
            raise TuneSpecError("trials: a positive integer")
        episodes = raw.get("validation_episodes", 20)
        if not isinstance(episodes, int) or episodes < 1:
            raise TuneSpecError("validation_episodes: a positive integer")
        pruner = raw.get("pruner", {"startup_trials": 5, "warmup_evaluations": 1})
        if pruner is not None:
            if not isinstance(pruner, Mapping) or set(pruner) - {"startup_trials", "warmup_evaluations"}:
                raise TuneSpecError("pruner: {startup_trials: n, warmup_evaluations: n}, or null for none")
            pruner = {k: int(v) for k, v in pruner.items()}
        spec = cls(
            name=str(raw.get("name") or "tune"),
            method=method,
            task=str(raw.get("task", "fastlift")),
            files=files,
            seed=int(raw.get("seed", 0)),
            trials=trials,
            base=dict(raw.get("base") or {}),
            params=[Param.parse(str(k), v) for k, v in params_raw.items()],
            validation_episodes=episodes,
            sampler_seed=int(raw.get("sampler_seed", 0)),
            pruner=pruner,
        )
        spec.train_config({p.name: p.example() for p in spec.params})  # every field exists
        return spec

    def config_dict(self, values: Mapping[str, Any]) -> dict[str, Any]:
        """A trial's TrainConfig as a dict: base, dataset, method and seed, then ``values``."""
        from phirl.algos import NEEDS_PREFERENCES, NEEDS_PROGRESS

        config = json.loads(json.dumps(self.base))  # a deep copy
        config.update(algo=self.method, task=self.task, seed=self.seed, demos=self.files["demos"])
        config["labels"] = self.files.get("labels") if self.method in NEEDS_PROGRESS else None
        config["preferences"] = self.files.get("preferences") if self.method in NEEDS_PREFERENCES else None
        for name, value in values.items():
            _set(config, name, value)
        return config

    def train_config(self, values: Mapping[str, Any]) -> Any:
        """The trial's :class:`~phirl.train.TrainConfig` (no final evaluation), checked."""
        from phirl.train import TrainConfig

        config = self.config_dict(values)
        config["eval_episodes"] = 0
        try:
            cfg = TrainConfig.from_dict(config)
        except (TypeError, ValueError) as exc:
            raise TuneSpecError(str(exc)) from exc
        if cfg.eval_every <= 0:
            raise TuneSpecError("base.eval_every: a trial reports its in-training evaluations; give > 0")
        return cfg


def load_spec(path: str | os.PathLike[str]) -> TuneSpec:
    """Read and check a tuning spec file (YAML or JSON); paths in it are from its folder."""
    import yaml

    path = Path(path)
    try:
        raw = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise TuneSpecError(f"{path}: not YAML or JSON: {exc}") from exc
    if not isinstance(raw, Mapping):
        raise TuneSpecError(f"{path}: a spec is a mapping of keys")
    return TuneSpec.parse(raw, path.parent)


def storage(url: str, heartbeat_s: int = 60) -> Any:
    """An Optuna RDB storage at ``url`` whose trials send a heartbeat every ``heartbeat_s``.

    A trial whose heartbeat stops (its worker was killed) is failed after twice that and queued
    again once with the same values. Give Optuna its own database or Postgres schema (``...?options=
    -csearch_path%3Dtuning``): it keeps an Alembic version table of its own.
    """
    import optuna

    with warnings.catch_warnings():  # Optuna marks its heartbeat experimental
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        return optuna.storages.RDBStorage(
            url,
            heartbeat_interval=heartbeat_s,
            heartbeat_stale_trial_callback=optuna.storages.RetryHeartbeatStaleTrialCallback(max_retry=1),
        )


def open_study(spec: TuneSpec, url: str, sampler_seed: int | None = None, heartbeat_s: int = 60) -> Any:
    """The spec's study in the storage at ``url`` (made if new): maximise the validation return."""
    import optuna

    pruner: Any = optuna.pruners.NopPruner()
    if spec.pruner is not None:
        pruner = optuna.pruners.MedianPruner(
            n_startup_trials=spec.pruner.get("startup_trials", 5),
            n_warmup_steps=spec.pruner.get("warmup_evaluations", 1),
        )
    sampler = optuna.samplers.TPESampler(
        seed=spec.sampler_seed if sampler_seed is None else sampler_seed,
        n_startup_trials=min(10, max(1, spec.trials // 2)),
    )
    return optuna.create_study(
        storage=storage(url, heartbeat_s),
        study_name=spec.name,
        direction="maximize",
        sampler=sampler,
        pruner=pruner,
        load_if_exists=True,
    )


def objective(spec: TuneSpec, out: Path) -> Callable[[Any], float]:
    """One trial: train, report each in-training evaluation to the pruner, score the final policy."""
    import optuna

    from phirl.train import Trainer

    def run(trial: Any) -> float:
        values = {p.name: p.suggest(trial) for p in spec.params}
        trainer = Trainer(spec.train_config(values), out / f"trial{trial.number:04d}")
        evaluations = 0

        def on_round(line: dict[str, Any]) -> None:
            nonlocal evaluations
            if line.get("eval_return") is None:
                return
            evaluations += 1
            trial.report(float(line["eval_return"]), evaluations)
            if trial.should_prune():
                raise optuna.TrialPruned(f"evaluation {evaluations}: {line['eval_return']:.2f}")

        try:
            summary = trainer.run(on_round=on_round)
            result = trainer.evaluate(spec.validation_episodes)  # selection seeds
        finally:
            trainer.close()
        trial.set_user_attr("validation_success", result.success_rate)
        trial.set_user_attr("worker_pid", os.getpid())
        trial.set_user_attr("steps", summary["steps"])
        return result.mean_return

    return run


def _work(spec: TuneSpec, out: str, url: str, sampler_seed: int, heartbeat_s: int) -> None:
    """One worker: trials of the study until it holds ``spec.trials`` finished or pruned ones."""
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = open_study(spec, url, sampler_seed, heartbeat_s)
    done = optuna.study.MaxTrialsCallback(
        spec.trials, states=(optuna.trial.TrialState.COMPLETE, optuna.trial.TrialState.PRUNED)
    )
    if _counted(study) >= spec.trials:
        return
    study.optimize(objective(spec, Path(out)), callbacks=[done], catch=())


def _counted(study: Any) -> int:
    import optuna

    states = (optuna.trial.TrialState.COMPLETE, optuna.trial.TrialState.PRUNED)
    return len(study.get_trials(deepcopy=False, states=states))


def run_tune(
    spec: TuneSpec,
    out: str | os.PathLike[str],
    url: str | None = None,
    workers: int = 1,
    heartbeat_s: int = 60,
) -> Any:
    """Run the study to ``spec.trials`` trials with ``workers`` processes; returns the study.

    ``url``: the Optuna storage (default a SQLite file ``out/study.db``). Trials train in
    ``out/trial<n>/``. Already finished trials count: a stopped study goes on where it was.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    url = url or f"sqlite:///{(out / 'study.db').resolve()}"
    if workers <= 1:
        _work(spec, str(out), url, spec.sampler_seed, heartbeat_s)
    else:
        open_study(spec, url, heartbeat_s=heartbeat_s)  # made once, before the workers race to make it
        ctx = multiprocessing.get_context("spawn")
        procs = [
            ctx.Process(target=_work, args=(spec, str(out), url, spec.sampler_seed + i, heartbeat_s))
            for i in range(workers)
        ]
        for proc in procs:
            proc.start()
        for proc in procs:
            proc.join()
        failed = [p.exitcode for p in procs if p.exitcode]
        if failed:
            raise RuntimeError(f"{len(failed)} tuning worker(s) failed (exit codes {failed})")
    return open_study(spec, url, heartbeat_s=heartbeat_s)


def write_best(spec: TuneSpec, study: Any, out: str | os.PathLike[str]) -> dict[str, Any]:
    """Write the study's outcome beside its trials; returns what ``trials.json`` holds.

    ``best_config.json``: the best finished trial's full TrainConfig (the final evaluation's
    settings are the base's, not the trials'); ``trials.json``: every trial's state, score,
    values and in-training evaluations.
    """
    import optuna

    from phirl.train import TrainConfig

    out = Path(out)
    trials = [
        {
            "number": t.number,
            "state": t.state.name,
            "value": t.value,
            "params": t.params,
            "intermediate": {str(k): v for k, v in sorted(t.intermediate_values.items())},
            **t.user_attrs,
        }
        for t in study.get_trials(deepcopy=False)
    ]
    complete = [t for t in study.get_trials(deepcopy=False) if t.state == optuna.trial.TrialState.COMPLETE]
    summary: dict[str, Any] = {"study": spec.name, "method": spec.method, "trials": trials}
    if complete:
        best = study.best_trial
        config = TrainConfig.from_dict(spec.config_dict(best.params)).to_dict()
        (out / "best_config.json").write_text(json.dumps(config, indent=2))
        summary["best"] = {"number": best.number, "value": best.value, "params": best.params}
    (out / "trials.json").write_text(json.dumps(summary, indent=2))
    return summary
