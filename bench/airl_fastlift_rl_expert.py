"""AIRL on the fast lift task from an RL expert's demos: does PPO on the learned reward grasp?

    python bench/airl_fastlift_rl_expert.py [--seeds 4] [--steps 300000] [--workers 2]

Trains one PPO expert on FastLift's shaped reward (``phirl.demos.rl_expert``), records 50
full-horizon demos with its sampled actions, then runs AIRL (library defaults plus the options
named per condition) for every seed. Reports, per run: the best in-training success (10 episodes,
every 10 rounds), the env steps of the first in-training evaluation at >= 50%, the final
policy's success and the kept best policy's success (both over 50 env seeds from 2,000,000,000; the
demos reset at 1000..), and a random
policy's success for scale.

- ``norm``: ``normalize_reward=True`` (the policy's reward scaled by running statistics).
- ``raw``: the learned ``f`` as is.
- ``policyterm``: the discriminator's logit ``f - log pi`` (the default before 2026-12-17), PPO on ``f``.

Writes ``bench/out/airl_fastlift_rl_expert.json``.
"""

from __future__ import annotations

import argparse
import json
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

from phirl.algos.airl import AIRLConfig

OUT = Path(__file__).resolve().parent / "out"
CONDITIONS = {
    "norm": {"normalize_reward": True},
    "raw": {"normalize_reward": False},
    "policyterm": {"airl": AIRLConfig(disc_policy_term=True)},
}


def run(condition: str, seed: int, steps: int, demos: str) -> dict[str, Any]:
    from stable_baselines3 import PPO

    from phirl.evaluate import FINAL_FIRST_SEED, evaluate, seed_range
    from phirl.tasks.fastlift import FastLiftEnv
    from phirl.train import TrainConfig, Trainer

    cfg = TrainConfig(
        algo="airl",
        task="fastlift",
        demos=demos,
        total_steps=steps,
        seed=seed,
        eval_every=10,
        eval_episodes=50,
        eval_episodes_during=10,
        checkpoint_every=0,
        **CONDITIONS[condition],
    )
    out = OUT / f"rl_expert_{condition}_s{seed}"
    summary = Trainer(cfg, out).run()
    best = PPO.load(out / "policy_best.zip", device="cpu")
    best_eval = evaluate(  # the final policy's seeds (the defaults), so the two compare on one set of scenes
        FastLiftEnv(), lambda o: best.predict(o, deterministic=True)[0], seed_range(FINAL_FIRST_SEED, 50)
    )
    lines = [json.loads(x) for x in (out / "metrics.jsonl").read_text().splitlines()]
    curve = [(ln["steps"], ln["eval_success"]) for ln in lines if "eval_success" in ln]
    first = next((s for s, ok in curve if ok >= 0.5), None)
    return {
        "condition": condition,
        "seed": seed,
        "final_success": summary["eval_success"],
        "final_return": summary["eval_return"],
        "best_during": summary["best_eval"],
        "best_policy_success": best_eval.success_rate,
        "first_step_at_50pct": first,
        "curve": curve,
        "train_time_s": summary["train_time_s"],
    }


def random_success(episodes: int = 50) -> float:
    from phirl.evaluate import FINAL_FIRST_SEED, evaluate, seed_range
    from phirl.tasks.fastlift import FastLiftEnv

    env = FastLiftEnv()
    rng = np.random.default_rng(0)
    return evaluate(
        env, lambda _o: rng.uniform(-1, 1, size=4), seed_range(FINAL_FIRST_SEED, episodes)
    ).success_rate


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=4)
    ap.add_argument("--steps", type=int, default=300_000)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--expert-steps", type=int, default=250_000)
    ap.add_argument("--conditions", nargs="+", choices=list(CONDITIONS), default=list(CONDITIONS))
    args = ap.parse_args()
    from phirl.demos.hdf5 import write_dataset
    from phirl.demos.rl_expert import RLExpertConfig, record_policy_demos, train_rl_expert
    from phirl.evaluate import FINAL_FIRST_SEED, evaluate, seed_range
    from phirl.tasks.fastlift import FastLiftEnv

    OUT.mkdir(exist_ok=True)
    expert = train_rl_expert(RLExpertConfig(steps=args.expert_steps))
    expert_eval = evaluate(
        FastLiftEnv(), lambda o: expert.predict(o, deterministic=True)[0], seed_range(FINAL_FIRST_SEED, 50)
    )
    demos = OUT / "fastlift_rl_expert50.hdf5"
    dataset = record_policy_demos(expert, 50, seed=1000)
    write_dataset(demos, dataset)
    demo_success = float(np.mean([d.states[:, 6].max() > 0.04 for d in dataset.demos]))
    print(f"expert: deterministic success {expert_eval.success_rate:.2f}, demos succeeded {demo_success:.2f}")
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        futures = [
            pool.submit(run, c, s, args.steps, str(demos)) for c in args.conditions for s in range(args.seeds)
        ]
        results = [f.result() for f in futures]
    report = {
        "expert_success": expert_eval.success_rate,
        "demo_success": demo_success,
        "random_success": random_success(),
        "runs": results,
    }
    (OUT / "airl_fastlift_rl_expert.json").write_text(json.dumps(report, indent=2))
    print(f"random policy success {report['random_success']:.2f}")
    print(
        f"{'condition':<10} {'seed':>4} {'best during':>12} {'first 50%':>10} {'final':>6} {'kept best':>9}"
    )
    for r in results:
        first = r["first_step_at_50pct"]
        best = r["best_during"]
        print(
            f"{r['condition']:<10} {r['seed']:>4} "
            f"{best['eval_success'] if best else 0:>12.2f} {first if first is not None else '-':>10} "
            f"{r['final_success']:>6.2f} {r['best_policy_success']:>9.2f}"
        )


if __name__ == "__main__":
    main()
