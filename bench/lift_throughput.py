"""Training throughput on robosuite Lift (or PickPlaceCan) against the physics limit, in one run.

    MUJOCO_GL=egl python bench/lift_throughput.py [--task lift|can] [--steps 8192] [--n-envs 8]
        [--budget 1280000] [--robosuite] [--collectors workers,sb3,async] [--repeats 0]

Measured in one run, in this order, so the ratios compare like with like on a machine whose speed
drifts (and see ``--repeats`` below):

- **physics**: raw MuJoCo on one core, ``mj_step`` as many times as a control step has substeps
  (25), zero control, in one process; the **physics limit** is ``cores x`` that rate (the most
  env steps/s any control path could reach with every core stepping physics and nothing else);
- **raw env**: the training vec env (``n_envs`` envs in one process per core, the fast path) with
  random actions;
- **AIRL / PHIRL training** for ``--steps`` steps with the library's default settings (10 MH
  demos; PHIRL: half of them labelled), the trainer's own steps/s, once per rollout collector
  (``--collectors``; the first, "workers", is what the default "auto" picks here and gives the
  last line);
- **evaluation**: 20 episodes of the trained PHIRL policy as the trainer evaluates (on every core;
  with a worker collector, whole episodes in the env processes), once its evaluation envs exist;
- **memory**: the largest resident set of the training run, main process and env processes in all.

**Bracketed repeats** (``--repeats R``): then R more PHIRL training runs with the first collector,
each between two physics measurements taken just before and just after it; each run's ratio is
its steps/s over ``cores x`` the mean of its two, and the last line is their median. On a VM whose
speed moves by tens of percent within minutes (docs/BENCHMARKS.md) a single ratio against a
limit measured minutes earlier is mostly noise; the bracketed median is the figure to quote.

With ``--robosuite`` the raw env and training rows are repeated on robosuite's own step
(``fast=False``). Reports the wall time a ``--budget``-step PHIRL run with default settings needs
(training at the measured rate, plus the default in-training evaluations, 20 episodes every 10
rounds, and the final 100, at the measured evaluation rate). Writes
``bench/out/lift_throughput.json``; the last line printed is ``training / physics limit: X``.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import threading
import time
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

OUT = Path(__file__).resolve().parent / "out"
sys.path.insert(0, str(Path(__file__).resolve().parent))  # env_speed, a sibling script


def physics_steps_per_s(task: str, steps: int) -> tuple[float, int]:
    """Raw physics: ``substeps x mj_step`` per control step, zero control, one process
    (``bench/env_speed.py``'s measurement)."""
    from env_speed import raw_physics

    from phirl.tasks import make_env

    env = make_env(task, fast=False)
    try:
        return raw_physics(env, steps)
    finally:
        env.close()


def raw_steps_per_s(task: str, n_envs: int, steps: int, fast: bool) -> float:
    """The training vec env with random actions."""
    from stable_baselines3.common.env_util import make_vec_env

    from phirl.common.vec_env import GroupedSubprocVecEnv
    from phirl.tasks import make_env

    venv = make_vec_env(partial(make_env, task, fast=fast), n_envs=n_envs, vec_env_cls=GroupedSubprocVecEnv)
    venv.reset()
    rng = np.random.default_rng(0)
    venv.step(rng.uniform(-1, 1, size=(n_envs, 7)))  # first step: compiled code loads
    t0 = time.perf_counter()
    for _ in range(steps // n_envs):
        venv.step(rng.uniform(-1, 1, size=(n_envs, 7)))
    dt = time.perf_counter() - t0
    venv.close()
    return steps / dt


def _rss_mib(pid: int) -> float:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS"):
                return int(line.split()[1]) / 1024
    except OSError:
        pass
    return 0.0


def process_tree(root: int) -> list[int]:
    """``root`` and every process below it (``/proc``'s children lists)."""
    found, todo = [root], [root]
    while todo:
        pid = todo.pop()
        try:
            kids = [int(k) for k in Path(f"/proc/{pid}/task/{pid}/children").read_text().split()]
        except OSError:
            continue
        found += kids
        todo += kids
    return found


class PeakMemory:
    """The largest resident set of this process plus every process it started, sampled each 0.5 s."""

    def __init__(self) -> None:
        self.peak = 0.0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._sample, daemon=True)

    def _children(self) -> list[int]:
        return process_tree(os.getpid())[1:]

    def _sample(self) -> None:
        while not self._stop.is_set():
            total = _rss_mib(os.getpid()) + sum(_rss_mib(p) for p in self._children())
            self.peak = max(self.peak, total)
            self._stop.wait(0.5)

    def __enter__(self) -> PeakMemory:
        self._thread.start()
        return self

    def __exit__(self, *exc: Any) -> None:
        self._stop.set()
        self._thread.join()


def train_run(
    algo: str,
    task: str,
    demos: str,
    labels: str,
    n_envs: int,
    steps: int,
    fast: bool,
    eval_episodes: int = 0,
    collector: str = "sb3",
    env_kwargs: dict[str, Any] | None = None,
) -> dict[str, float]:
    """Steps/s of a training run (and, with ``eval_episodes``, one pooled evaluation's episodes/s).

    ``env_kwargs``: more env constructor arguments (``{"compiled": False}``: bench/training_ab.py).
    """
    from phirl.train import TrainConfig, Trainer

    cfg = TrainConfig(
        algo=algo,
        task=task,
        demos=demos,
        labels=labels if algo == "phirl" else None,
        annotated_fraction=0.5,
        total_steps=steps,
        n_envs=n_envs,
        vec_env="subproc",
        env_kwargs={"fast": fast, **(env_kwargs or {})},
        eval_every=0,
        eval_episodes=1,
        checkpoint_every=0,
        collector=collector,
    )
    trainer = Trainer(cfg, OUT / f"throughput_{task}_{algo}_{'fast' if fast else 'robosuite'}_{collector}")
    out: dict[str, float] = {}
    with PeakMemory() as memory:
        summary = trainer.run()
        out["steps_per_s"] = float(summary["steps_per_s"])
        out["peak_rss_mib"] = round(memory.peak, 1)
    if eval_episodes:
        trainer.evaluate(2)  # builds the evaluation envs, once a run: not part of the rate
        t0 = time.perf_counter()
        trainer.evaluate(eval_episodes)
        out["eval_episodes_per_s"] = eval_episodes / (time.perf_counter() - t0)
    trainer.close()
    return out


def make_data(task: str, num: int) -> tuple[Path, Path]:
    """``num`` MH demos of ``task`` and a simulated annotator's labels for them (kept in bench/out)."""
    from phirl.demos.generate import generate
    from phirl.demos.hdf5 import write_dataset
    from phirl.demos.replay import env_for_dataset, progress_oracle
    from phirl.labels.reference_json import write_labels
    from phirl.labels.simulated import SimulatedAnnotator

    demos, labels = OUT / f"{task}_mh_small.hdf5", OUT / f"{task}_mh_small_labels"
    if demos.exists() and labels.exists():
        return demos, labels
    ds = generate(task, "mh", num, seed=0)
    write_dataset(demos, ds)
    env = env_for_dataset(ds)
    rng = np.random.default_rng(0)
    ann = SimulatedAnnotator(noise=3.0, rounding=5.0)
    write_labels(labels, [ann.annotate(d, progress_oracle(env, d), rng) for d in ds.demos])
    env.close()
    return demos, labels


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--task", default="lift", choices=["lift", "can"])
    ap.add_argument("--steps", type=int, default=8192)
    ap.add_argument("--n-envs", type=int, default=8)
    ap.add_argument("--demos", type=int, default=10)
    ap.add_argument("--budget", type=int, default=1_280_000)
    ap.add_argument("--eval-episodes", type=int, default=20)
    ap.add_argument("--robosuite", action="store_true", help="also measure robosuite's own step")
    ap.add_argument(
        "--collectors",
        default="workers,sb3,async",
        help="rollout collectors to train with (the first gives the last line: the default's)",
    )
    ap.add_argument(
        "--repeats",
        type=int,
        default=0,
        help="PHIRL runs with the first collector, each between two physics measurements (last line: median)",
    )
    args = ap.parse_args()
    from phirl.common.vec_env import available_cores
    from phirl.train import PPOConfig, TrainConfig

    OUT.mkdir(exist_ok=True)
    demos, labels = make_data(args.task, args.demos)
    cores = available_cores()
    physics, substeps = physics_steps_per_s(args.task, max(500, args.steps // 8))
    limit = cores * physics
    result: dict[str, Any] = {
        "task": args.task,
        "steps": args.steps,
        "n_envs": args.n_envs,
        "cores": cores,
        "physics_steps_per_s_one_core": round(physics, 1),
        "substeps": substeps,
        "physics_limit_steps_per_s": round(limit, 1),
        "paths": {},
    }
    print(
        f"physics: {substeps} x mj_step, one core: {physics:.1f} steps/s; limit ({cores} cores) {limit:.1f}",
        flush=True,
    )
    defaults = TrainConfig()
    rounds = args.budget / (args.n_envs * PPOConfig().n_steps)
    collectors = args.collectors.split(",")
    eval_episodes = rounds / defaults.eval_every * defaults.eval_episodes_during + defaults.eval_episodes
    for fast in [False, True] if args.robosuite else [True]:
        name = "fast" if fast else "robosuite"
        raw = raw_steps_per_s(args.task, args.n_envs, args.steps, fast)
        row: dict[str, Any] = {
            "raw_env_steps_per_s": round(raw, 1),
            "raw_env_over_limit": round(raw / limit, 3),
        }
        for collector in collectors if fast else ["sb3"]:
            airl = train_run(
                "airl", args.task, str(demos), str(labels), args.n_envs, args.steps, fast, 0, collector
            )
            phirl = train_run(
                "phirl",
                args.task,
                str(demos),
                str(labels),
                args.n_envs,
                args.steps,
                fast,
                args.eval_episodes,
                collector,
            )
            budget_s = args.budget / phirl["steps_per_s"] + eval_episodes / phirl["eval_episodes_per_s"]
            row[collector] = {
                "airl_steps_per_s": airl["steps_per_s"],
                "phirl_steps_per_s": phirl["steps_per_s"],
                "airl_over_limit": round(airl["steps_per_s"] / limit, 3),
                "phirl_over_limit": round(phirl["steps_per_s"] / limit, 3),
                "eval_episodes_per_s": round(phirl["eval_episodes_per_s"], 3),
                "peak_rss_mib": max(airl["peak_rss_mib"], phirl["peak_rss_mib"]),
                "phirl_budget_minutes": round(budget_s / 60, 1),
            }
            print(
                json.dumps(
                    {name: {"raw_env_steps_per_s": row["raw_env_steps_per_s"], collector: row[collector]}}
                ),
                flush=True,
            )
        result["paths"][name] = row
    (OUT / "lift_throughput.json").write_text(json.dumps(result, indent=2))
    fast_row = result["paths"]["fast"]
    for collector in collectors:
        r = fast_row[collector]
        print(
            f"{args.task}, collector {collector}: PHIRL {r['phirl_steps_per_s']} steps/s "
            f"({r['phirl_over_limit']:.3f} of the limit), AIRL {r['airl_steps_per_s']} "
            f"({r['airl_over_limit']:.3f}); peak memory "
            f"{r['peak_rss_mib']:.0f} MiB; a {args.budget:,}-step PHIRL run with the default evaluations: "
            f"{r['phirl_budget_minutes']} min"
        )
    raw_env = fast_row["raw_env_steps_per_s"]
    print(f"raw env {raw_env} steps/s, physics limit {limit:.1f} ({cores} x {physics:.1f})")
    ratio = fast_row[collectors[0]]["phirl_over_limit"]
    if args.repeats > 0:
        bracketed = []
        for _ in range(args.repeats):
            before, _ = physics_steps_per_s(args.task, max(500, args.steps // 8))
            run = train_run(
                "phirl", args.task, str(demos), str(labels), args.n_envs, args.steps, True, 0, collectors[0]
            )
            after, _ = physics_steps_per_s(args.task, max(500, args.steps // 8))
            run_limit = cores * (before + after) / 2
            bracketed.append(
                {
                    "physics_before": round(before, 1),
                    "physics_after": round(after, 1),
                    "phirl_steps_per_s": run["steps_per_s"],
                    "phirl_over_limit": round(run["steps_per_s"] / run_limit, 3),
                }
            )
            print(json.dumps({"bracketed": bracketed[-1]}), flush=True)
        ratio = statistics.median(b["phirl_over_limit"] for b in bracketed)
        result["bracketed"] = {"collector": collectors[0], "runs": bracketed, "median_over_limit": ratio}
        (OUT / "lift_throughput.json").write_text(json.dumps(result, indent=2))
        print(
            f"bracketed PHIRL runs ({collectors[0]}): "
            + ", ".join(f"{b['phirl_over_limit']:.3f}" for b in bracketed)
            + f"; median {ratio:.3f}"
        )
    print(f"training / physics limit: {ratio:.3f}")


if __name__ == "__main__":
    main()
