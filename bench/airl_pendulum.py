"""phirl's AIRL against imitation's AIRL (the reference) on Pendulum-v1, side by side.

Same expert demos (50 episodes of an rl-zoo-tuned PPO expert), state-only reward, 4 envs, the same
PPO settings, 300k steps, seeds 0..2; evaluation: deterministic policy, env seeds 1..50.

    python bench/airl_pendulum.py --imitation-python /path/to/venv/bin/python [--steps 300000]

The imitation venv needs ``imitation==1.0.1 stable-baselines3==2.2.1 torch``; without it only
phirl's side runs. Prints a table and writes ``bench/out/airl_pendulum.json``.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from pendulum_common import PPO_KWARGS, train_expert, write_demos

OUT = Path(__file__).resolve().parent / "out"


def run_phirl(
    demos: str, seed: int, steps: int, hidden: tuple[int, ...], disc_batch: int, entropy: bool
) -> dict:
    import torch

    from phirl.algos.airl import AIRLConfig
    from phirl.evaluate import evaluate
    from phirl.tasks import make_env
    from phirl.train import PPOConfig, TrainConfig, Trainer

    torch.set_num_threads(1)
    ppo = {k: v for k, v in PPO_KWARGS.items() if k not in ("gamma",)}
    cfg = TrainConfig(
        algo="airl",
        task="Pendulum-v1",
        demos=demos,
        total_steps=steps,
        seed=seed,
        n_envs=4,
        gamma=PPO_KWARGS["gamma"],
        ppo=PPOConfig(batch_size=64, log_std_init=0.0, **ppo),
        airl=AIRLConfig(
            disc_lr=1e-3,
            disc_updates_per_round=4,
            disc_batch_size=disc_batch,
            hidden=hidden,
            entropy_in_reward=entropy,
        ),
        eval_every=0,
        eval_episodes=1,
        checkpoint_every=0,
    )
    trainer = Trainer(cfg, OUT / f"phirl_airl_pendulum_s{seed}")
    t0 = time.perf_counter()
    trainer.run()
    wall = time.perf_counter() - t0
    res = evaluate(make_env("Pendulum-v1"), trainer.policy_fn(), range(1, 51))
    return {
        "impl": "phirl",
        "seed": seed,
        "eval_return": res.mean_return,
        "eval_return_std": res.std_return,
        "wall_s": wall,
        "steps_per_s": steps / wall,
    }


def run_imitation(python: str, npz: str, seed: int, steps: int) -> dict:
    ppo = dict(PPO_KWARGS, batch_size=64)
    gamma = ppo["gamma"]
    out = subprocess.run(
        [
            python,
            str(Path(__file__).with_name("imitation_airl_pendulum.py")),
            npz,
            str(seed),
            str(steps),
            str(gamma),
            json.dumps(ppo),
        ],
        capture_output=True,
        text=True,
        check=True,
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--imitation-python", default=None)
    ap.add_argument("--steps", type=int, default=300_000)
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--hidden", type=int, nargs="+", default=[64, 64], help="phirl's g and h widths")
    ap.add_argument("--disc-batch", type=int, default=2048, help="phirl's discriminator batch (both halves)")
    ap.add_argument("--entropy-in-reward", action="store_true", help="train PPO on f - log pi instead of f")
    args = ap.parse_args()
    OUT.mkdir(exist_ok=True)
    expert = train_expert(OUT)
    demos, expert_return = write_demos(expert, OUT)
    from phirl.demos.hdf5 import read_dataset

    ds = read_dataset(demos)
    npz = OUT / "pendulum_expert.npz"
    arrays = {"n": len(ds.demos)}
    for i, d in enumerate(ds.demos):
        arrays.update({f"obs_{i}": d.obs["obs"], f"acts_{i}": d.actions, f"next_{i}": d.next_obs["obs"]})
    np.savez(npz, **arrays)
    jobs = []
    with ProcessPoolExecutor(max_workers=2) as pool:
        for seed in range(args.seeds):
            jobs.append(
                pool.submit(
                    run_phirl,
                    str(demos),
                    seed,
                    args.steps,
                    tuple(args.hidden),
                    args.disc_batch,
                    args.entropy_in_reward,
                )
            )
            if args.imitation_python:
                jobs.append(pool.submit(run_imitation, args.imitation_python, str(npz), seed, args.steps))
        results = [j.result() for j in jobs]
    print(f"expert return {expert_return:.1f}")
    print(f"{'impl':10s} {'seed':>4s} {'return':>9s} {'std':>7s} {'steps/s':>8s}")
    for r in results:
        print(
            f"{r['impl']:10s} {r['seed']:4d} {r['eval_return']:9.1f} {r['eval_return_std']:7.1f} "
            f"{r['steps_per_s']:8.0f}"
        )
    (OUT / "airl_pendulum.json").write_text(
        json.dumps({"expert_return": expert_return, "runs": results}, indent=2)
    )


if __name__ == "__main__":
    main()
