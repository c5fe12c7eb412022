"""How well a learned reward tracks the task's true progress along demos.

A policy's return after a short run is noisy (seeds differ by tens of points) and says little when
no policy has learned the task yet; the reward itself can still be judged. For each run, ``g`` is
evaluated at every frame of a dataset's demos and compared with the task's privileged progress
oracle at the same states (``phirl.labels.oracle``): Spearman's rank correlation over all frames
pooled (does a higher reward mean more progress, across demos of different skill?) and the median
over demos of the within-demo correlation (does the reward rise as a demo advances?). The same two
against the task's own dense reward (the reward each step of a demo earned, stored in the file):
``g`` at the frame a step reached against that step's reward, so the yardstick is not only the
oracle that made PHIRL's simulated labels.

Judge on held-out demos from scenes no training demo started in (``demos=``): a run's own demos
include the ones it was trained on and annotated. Held-out demos whose reset seeds overlap the
training demos' are refused (:class:`~phirl.evaluate.SeedOverlapError`).
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from scipy import stats

from phirl.demos.hdf5 import DemoDataset, read_dataset, read_reset_seeds
from phirl.labels.oracle import dataset_oracle
from phirl.trained_reward import load_trained_reward, run_config


def true_progress(dataset: DemoDataset, task: str) -> dict[str, np.ndarray]:
    """Per demo, the oracle's progress (0-100) at frames ``0..N-1`` (the states before each action)."""
    with dataset_oracle(dataset, task) as oracle:
        out = {}
        for demo in dataset.demos:
            of_state = oracle(demo)
            out[demo.name] = np.array([of_state(s) for s in demo.states[: len(demo)]], dtype=np.float64)
    return out


def progress_correlation(
    run: str | os.PathLike[str],
    dataset: DemoDataset | None = None,
    progress: Mapping[str, np.ndarray] | None = None,
) -> dict[str, float]:
    """Spearman correlations between a run's ``g`` and true progress on ``dataset``'s demos.

    ``dataset`` defaults to the run's own demos (``config.json``); ``progress`` (from
    :func:`true_progress`) can be passed to reuse it across runs. Returns ``pooled`` (all frames)
    and ``per_demo_median`` (demos whose progress is constant are left out of it).
    """
    reward = load_trained_reward(run, dataset)
    data = reward.demos
    truth = progress if progress is not None else true_progress(data, reward.config["task"])
    rewards, truths, per_demo = [], [], []
    reached, dense, per_demo_dense = [], [], []
    for demo in data.demos:
        frames = reward.g(demo.flat_obs(reward.keys))
        g = frames[: len(demo)]
        p = np.asarray(truth[demo.name], dtype=np.float64)
        rewards.append(g)
        truths.append(p)
        if np.ptp(p) > 0 and np.ptp(g) > 0:
            per_demo.append(float(stats.spearmanr(g, p).statistic))
        # a step's dense reward is the env's judgement of the state it reached: frame t + 1
        r = np.asarray(demo.rewards, dtype=np.float64)
        reached.append(frames[1 : len(demo) + 1])
        dense.append(r)
        if np.ptp(r) > 0 and np.ptp(reached[-1]) > 0:
            per_demo_dense.append(float(stats.spearmanr(reached[-1], r).statistic))
    pooled = float(stats.spearmanr(np.concatenate(rewards), np.concatenate(truths)).statistic)
    all_dense = np.concatenate(dense)
    return {
        "pooled": pooled,
        "per_demo_median": float(np.median(per_demo)) if per_demo else float("nan"),
        "dense_pooled": float(stats.spearmanr(np.concatenate(reached), all_dense).statistic)
        if np.ptp(all_dense) > 0
        else float("nan"),
        "dense_per_demo_median": float(np.median(per_demo_dense)) if per_demo_dense else float("nan"),
        "demos": float(len(data.demos)),
    }


def check_held_out(run: str | os.PathLike[str], demos: str | os.PathLike[str]) -> None:
    """Refuse ``demos`` as held out for ``run`` when any shares a reset seed with its training demos.

    Unknown seeds (a file that does not record them) cannot be checked and pass.
    """
    from phirl.evaluate import SeedOverlapError

    trained = read_reset_seeds(run_config(run)["demos"])
    held = read_reset_seeds(demos)
    if trained is None or held is None:
        return
    shared = sorted(set(trained) & set(held))
    if shared:
        raise SeedOverlapError(
            f"{demos}: {len(shared)} held-out demos start in the scenes of training demos "
            f"(reset seeds {', '.join(map(str, shared[:5]))}{', ...' if len(shared) > 5 else ''}); "
            "generate held-out demos from other seeds"
        )


def progress_report(
    runs: Mapping[str, Sequence[str | os.PathLike[str]]],
    out: str | os.PathLike[str],
    demos: str | os.PathLike[str] | None = None,
) -> dict[str, Any]:
    """:func:`progress_correlation` for every run, grouped by label; writes ``out``.json and .md.

    Each run is judged on its own demos (``config.json``), or all on ``demos`` if given (held out:
    refused when they share scenes with a run's training demos, :func:`check_held_out`). Per label:
    each run's correlations, and the mean and std (ddof 1) of each over its runs.
    """
    cache: dict[str, tuple[DemoDataset, dict[str, np.ndarray]]] = {}
    labels: dict[str, Any] = {}
    for label, folders in runs.items():
        per_run = []
        for folder in folders:
            config = run_config(folder)
            if demos is not None:
                check_held_out(folder, demos)
            path = str(demos) if demos is not None else str(config["demos"])
            if path not in cache:
                data = read_dataset(path)
                cache[path] = (data, true_progress(data, config["task"]))
            data, truth = cache[path]
            per_run.append({**progress_correlation(folder, data, truth), "demos_file": path})
        entry: dict[str, Any] = {"runs": [str(f) for f in folders], "per_run": per_run}
        for key in ("pooled", "per_demo_median", "dense_pooled", "dense_per_demo_median"):
            values = [float(r[key]) for r in per_run]
            entry[f"{key}_mean"] = float(np.mean(values))
            entry[f"{key}_std"] = float(np.std(values, ddof=1)) if len(values) > 1 else 0.0
        labels[label] = entry
    result = {"labels": labels}
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.with_suffix(".json").write_text(json.dumps(result, indent=1))
    lines = [
        "Spearman of the learned reward g with the task's true progress (oracle) and with its dense reward,",
        "over all frames and within demos (median over demos); mean +- std (ddof 1) over runs.",
        "",
        "| run | runs | progress, all frames | progress, within demos | dense reward, all frames "
        "| dense reward, within demos |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    for label, e in labels.items():
        cells = [
            f"{e[f'{k}_mean']:.3f} +- {e[f'{k}_std']:.3f}"
            for k in ("pooled", "per_demo_median", "dense_pooled", "dense_per_demo_median")
        ]
        lines.append(f"| {label} | {len(e['runs'])} | " + " | ".join(cells) + " |")
    out.with_suffix(".md").write_text("\n".join(lines) + "\n")
    return result


def experiment_runs(folder: str | os.PathLike[str]) -> dict[str, list[str]]:
    """An experiment's finished runs (``phirl experiment run``) by ``dataset/variant``."""
    root = Path(folder)
    manifest = json.loads((root / "experiment.json").read_text())
    runs: dict[str, list[str]] = {}
    for entry in manifest["runs"]:
        run = root / entry["path"]
        if (run / "reward_net.pt").exists() and (run / "summary.json").exists():
            runs.setdefault(f"{entry['path'].split('/')[0]}/{entry['variant']}", []).append(str(run))
    return runs
