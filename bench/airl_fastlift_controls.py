"""Why AIRL does not learn the fast lift task: the controls behind docs/BENCHMARKS.md's "Known problem".

    python bench/airl_fastlift_controls.py [--seeds 2] [--steps 300000] [--workers 2]

Every condition starts PPO from the same behaviour-cloned policy (50 epochs on 50 "better" demos)
and trains for ``--steps`` env steps; evaluation every 10 rounds on 10 selection seeds (from
1,000,000,000), final on 50 from 2,000,000,000.

- ``airl_bc``: AIRL (library defaults) on the usual demos (they end 5 steps after success; the env
  only truncates).
- ``airl_nopi_bc``: the same with the discriminator's logit ``f`` alone (``disc_policy_term=False``).
- ``airl_bc_term``: AIRL with demos and training env that end episodes on success.
- ``const_bc_term``: the control for the row above: PPO on a constant reward of -1 per step in
  the same terminating env. If it succeeds as well as AIRL, AIRL's success there comes from the
  termination (a negative reward makes ending the episode pay), not from the learned reward.
- ``shaped_reward``: the plumbing check, not started from BC: PPO on the env's shaped reward
  recomputed from the recorded transitions and fed through the same relabelling path.

Writes ``bench/out/airl_fastlift_controls_<conditions>.json`` and prints one row per condition.
"""

from __future__ import annotations

import argparse
import json
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

OUT = Path(__file__).resolve().parent / "out"
CONDITIONS = ("airl_bc", "airl_nopi_bc", "airl_bc_term", "const_bc_term", "shaped_reward")


class ConstantReward:
    """A reward learner that pays ``value`` per step and learns nothing (the control)."""

    def __init__(self, reward_net: Any, value: float) -> None:
        self.reward_net = reward_net
        self.value = value

    def policy_reward(self, batch: Any, log_pi: np.ndarray) -> np.ndarray:
        return np.full(len(batch), self.value)

    def update(self, generated: Any, log_pi_fn: Any) -> dict[str, float]:
        return {}

    def state_dict(self) -> dict[str, Any]:
        return {}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        pass


class ShapedReward(ConstantReward):
    """FastLift's shaped reward, recomputed from each transition's next observation."""

    def policy_reward(self, batch: Any, log_pi: np.ndarray) -> np.ndarray:
        from phirl.tasks.fastlift import CUBE_APERTURE, SUCCESS_HEIGHT

        nxt = batch.next_obs
        dist = np.linalg.norm(nxt[:, 8:11], axis=1)
        held = (np.abs(nxt[:, 3] - 0.04 * CUBE_APERTURE) < 1e-4) & (dist < 0.04)
        shaped = (1.0 - np.tanh(10.0 * dist) + 0.25 * held) / 2.25
        return np.where(nxt[:, 7] > SUCCESS_HEIGHT, 1.0, shaped)


def run(condition: str, seed: int, steps: int, demos: str) -> dict[str, Any]:
    from phirl.algos.airl import AIRLConfig
    from phirl.train import TrainConfig, Trainer

    cfg = TrainConfig(
        algo="airl",
        task="fastlift",
        demos=demos,
        total_steps=steps,
        seed=seed,
        bc_epochs=0 if condition == "shaped_reward" else 50,
        airl=AIRLConfig(disc_policy_term=condition != "airl_nopi_bc"),
        eval_every=10,
        eval_episodes=50,
        eval_episodes_during=10,
        checkpoint_every=0,
    )
    out = OUT / f"controls_{condition}_s{seed}"
    trainer = Trainer(cfg, out)
    if condition.startswith("const"):
        trainer.learner = ConstantReward(trainer.reward_net, -1.0)
    elif condition == "shaped_reward":
        trainer.learner = ShapedReward(trainer.reward_net, 0.0)
    summary = trainer.run()
    lines = [json.loads(x) for x in (out / "metrics.jsonl").read_text().splitlines()]
    curve = [(ln["steps"], ln["eval_success"]) for ln in lines if "eval_success" in ln]
    first = next((s for s, ok in curve if s > 0 and ok >= 0.5), None)
    return {
        "condition": condition,
        "seed": seed,
        "bc_success": curve[0][1],
        "final_success": summary["eval_success"],
        "first_step_at_50pct": first,
        "curve": curve,
        "train_time_s": summary["train_time_s"],
    }


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=2)
    ap.add_argument("--steps", type=int, default=300_000)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--conditions", nargs="+", choices=CONDITIONS, default=list(CONDITIONS))
    args = ap.parse_args()
    from phirl.demos.generate import generate_fastlift
    from phirl.demos.hdf5 import write_dataset

    OUT.mkdir(exist_ok=True)
    files = {}
    for term in (False, True):
        path = OUT / f"fastlift_better50{'_term' if term else ''}.hdf5"
        write_dataset(path, generate_fastlift("better", 50, seed=0, terminate_on_success=term))
        files[term] = str(path)
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        futures = [
            pool.submit(run, c, s, args.steps, files[c.endswith("term")])
            for c in args.conditions
            for s in range(args.seeds)
        ]
        results = [f.result() for f in futures]
    (OUT / f"airl_fastlift_controls_{'_'.join(args.conditions)}.json").write_text(
        json.dumps(results, indent=2)
    )
    print(f"{'condition':<16} {'seed':>4} {'BC only':>8} {'final':>6} {'first >= 50%':>13} {'time s':>7}")
    for r in results:
        first = r["first_step_at_50pct"]
        print(
            f"{r['condition']:<16} {r['seed']:>4} {r['bc_success']:>8.2f} {r['final_success']:>6.2f} "
            f"{first if first is not None else '-':>13} {r['train_time_s']:>7.1f}"
        )


if __name__ == "__main__":
    main()
