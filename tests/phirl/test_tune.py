"""Hyperparameter search (``phirl tune``): refused specs, a study that picks the better setting,
resuming after a killed worker, and two workers sharing one study on Postgres."""

from __future__ import annotations

import json
import multiprocessing
import os
import signal
import time
from pathlib import Path
from typing import Any

import optuna
import pytest
from typer.testing import CliRunner

from phirl.cli import app
from phirl.train import TrainConfig
from phirl.tune import (
    MAX_FAILURES_IN_A_ROW,
    TuneSpec,
    TuneSpecError,
    _work,
    counted,
    load_spec,
    open_study,
    run_tune,
    write_best,
)

GOOD_LR, SMALL_LR = 3e-4, 3e-5  # the library's learning rate, and one 10x too small

# 2 envs x 256 steps a round, 8 rounds; an evaluation every 2 rounds (the pruner's reports)
BASE: dict[str, Any] = {
    "n_envs": 2,
    "total_steps": 4096,
    "eval_every": 2,
    "eval_episodes_during": 3,
    "checkpoint_every": 0,
    "ppo": {"n_steps": 256, "batch_size": 128, "n_epochs": 2},
    "airl": {"disc_batch_size": 128},
}


def _spec(files: tuple[Path, Path], **kw: Any) -> dict[str, Any]:
    demos, labels = files
    return {
        "name": "lr",
        "method": "phirl",
        "dataset": {"demos": str(demos), "labels": str(labels)},
        "trials": 4,
        "validation_episodes": 5,
        "base": BASE,
        "params": {"ppo.learning_rate": {"choices": [SMALL_LR, GOOD_LR]}},
        "pruner": None,
        **kw,
    }


def _states(study: Any) -> list[str]:
    return [t.state.name for t in study.get_trials(deepcopy=False)]


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"colour": "red"}, "unknown spec keys"),
        ({"method": "magic"}, "unknown method"),
        ({"params": {}}, "params: name at least one"),
        ({"params": {"ppo.learning_rate": {"low": 1e-3, "high": 1e-4}}}, "low must be below high"),
        ({"params": {"ppo.learning_rate": {"low": 0.0, "high": 1e-3, "log": True}}}, "log range"),
        ({"params": {"ppo.learning_rate": {"choices": []}}}, "non-empty list"),
        ({"params": {"ppo.no_such_setting": {"choices": [1]}}}, "no_such_setting"),
        ({"trials": 0}, "trials"),
        ({"base": {**BASE, "eval_every": 0}}, "eval_every"),
        ({"pruner": {"patience": 3}}, "pruner"),
        ({"pruner": {"startup_trials": "x"}}, "startup_trials: an integer"),
        ({"params": {"gamma.x": {"choices": [1]}}}, "not a group of settings"),
        ({"params": {"ppo": {"choices": [1]}}}, "a group of settings"),
        ({"params": {"ppo.n_steps": {"low": 64.5, "high": 512}}}, "integers"),
        ({"params": {"ppo.clip_range": {"choices": [0.1], "log": True}}}, "not both"),
        ({"params": {"eval_episodes": {"choices": [5, 10]}}}, "not searched"),
        ({"params": {"seed": {"choices": [0, 1]}}}, "not searched"),
        ({"seed": "abc"}, "seed: an integer"),
        ({"trials": True}, "trials: an integer"),
        ({"base": {**BASE, "seed": 3}}, "come from the spec"),
        ({"base": "file.json"}, "base: a mapping"),
        ({"base": {**BASE, "selection_first_seed": 2_000_000_000 - 3}}, "overlap|selection"),
    ],
)
def test_a_spec_that_cannot_run_is_refused_before_any_trial(mh_files, change: dict, message: str) -> None:
    with pytest.raises(TuneSpecError, match=message):
        TuneSpec.parse(_spec(mh_files, **change))


def test_a_spec_needs_its_files_and_the_method_s_labels(tmp_path: Path, mh_files) -> None:
    demos, _ = mh_files
    with pytest.raises(TuneSpecError, match=r"unknown keys \['label'\]"):
        TuneSpec.parse({**_spec(mh_files), "method": "airl", "dataset": {"demos": str(demos), "label": "x"}})
    with pytest.raises(TuneSpecError, match="phirl needs labels"):
        TuneSpec.parse({**_spec(mh_files), "dataset": {"demos": str(demos)}})
    with pytest.raises(TuneSpecError, match="does not exist"):
        TuneSpec.parse({**_spec(mh_files), "dataset": {"demos": str(tmp_path / "none.hdf5")}})
    (tmp_path / "bad.yaml").write_text("name: [unclosed\n")
    with pytest.raises(TuneSpecError, match="not YAML"):
        load_spec(tmp_path / "bad.yaml")


def test_a_tiny_study_does_not_choose_a_learning_rate_ten_times_too_small(tmp_path: Path, mh_files) -> None:
    """Four PHIRL trials on the fast task (TPE over two learning rates): both are tried, the
    library's one scores higher on the validation seeds, and the best config trains as it is."""
    spec = TuneSpec.parse(_spec(mh_files))
    study = run_tune(spec, tmp_path / "tune")
    result = write_best(spec, study, tmp_path / "tune")
    assert _states(study) == ["COMPLETE"] * 4
    scores: dict[float, set[float]] = {}
    for trial in result["trials"]:
        scores.setdefault(trial["params"]["ppo.learning_rate"], set()).add(round(trial["value"], 9))
    assert set(scores) == {SMALL_LR, GOOD_LR}  # both tried
    assert all(len(v) == 1 for v in scores.values())  # same settings and seed, same score
    assert max(scores[GOOD_LR]) > max(scores[SMALL_LR])
    assert result["best"]["params"] == {"ppo.learning_rate": GOOD_LR}
    for trial_dir in sorted((tmp_path / "tune").glob("trial[0-9]*")):
        summary = json.loads((trial_dir / "summary.json").read_text())
        assert summary["eval_seeds"]["count"] == 0 and summary["eval_return"] is None  # no final seeds
        lines = [json.loads(x) for x in (trial_dir / "metrics.jsonl").read_text().splitlines()]
        assert [ln["round"] for ln in lines if "eval_return" in ln] == [2, 4, 6, 8]

    best = json.loads((tmp_path / "tune" / "best_config.json").read_text())
    cfg = TrainConfig.from_dict(best)
    assert cfg.ppo.learning_rate == GOOD_LR and cfg.eval_episodes == 100 and cfg.total_steps == 4096
    run = tmp_path / "again"
    out = CliRunner().invoke(
        app,
        [
            "train",
            "--config",
            str(tmp_path / "tune" / "best_config.json"),
            "--out",
            str(run),
            "--steps",
            "512",
        ],
    )
    assert out.exit_code == 0, out.output
    used = json.loads((run / "config.json").read_text())
    assert used["ppo"]["learning_rate"] == GOOD_LR and used["total_steps"] == 512  # the flag given wins
    assert used["n_envs"] == 2 and used["eval_every"] == 2  # the flags not given leave the config


def test_a_killed_worker_s_trial_is_failed_and_run_again_when_the_study_goes_on(
    tmp_path: Path, mh_files
) -> None:
    spec = TuneSpec.parse(_spec(mh_files, trials=2, base={**BASE, "total_steps": 8192}))
    url = f"sqlite:///{tmp_path / 'study.db'}"
    open_study(spec, url, heartbeat_s=1)
    worker = multiprocessing.get_context("spawn").Process(
        target=_work, args=(spec, str(tmp_path / "tune"), url, 0, 1)
    )
    worker.start()
    deadline = time.monotonic() + 120
    while "RUNNING" not in _states(open_study(spec, url, heartbeat_s=1)):
        assert time.monotonic() < deadline and worker.is_alive(), "no trial started"
        time.sleep(0.5)
    time.sleep(2)  # a heartbeat or two
    os.kill(worker.pid, signal.SIGKILL)
    worker.join()
    killed = next(t for t in open_study(spec, url, heartbeat_s=1).get_trials() if t.state.name == "RUNNING")
    time.sleep(2.5)  # past the grace period (two heartbeats)

    study = run_tune(spec, tmp_path / "tune", url, heartbeat_s=1)  # the same command again
    trials = study.get_trials()
    assert trials[killed.number].state.name == "FAIL"  # marked, not lost
    retried = [
        t
        for t in trials
        if optuna.storages.RetryHeartbeatStaleTrialCallback.retried_trial_number(t) == killed.number
    ]
    assert len(retried) == 1 and retried[0].state.name == "COMPLETE"
    assert retried[0].params == killed.params  # run again with the same values
    assert sum(t.state.name == "COMPLETE" for t in trials) == 2


@pytest.mark.postgres
def test_two_workers_share_one_study_on_postgres(tmp_path: Path, mh_files) -> None:
    from tests.backend.conftest import postgres_schema_url

    schema = postgres_schema_url()
    url = next(schema)
    try:
        spec = TuneSpec.parse(_spec(mh_files, trials=2))
        study = run_tune(spec, tmp_path / "tune", url, workers=2)
        done = [t for t in study.get_trials() if t.state.name == "COMPLETE"]
        assert len(done) >= 2  # a worker may start one more before it sees the count reached
        assert len({t.user_attrs["worker_pid"] for t in done}) == 2  # both workers ran trials
        assert len({t.number for t in done}) == len(done)
    finally:
        schema.close()


def test_the_tune_command_reports_and_refuses_clearly(tmp_path: Path, mh_files) -> None:
    spec = _spec(mh_files, trials=1, base={**BASE, "total_steps": 1024})
    (tmp_path / "spec.json").write_text(json.dumps(spec))
    runner = CliRunner()
    out = runner.invoke(app, ["tune", str(tmp_path / "spec.json"), "--out", str(tmp_path / "t")])
    assert out.exit_code == 0, out.output
    assert "best: trial 0" in out.output and (tmp_path / "t" / "best_config.json").exists()
    (tmp_path / "bad.json").write_text(json.dumps({**spec, "trials": -1}))
    refused = runner.invoke(app, ["tune", str(tmp_path / "bad.json")])
    assert refused.exit_code == 2 and "trials" in refused.output
    refused = runner.invoke(app, ["tune", str(tmp_path / "spec.json"), "--workers", "0"])
    assert refused.exit_code == 2 and "--workers" in refused.output


def test_a_trial_below_the_median_is_pruned_at_the_same_env_step(tmp_path: Path, mh_files) -> None:
    """The second trial (a learning rate that cannot learn) falls below the first's evaluation
    at the same env step and is stopped there; its env processes are gone with it."""
    spec = TuneSpec.parse(
        _spec(
            mh_files,
            trials=2,
            params={"ppo.learning_rate": {"choices": [GOOD_LR, 1e-9]}},
            pruner={"startup_trials": 1, "warmup_evaluations": 1},
        )
    )
    url = f"sqlite:///{tmp_path / 'study.db'}"
    study = open_study(spec, url)
    study.enqueue_trial({"ppo.learning_rate": GOOD_LR})
    study.enqueue_trial({"ppo.learning_rate": 1e-9})
    run_tune(spec, tmp_path / "tune", url)
    first, second = open_study(spec, url).get_trials()
    assert first.state.name == "COMPLETE" and second.state.name == "PRUNED"
    assert sorted(first.intermediate_values) == [1024, 2048, 3072, 4096]  # reported by env step
    # not at its first evaluation (warm-up), at the first after it where it was below the median
    assert 1024 < max(second.intermediate_values) < 4096
    assert counted(open_study(spec, url)) == 2
    assert not multiprocessing.active_children()


def test_failed_trials_are_recorded_and_the_study_goes_on_or_stops(tmp_path: Path, mh_files) -> None:
    """A setting that breaks training fails its trial with the reason kept; the next trial runs and
    the best config is written. Settings that always break stop the study after a few in a row."""
    params = {"ppo.batch_size": {"choices": [1, 128]}}  # SB3 refuses a minibatch of one
    spec = TuneSpec.parse(_spec(mh_files, trials=1, params=params, base={**BASE, "total_steps": 1024}))
    url = f"sqlite:///{tmp_path / 'a.db'}"
    study = open_study(spec, url)
    study.enqueue_trial({"ppo.batch_size": 1})
    study.enqueue_trial({"ppo.batch_size": 128})
    run_tune(spec, tmp_path / "a", url)
    result = write_best(spec, open_study(spec, url), tmp_path / "a")
    states = [t["state"] for t in result["trials"]]
    assert states == ["FAIL", "COMPLETE"]
    assert "batch_size" in result["trials"][0]["error"]
    assert result["best"]["params"] == {"ppo.batch_size": 128}

    broken = _spec(mh_files, name="broken", trials=2, params={"ppo.batch_size": {"choices": [1]}})
    (tmp_path / "broken.json").write_text(json.dumps(broken))
    out = CliRunner().invoke(app, ["tune", str(tmp_path / "broken.json"), "--out", str(tmp_path / "b")])
    assert out.exit_code == 1 and "no trial finished" in out.output and "failed" in out.output
    trials = json.loads((tmp_path / "b" / "trials.json").read_text())["trials"]
    assert [t["state"] for t in trials] == ["FAIL"] * MAX_FAILURES_IN_A_ROW  # stopped, not looping


def test_a_resumed_study_draws_new_settings_and_refuses_another_spec(tmp_path: Path, mh_files) -> None:
    kw = dict(params={"ppo.learning_rate": {"low": 1e-5, "high": 1e-3, "log": True}})
    base = {**BASE, "total_steps": 1024}
    url = f"sqlite:///{tmp_path / 'study.db'}"
    run_tune(TuneSpec.parse(_spec(mh_files, trials=2, base=base, **kw)), tmp_path / "tune", url)
    study = run_tune(TuneSpec.parse(_spec(mh_files, trials=4, base=base, **kw)), tmp_path / "tune", url)
    drawn = [t.params["ppo.learning_rate"] for t in study.get_trials()]
    assert len(drawn) == 4 and len(set(drawn)) == 4  # the second start's random draws are new ones
    changed = TuneSpec.parse(_spec(mh_files, trials=4, base={**base, "total_steps": 1536}, **kw))
    with pytest.raises(TuneSpecError, match="made from another spec"):
        run_tune(changed, tmp_path / "tune", url)


def test_two_worker_processes_share_one_sqlite_study(tmp_path: Path, mh_files) -> None:
    spec = TuneSpec.parse(_spec(mh_files, trials=2, base={**BASE, "total_steps": 2048, "vec_processes": 1}))
    seen: list[int] = []
    study = run_tune(spec, tmp_path / "tune", workers=2, on_progress=seen.append)
    done = [t for t in study.get_trials() if t.state.name == "COMPLETE"]
    assert len(done) >= 2 and len({t.user_attrs["worker_pid"] for t in done}) == 2
    assert seen[0] == 0 and seen[-1] == len(done)


def test_a_stopped_study_stops_its_trial_processes(tmp_path: Path, mh_files) -> None:
    """What a cancelled tune job does: the progress callback raises, the trial processes end, the
    exception goes on, and the study goes on from there when started again."""
    base = {**BASE, "total_steps": 100_000, "vec_env": "subproc", "vec_processes": 2}
    spec = TuneSpec.parse(_spec(mh_files, trials=2, base=base))
    calls: list[int] = []
    grandchildren: list[int] = []

    def stop(finished: int) -> None:
        calls.append(finished)
        deadline = time.monotonic() + 120
        while not (tmp_path / "tune" / "trial0000" / "metrics.jsonl").exists():  # a trial is training
            assert time.monotonic() < deadline
            time.sleep(0.2)
        for worker in multiprocessing.active_children():  # the trial's env processes
            grandchildren.extend(
                int(c) for c in Path(f"/proc/{worker.pid}/task/{worker.pid}/children").read_text().split()
            )
        raise KeyboardInterrupt

    url = f"sqlite:///{tmp_path / 'study.db'}"
    with pytest.raises(KeyboardInterrupt):
        run_tune(spec, tmp_path / "tune", url, on_progress=stop)
    assert not multiprocessing.active_children()  # the worker gone
    assert grandchildren  # it had env processes; they end with their pipes
    deadline = time.monotonic() + 20
    while any(Path(f"/proc/{pid}").exists() for pid in grandchildren) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert not any(Path(f"/proc/{pid}").exists() for pid in grandchildren)
    assert calls and calls[-1] == 0
    assert _states(open_study(spec, url)) == ["RUNNING"]  # failed by its heartbeat on the next start


def test_a_killed_tune_command_leaves_no_trial_process(tmp_path: Path, mh_files) -> None:
    """SIGKILL to `phirl tune` (no clean-up runs): its trial workers notice and exit, and their
    env processes end with their pipes (was: they trained on as orphans)."""
    import signal
    import subprocess
    import sys

    base = {**BASE, "total_steps": 1_000_000, "vec_env": "subproc", "vec_processes": 2}
    (tmp_path / "spec.json").write_text(json.dumps(_spec(mh_files, trials=2, base=base)))
    cmd = [
        sys.executable,
        "-m",
        "phirl.cli",
        "tune",
        str(tmp_path / "spec.json"),
        "--out",
        str(tmp_path / "t"),
    ]
    tune = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)

    def descendants(pid: int) -> list[int]:
        try:
            kids = [int(c) for c in Path(f"/proc/{pid}/task/{pid}/children").read_text().split()]
        except OSError:
            return []
        return kids + [g for k in kids for g in descendants(k)]

    try:
        deadline = time.monotonic() + 120
        while not (tmp_path / "t" / "trial0000" / "metrics.jsonl").exists():  # a trial is training
            assert time.monotonic() < deadline and tune.poll() is None
            time.sleep(0.2)
        family = descendants(tune.pid)
        assert len(family) >= 3  # a trial worker and its env processes (and a resource tracker)
        tune.send_signal(signal.SIGKILL)
        tune.wait()
        deadline = time.monotonic() + 20
        alive = family
        while alive and time.monotonic() < deadline:
            alive = [p for p in family if Path(f"/proc/{p}").exists() and "Z" not in _state(p)]
            time.sleep(0.2)
        assert not alive, alive
    finally:
        if tune.poll() is None:
            tune.kill()


def _state(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return "X"
