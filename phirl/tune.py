"""Hyperparameter search for one method on one dataset, as the paper did: Optuna, TPE, pruning.

A spec (YAML or JSON)::

    name: fastlift-phirl          # the study's name (default: the spec file's name)
    task: fastlift
    method: phirl
    dataset: {demos: data/mh.hdf5, labels: data/mh-labels}   # relative to the spec's folder
    seed: 0                       # every trial trains with this seed
    trials: 20                    # finished or pruned trials to reach, over every worker
    base: {total_steps: 100000, eval_every: 5, eval_episodes_during: 10}   # TrainConfig fields
    params:                       # any TrainConfig field, nested ones dotted
      ppo.learning_rate: {low: 1.0e-5, high: 1.0e-3, log: true}
      gamma: {low: 0.95, high: 0.999}
      ppo.n_steps: {low: 128, high: 1024, log: true}    # an int field: integers are drawn
      ppo.clip_range: {choices: [0.1, 0.2, 0.3]}
      airl.disc_batch_size: {choices: [128, 256, 512]}
    validation_episodes: 20       # the final policy's evaluation that scores a trial
    sampler_seed: 0
    pruner: {startup_trials: 5, warmup_evaluations: 1}          # MedianPruner; null: none

**What scores a trial**: the mean return of its final policy over ``validation_episodes``
episodes on the selection seeds (from ``selection_first_seed``, 1,000,000,000 by default). Its
in-training evaluations (every ``eval_every`` rounds, the same seeds) only feed the pruner: a
trial whose evaluation falls below the median of completed trials' at the same env step is stopped
(never in its first ``warmup_evaluations`` evaluations, nor before ``startup_trials`` trials have
finished). The selection and final seeds are checked apart from each other and from the demos'
reset seeds, and a trial plays no final-evaluation episode (``eval_episodes`` 0), so the final
seeds stay for the runs that use the tuned settings. Every trial trains with one seed, so the
best trial's score is a noisy maximum: judge the tuned config by retraining it on fresh seeds.

**Sampling**: TPE, after ``min(10, trials // 2)`` random trials. Each worker's sampler seed comes
from ``sampler_seed``, the trials already in the study and the worker's index (and its host for a
server database), so a resumed study or a second machine draws new settings, not the same ones.

**Storage**: an Optuna RDB storage (:func:`storage`): by default a SQLite file ``OUT/study.db``
(several worker processes on one machine can share it), or a Postgres database or schema of its
own for workers on several machines (psycopg comes with the ``service`` extra; Optuna keeps an
Alembic version table of its own, so not the service's schema). A study is its storage and name:
run the same spec against the same storage again and it goes on to ``trials``; a spec changed in
anything but ``trials`` is refused for that study (give it a new name). ``trials`` counts finished
and pruned trials; with several workers up to one more per other worker may finish (each checks
the count when its trial ends; a stop stops the worker that sees it). A failed trial (an
exception: a diverging setting, say) is recorded with its reason and does not count; three
failures in a row stop the study. Trials send a heartbeat: a trial whose worker was killed is
marked failed once its heartbeat is older than twice the heartbeat interval (60 s, so two minutes
by default), when a worker next asks for a trial or the study is summarised, and is run again once
with the same values, from scratch. :func:`write_best` writes the best trial's full
:class:`~phirl.train.TrainConfig` as JSON for ``phirl train --config`` (or to paste into an
experiment spec's ``base`` or ``per_method``).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import multiprocessing
import os
import socket
import threading
import time
import warnings
import zlib
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from phirl.common.files import atomic_write_text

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
#: TrainConfig fields the spec sets itself (``method``, ``task``, ``dataset``, ``seed``): in
#: neither ``base`` nor ``params``.
OWN_FIELDS = {"algo", "task", "demos", "labels", "preferences", "seed"}
#: Fields that decide which episodes a trial plays, or the final evaluation: ``base`` may set
#: them, a search may not.
FIXED_FIELDS = {"eval_episodes", "eval_first_seed", "selection_first_seed", "eval_episodes_during"}
#: Bounds on the settings that size a trial's work (a mistyped exponent must not hang a worker).
LIMITS = {
    "total_steps": (1, 10**9),
    "n_envs": (1, 1024),
    "eval_every": (1, 10**6),
    "eval_episodes_during": (1, 10_000),
    "eval_episodes": (0, 100_000),
}
#: Failed trials in a row that stop a study.
MAX_FAILURES_IN_A_ROW = 3


class TuneSpecError(ValueError):
    """A tuning spec that cannot run; the message says what to fix."""


def _integer(raw: Mapping[str, Any], key: str, default: int, minimum: int | None = None) -> int:
    value = raw.get(key, default)
    if isinstance(value, bool) or not isinstance(value, int):
        raise TuneSpecError(f"{key}: an integer, got {value!r}")
    if minimum is not None and value < minimum:
        raise TuneSpecError(f"{key}: at least {minimum}, got {value}")
    return value


def field_type(dotted: str) -> str:
    """The declared type of a TrainConfig field (``ppo.learning_rate`` -> ``"float"``)."""
    from phirl.train import TrainConfig, nested_configs

    *groups, leaf = dotted.split(".")
    cls: Any = TrainConfig
    for group in groups:
        nested = nested_configs() if cls is TrainConfig else {}
        if group not in nested:
            raise TuneSpecError(
                f"{dotted}: {group!r} is not a group of settings ({sorted(nested_configs())})"
            )
        cls = nested[group]
    fields = {f.name: f for f in dataclasses.fields(cls)}
    if leaf not in fields:
        raise TuneSpecError(f"{dotted}: no such setting")
    if cls is TrainConfig and leaf in nested_configs():
        raise TuneSpecError(f"{dotted}: a group of settings; name one of its fields ({leaf}.<field>)")
    return str(fields[leaf].type)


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
        """From a spec's ``params`` entry, checked against the field's type."""
        if name.split(".")[-1] in OWN_FIELDS | FIXED_FIELDS and "." not in name:
            raise TuneSpecError(f"params.{name}: set by the spec or fixed for every trial, not searched")
        kind = field_type(name)
        if not isinstance(raw, Mapping):
            raise TuneSpecError(f"params.{name}: give {{low: .., high: ..}} or {{choices: [..]}}")
        unknown = sorted(set(raw) - {"low", "high", "log", "choices"})
        if unknown:
            raise TuneSpecError(f"params.{name}: unknown keys {unknown}")
        if "choices" in raw:
            choices = raw["choices"]
            if not isinstance(choices, list) or not choices:
                raise TuneSpecError(f"params.{name}: choices must be a non-empty list")
            if "log" in raw or "low" in raw or "high" in raw:
                raise TuneSpecError(f"params.{name}: choices or a range (low, high, log), not both")
            return cls(name, choices=tuple(tuple(c) if isinstance(c, list) else c for c in choices))
        if kind not in ("int", "float"):
            raise TuneSpecError(f"params.{name}: a {kind} setting takes choices, not a range")
        if "low" not in raw or "high" not in raw:
            raise TuneSpecError(f"params.{name}: a range needs low and high")
        low, high = raw["low"], raw["high"]
        numbers = (int, float) if kind == "float" else (int,)
        if any(isinstance(v, bool) or not isinstance(v, numbers) for v in (low, high)):
            what = "numbers" if kind == "float" else "integers (an int setting)"
            hint = (
                " (YAML reads 1e-5 as text: write 1.0e-5)"
                if any(isinstance(v, str) for v in (low, high))
                else ""
            )
            raise TuneSpecError(f"params.{name}: low and high must be {what}{hint}")
        if not low < high:
            raise TuneSpecError(f"params.{name}: low must be below high")
        log = raw.get("log", False)
        if not isinstance(log, bool):
            raise TuneSpecError(f"params.{name}: log is true or false")
        if log and low <= 0:
            raise TuneSpecError(f"params.{name}: a log range must be positive")
        return cls(name, float(low), float(high), log, integer=kind == "int")

    def suggest(self, trial: Any) -> Any:
        """The field's value for an Optuna trial."""
        if self.choices is not None:
            value = trial.suggest_categorical(self.name, [_storable(c) for c in self.choices])
            return list(value) if isinstance(value, tuple) else value
        assert self.low is not None and self.high is not None
        if self.integer:
            return trial.suggest_int(self.name, int(self.low), int(self.high), log=self.log)
        return trial.suggest_float(self.name, self.low, self.high, log=self.log)

    def example(self) -> Any:
        """A value in range, to check the spec before any trial."""
        if self.choices is not None:
            first = self.choices[0]
            return list(first) if isinstance(first, tuple) else first
        return int(self.low) if self.integer else self.low  # type: ignore[arg-type]


def _storable(choice: Any) -> Any:
    """Optuna stores None, bool, int, float and str choices; a list (``net_arch``) as its JSON."""
    return json.dumps(list(choice)) if isinstance(choice, tuple) else choice


def _set(config: dict[str, Any], dotted: str, value: Any) -> None:
    """``config["ppo"]["learning_rate"] = value`` for ``ppo.learning_rate``."""
    *parents, leaf = dotted.split(".")
    node = config
    for key in parents:
        node = node.setdefault(key, {})
        if not isinstance(node, dict):
            raise TuneSpecError(f"base.{key}: a mapping of settings, as {dotted} is searched in it")
    if isinstance(value, str) and value.startswith("["):
        value = json.loads(value)  # a list choice, as Optuna stored it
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
    def parse(
        cls,
        raw: Mapping[str, Any],
        root: str | os.PathLike[str] = ".",
        name: str = "tune",
        labels_later: bool = False,
    ) -> TuneSpec:
        """Check a spec (relative file paths from ``root``; ``name`` when it names none).

        ``labels_later``: the labels and preferences files are written when the study starts (the
        service exports them from its database then); only the demos must exist now.
        """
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
        extra = sorted(set(dataset) - {"demos", "labels", "preferences"})
        if extra:
            raise TuneSpecError(f"dataset: unknown keys {extra} (demos, labels, preferences)")
        files = {k: str((Path(root) / str(v)).resolve()) for k, v in dataset.items()}
        for key, value in files.items():
            if not Path(value).exists() and not (labels_later and key != "demos"):
                raise TuneSpecError(f"dataset: {key} {value} does not exist")
        if method in NEEDS_PROGRESS and "labels" not in files:
            raise TuneSpecError(f"dataset: {method} needs labels")
        if method in NEEDS_PREFERENCES and "preferences" not in files:
            raise TuneSpecError(f"dataset: {method} needs preferences")
        params_raw = raw.get("params")
        if not isinstance(params_raw, Mapping) or not params_raw:
            raise TuneSpecError("params: name at least one TrainConfig field to search")
        base = raw.get("base") or {}
        if not isinstance(base, Mapping):
            raise TuneSpecError("base: a mapping of TrainConfig fields")
        own = sorted(set(base) & OWN_FIELDS)
        if own:
            raise TuneSpecError(f"base: {own} come from the spec's method, task, dataset and seed")
        pruner = raw.get("pruner", {"startup_trials": 5, "warmup_evaluations": 1})
        if pruner is not None:
            if not isinstance(pruner, Mapping) or set(pruner) - {"startup_trials", "warmup_evaluations"}:
                raise TuneSpecError("pruner: {startup_trials: n, warmup_evaluations: n}, or null for none")
            pruner = {
                "startup_trials": _integer(pruner, "startup_trials", 5, 0),
                "warmup_evaluations": _integer(pruner, "warmup_evaluations", 1, 0),
            }
        spec = cls(
            name=str(raw.get("name") or name),
            method=method,
            task=str(raw.get("task", "fastlift")),
            files=files,
            seed=_integer(raw, "seed", 0, 0),
            trials=_integer(raw, "trials", 20, 1),
            base=dict(base),
            params=[Param.parse(str(k), v) for k, v in params_raw.items()],
            validation_episodes=_integer(raw, "validation_episodes", 20, 1),
            sampler_seed=_integer(raw, "sampler_seed", 0, 0),
            pruner=pruner,
        )
        spec.check_seeds(spec.train_config({p.name: p.example() for p in spec.params}))
        spec._check_largest_round()
        return spec

    def _check_largest_round(self) -> None:
        """The largest round any trial can draw fits :data:`phirl.train.MAX_ROUND_TRANSITIONS`."""
        from phirl.common.limits import check_round_size

        def largest(name: str) -> int | None:
            for p in self.params:
                if p.name == name:
                    return int(max(p.choices) if p.choices is not None else p.high)  # type: ignore[arg-type]
            return None

        example = self.train_config({p.name: p.example() for p in self.params})
        n_envs = largest("n_envs") or example.n_envs
        n_steps = largest("ppo.n_steps") or example.ppo.n_steps
        try:
            check_round_size(n_envs, n_steps)
        except ValueError as exc:
            raise TuneSpecError(f"the search's largest round: {exc}") from exc

    def fingerprint(self) -> str:
        """What makes two runs of a study the same study: everything but ``trials``."""
        data = dataclasses.asdict(self)
        data.pop("trials")
        data["base"].pop("vec_processes", None)  # the machine's share of cores: numbers do not change
        return hashlib.sha256(json.dumps(data, sort_keys=True, default=str).encode()).hexdigest()[:16]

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
        """A trial's :class:`~phirl.train.TrainConfig`: no final evaluation, no checkpoints."""
        from phirl.train import TrainConfig

        config = self.config_dict(values)
        config["eval_episodes"] = 0
        config["checkpoint_every"] = 0  # a trial run again starts from scratch
        try:
            cfg = TrainConfig.from_dict(config)
        except (TypeError, ValueError) as exc:
            raise TuneSpecError(str(exc)) from exc
        if not isinstance(cfg.eval_every, int) or cfg.eval_every <= 0:
            raise TuneSpecError("base.eval_every: a trial reports its in-training evaluations; give > 0")
        for name, (low, high) in LIMITS.items():
            value = getattr(cfg, name)
            if name != "eval_episodes" and (isinstance(value, bool) or not isinstance(value, int)):
                raise TuneSpecError(f"{name}: an integer, got {value!r}")
            if name != "eval_episodes" and not low <= value <= high:
                raise TuneSpecError(f"{name}: between {low} and {high}, got {value}")
        final = self.config_dict(values).get("eval_episodes", 100)
        low, high = LIMITS["eval_episodes"]
        if isinstance(final, bool) or not isinstance(final, int) or not low <= final <= high:
            raise TuneSpecError(f"base.eval_episodes (the final evaluation's): between {low} and {high}")
        return cfg

    def check_seeds(self, trial_config: Any) -> None:
        """Refuse trials whose episodes would overlap the final evaluation's or the demos' scenes.

        Trials play selection seeds, as many as the validation or in-training evaluations take.
        """
        from phirl.demos.hdf5 import read_reset_seeds
        from phirl.evaluate import SeedOverlapError, check_seeds, seed_range
        from phirl.train import TrainConfig

        final = TrainConfig.from_dict(self.config_dict({}))
        played = max(self.validation_episodes, trial_config.eval_episodes_during)
        try:
            check_seeds(
                seed_range(final.eval_first_seed, final.eval_episodes),
                read_reset_seeds(self.files["demos"]),
                seed_range(trial_config.selection_first_seed, played),
            )
        except (SeedOverlapError, ValueError) as exc:
            raise TuneSpecError(str(exc)) from exc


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
    return TuneSpec.parse(raw, path.parent, name=path.stem)


def storage(url: str, heartbeat_s: int = 60) -> Any:
    """An Optuna RDB storage at ``url`` whose trials send a heartbeat every ``heartbeat_s``.

    A trial whose heartbeat stops (its worker was killed) is failed after twice that and queued
    again once with the same values.
    """
    import optuna

    with warnings.catch_warnings():  # Optuna marks its heartbeat experimental
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        return optuna.storages.RDBStorage(
            url,
            engine_kwargs={"connect_args": {"timeout": 60}} if url.startswith("sqlite") else None,
            heartbeat_interval=heartbeat_s,
            heartbeat_stale_trial_callback=optuna.storages.RetryHeartbeatStaleTrialCallback(max_retry=1),
        )


def _sampler(spec: TuneSpec, seed: int) -> Any:
    """TPE after ``min(10, trials // 2)`` random trials."""
    import optuna

    return optuna.samplers.TPESampler(seed=seed, n_startup_trials=min(10, max(1, spec.trials // 2)))


def open_study(spec: TuneSpec, url: str, sampler_seed: int | None = None, heartbeat_s: int = 60) -> Any:
    """The spec's study in the storage at ``url`` (made if new): maximise the validation return.

    Raises :class:`TuneSpecError` if a study of that name was made from another spec.
    """
    import optuna

    pruner: Any = optuna.pruners.NopPruner()
    if spec.pruner is not None:
        pruner = optuna.pruners.MedianPruner(n_startup_trials=spec.pruner["startup_trials"])
    sampler = _sampler(spec, spec.sampler_seed if sampler_seed is None else sampler_seed)
    study = optuna.create_study(
        storage=storage(url, heartbeat_s),
        study_name=spec.name,
        direction="maximize",
        sampler=sampler,
        pruner=pruner,
        load_if_exists=True,
    )
    made_from = study.user_attrs.get("spec")
    if made_from is None:
        study.set_user_attr("spec", spec.fingerprint())
    elif made_from != spec.fingerprint():
        raise TuneSpecError(
            f"study {spec.name!r} in {url} was made from another spec (only trials may change): "
            "give this one its own name, or another --out / --storage"
        )
    return study


def objective(spec: TuneSpec, out: Path) -> Callable[[Any], float]:
    """One trial: train, report each in-training evaluation to the pruner, score the final policy."""
    import optuna

    from phirl.train import make_trainer

    warmup = spec.pruner["warmup_evaluations"] if spec.pruner is not None else 0

    def run(trial: Any) -> float:
        try:
            return play(trial)
        except optuna.TrialPruned:
            raise
        except Exception as exc:  # kept with the trial (Optuna only logs it), then failed
            trial.set_user_attr("error", f"{type(exc).__name__}: {exc}")
            raise

    def play(trial: Any) -> float:
        values = {p.name: p.suggest(trial) for p in spec.params}
        trainer = make_trainer(spec.train_config(values), out / f"trial{trial.number:04d}")
        evaluations = 0

        def on_round(line: dict[str, Any]) -> None:
            nonlocal evaluations
            if line.get("eval_return") is None:
                return
            evaluations += 1
            # At the env step: trials are compared at equal training progress (MedianPruner looks
            # only at completed trials that reported the same step, so searching eval_every or
            # the rollout size mostly turns pruning off).
            trial.report(float(line["eval_return"]), int(line["steps"]))
            if evaluations > warmup and trial.should_prune():
                raise optuna.TrialPruned(f"at {line['steps']} steps: {line['eval_return']:.2f}")

        try:
            summary = trainer.run(on_round=on_round)
            result = trainer.evaluate(spec.validation_episodes)  # selection seeds
        finally:
            trainer.close()
        trial.set_user_attr("validation_success", result.success_rate)
        trial.set_user_attr("worker_pid", os.getpid())
        trial.set_user_attr("steps", summary["steps"])
        (out / f"trial{trial.number:04d}" / "validation.json").write_text(
            json.dumps({**result.to_dict(), "trial": trial.number, "params": trial.params}, indent=1)
        )
        return result.mean_return

    return run


def _stop_after_failures(study: Any, trial: Any) -> None:
    """Stop the study when its last trials all failed (a setting that always breaks)."""
    import optuna

    done = [t for t in study.get_trials(deepcopy=False) if t.state.is_finished()]
    last = done[-MAX_FAILURES_IN_A_ROW:]
    if len(last) == MAX_FAILURES_IN_A_ROW and all(t.state == optuna.trial.TrialState.FAIL for t in last):
        study.stop()


def _sampler_seed(spec: TuneSpec, study: Any, worker: int, url: str) -> int:
    """A worker's TPE seed: new for each start of the study and each worker (and host)."""
    host = "" if url.startswith("sqlite") else socket.gethostname()
    key = json.dumps([spec.sampler_seed, len(study.get_trials(deepcopy=False)), worker, host])
    return zlib.crc32(key.encode())


def _end_with_parent(poll_s: float = 1.0) -> None:
    """In a worker process: exit once the process that started it is gone.

    ``phirl tune`` killed by SIGTERM or SIGKILL runs no clean-up, and its workers would train on
    as orphans; this one's trial is then failed and retried when the study next runs (as a
    killed worker's), and its env processes end with their pipes.
    """
    parent = os.getppid()

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(poll_s)
        os._exit(1)  # no clean-up to wait for: the study marks the trial failed from its heartbeat

    threading.Thread(target=watch, name="end-with-parent", daemon=True).start()


def _work(spec: TuneSpec, out: str, url: str, worker: int, heartbeat_s: int) -> None:
    """One worker: trials of the study until it holds ``spec.trials`` finished or pruned ones."""
    import optuna

    _end_with_parent()

    optuna.logging.set_verbosity(optuna.logging.ERROR)
    study = open_study(spec, url, heartbeat_s=heartbeat_s)
    study.sampler = _sampler(spec, _sampler_seed(spec, study, worker, url))  # seeded by what is there
    if counted(study) >= spec.trials:
        return
    done = optuna.study.MaxTrialsCallback(
        spec.trials, states=(optuna.trial.TrialState.COMPLETE, optuna.trial.TrialState.PRUNED)
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        study.optimize(objective(spec, Path(out)), callbacks=[done, _stop_after_failures], catch=(Exception,))


def counted(study: Any) -> int:
    """Finished and pruned trials: what ``trials`` counts."""
    import optuna

    states = (optuna.trial.TrialState.COMPLETE, optuna.trial.TrialState.PRUNED)
    return len(study.get_trials(deepcopy=False, states=states))


def _fail_stale(study: Any) -> None:
    import optuna

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        optuna.storages.fail_stale_trials(study)


def run_tune(
    spec: TuneSpec,
    out: str | os.PathLike[str],
    url: str | None = None,
    workers: int = 1,
    heartbeat_s: int = 60,
    on_progress: Callable[[int], None] | None = None,
) -> Any:
    """Run the study to ``spec.trials`` trials with ``workers`` processes; returns the study.

    ``url``: the Optuna storage (default a SQLite file ``out/study.db``). Trials train in
    ``out/trial<n>/``. Trials already in the study count: a stopped study goes on where it was.
    ``on_progress`` is called about every second with the number of finished and pruned trials;
    if it raises, the workers are stopped and the exception goes on. Each
    worker process starts its runs' env processes (``vec_processes``): give ``base.vec_processes``
    so that workers x env processes fit the machine's cores.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    url = url or f"sqlite:///{(out / 'study.db').resolve()}"
    study = open_study(spec, url, heartbeat_s=heartbeat_s)  # made (or checked) before any worker
    _fail_stale(study)
    ctx = multiprocessing.get_context("spawn")
    procs = [
        ctx.Process(target=_work, args=(spec, str(out), url, i, heartbeat_s)) for i in range(max(1, workers))
    ]
    try:
        for proc in procs:  # inside the try: a stop while they start ends the ones started
            proc.start()
        while any(p.is_alive() for p in procs):
            if on_progress is not None:
                on_progress(counted(study))  # each second; may raise to stop the study (a cancelled job)
            time.sleep(1.0)
    except BaseException:
        # Stopped: the workers end now; their trials are failed (and retried) when the study
        # next starts, as a killed worker's; their env processes end with their pipes.
        started = [p for p in procs if p.pid is not None]
        for proc in started:
            proc.terminate()
        for proc in started:
            proc.join()
        raise
    for proc in procs:
        proc.join()
    broken = [p.exitcode for p in procs if p.exitcode]
    _fail_stale(study)
    if on_progress is not None:
        on_progress(counted(study))
    if broken:
        raise RuntimeError(f"{len(broken)} tuning worker(s) stopped with exit codes {broken}")
    return study


def write_best(spec: TuneSpec, study: Any, out: str | os.PathLike[str]) -> dict[str, Any]:
    """Write the study's outcome beside its trials; returns what ``trials.json`` holds.

    ``best_config.json``: the best finished trial's full TrainConfig (the final evaluation's
    settings are the base's, not the trials'); ``trials.json``: every trial's state, score,
    values, in-training evaluations (by env step) and, for a failed one, its ``error``.
    """
    import optuna

    from phirl.train import TrainConfig

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    _fail_stale(study)
    all_trials = study.get_trials(deepcopy=False)
    trials = [
        {
            "number": t.number,
            "state": t.state.name,
            "value": t.value,
            "params": t.params,
            "intermediate": {str(k): v for k, v in sorted(t.intermediate_values.items())},
            **t.user_attrs,
        }
        for t in all_trials
    ]
    complete = [t for t in all_trials if t.state == optuna.trial.TrialState.COMPLETE]
    summary: dict[str, Any] = {
        "study": spec.name,
        "method": spec.method,
        "objective": f"final policy's mean return, {spec.validation_episodes} selection-seed episodes",
        "trials": trials,
    }
    if complete:
        best = max(complete, key=lambda t: t.value)
        config = TrainConfig.from_dict(spec.config_dict(best.params)).to_dict()
        atomic_write_text(out / "best_config.json", json.dumps(config, indent=2))
        summary["best"] = {"number": best.number, "value": best.value, "params": best.params}
    atomic_write_text(out / "trials.json", json.dumps(summary, indent=2))  # read while it runs
    return summary
