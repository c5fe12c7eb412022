"""Training throughput on robosuite Lift: AIRL and PHIRL env-steps/s over raw vec-env stepping.

    MUJOCO_GL=egl python bench/lift_throughput.py [--steps 4096] [--n-envs 2]

All three use the same subprocess vec env (``n_envs`` processes, one per core) in one run: raw
stepping with random actions, then AIRL and PHIRL training (PPO rollouts, relabelling, PPO
updates, discriminator and alignment steps) for the same number of steps. Reports steps/s and the
ratios (goal >= 0.85). Writes ``bench/out/lift_throughput.json``.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

OUT = Path(__file__).resolve().parent / "out"


def raw_steps_per_s(n_envs: int, steps: int, horizon: int) -> float:
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import SubprocVecEnv

    from phirl.tasks import make_env

    venv = make_vec_env(lambda: make_env("lift", horizon=horizon), n_envs=n_envs, vec_env_cls=SubprocVecEnv)
    venv.reset()
    rng = np.random.default_rng(0)
    t0 = time.perf_counter()
    for _ in range(steps // n_envs):
        venv.step(rng.uniform(-1, 1, size=(n_envs, 7)).astype(np.float32))
    dt = time.perf_counter() - t0
    venv.close()
    return steps / dt


def train_steps_per_s(algo: str, demos: str, labels: str, n_envs: int, steps: int) -> float:
    from phirl.train import PPOConfig, TrainConfig, Trainer

    cfg = TrainConfig(
        algo=algo,
        task="lift",
        demos=demos,
        labels=labels if algo == "phirl" else None,
        annotated_fraction=0.5,
        total_steps=steps,
        n_envs=n_envs,
        vec_env="subproc",
        ppo=PPOConfig(n_steps=steps // n_envs // 2, batch_size=256),
        eval_every=0,
        eval_episodes=1,
        checkpoint_every=0,
    )
    trainer = Trainer(cfg, OUT / f"lift_throughput_{algo}")
    summary = trainer.run()
    trainer.venv.close()
    return float(summary["steps_per_s"])


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=4096)
    ap.add_argument("--n-envs", type=int, default=2)
    ap.add_argument("--demos", type=int, default=10)
    args = ap.parse_args()
    from phirl.demos.generate import generate
    from phirl.demos.hdf5 import write_dataset
    from phirl.demos.replay import env_for_dataset, progress_oracle
    from phirl.labels.reference_json import write_labels
    from phirl.labels.simulated import SimulatedAnnotator

    OUT.mkdir(exist_ok=True)
    ds = generate("lift", "mh", args.demos, seed=0)
    demos = OUT / "lift_mh_small.hdf5"
    write_dataset(demos, ds)
    env = env_for_dataset(ds)
    rng = np.random.default_rng(0)
    ann = SimulatedAnnotator(noise=3.0, rounding=5.0)
    labels = OUT / "lift_mh_small_labels"
    write_labels(labels, [ann.annotate(d, progress_oracle(env, d), rng) for d in ds.demos])
    env.close()

    raw = raw_steps_per_s(args.n_envs, args.steps, 256)
    airl = train_steps_per_s("airl", str(demos), str(labels), args.n_envs, args.steps)
    phirl = train_steps_per_s("phirl", str(demos), str(labels), args.n_envs, args.steps)
    result = {
        "steps": args.steps,
        "n_envs": args.n_envs,
        "raw_steps_per_s": round(raw, 1),
        "airl_steps_per_s": airl,
        "phirl_steps_per_s": phirl,
        "airl_over_raw": round(airl / raw, 3),
        "phirl_over_raw": round(phirl / raw, 3),
    }
    (OUT / "lift_throughput.json").write_text(json.dumps(result, indent=2))
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
