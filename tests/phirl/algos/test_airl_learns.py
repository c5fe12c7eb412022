"""AIRL learns the fast lift task: PPO on the learned reward grasps and lifts (issue 2's point).

Demos come from a PPO expert trained on the env's shaped reward (``phirl.demos.rl_expert``); the
learner then sees only those demos and AIRL's reward. Seed 0, the library's defaults, 250k env
steps: about two minutes on two cores. ``bench/airl_fastlift_rl_expert.py`` runs the same over
more seeds (docs/BENCHMARKS.md): every seed reaches >= 50% in training, and adversarial training
can lose it again afterwards, which is why the kept best policy is what this test evaluates too.
"""

import json
from pathlib import Path

import numpy as np
import pytest
from stable_baselines3 import PPO

from phirl.demos.hdf5 import write_dataset
from phirl.demos.rl_expert import RLExpertConfig, record_policy_demos, train_rl_expert
from phirl.evaluate import evaluate
from phirl.tasks.fastlift import FastLiftEnv
from phirl.train import TrainConfig, Trainer

pytestmark = pytest.mark.slow

SEEDS = range(1, 51)


def test_ppo_on_the_airl_reward_learns_to_lift(tmp_path: Path) -> None:
    expert = train_rl_expert(RLExpertConfig(seed=0))
    demos = record_policy_demos(expert, 50, seed=1000)
    assert all(d.states[:, 6].max() > 0.04 for d in demos.demos), "the expert must lift in every demo"
    write_dataset(tmp_path / "demos.hdf5", demos)

    rng = np.random.default_rng(0)
    random_policy = evaluate(FastLiftEnv(), lambda _o: rng.uniform(-1, 1, size=4), SEEDS)
    assert random_policy.success_rate == 0.0

    cfg = TrainConfig(
        algo="airl",
        demos=str(tmp_path / "demos.hdf5"),
        total_steps=250_000,
        seed=0,
        eval_every=10,
        eval_episodes_during=10,
        eval_episodes=50,
        checkpoint_every=0,
    )
    summary = Trainer(cfg, tmp_path / "run").run()

    lines = [json.loads(x) for x in (tmp_path / "run" / "metrics.jsonl").read_text().splitlines()]
    during = [ln["eval_success"] for ln in lines if "eval_success" in ln]
    assert max(during) >= 0.5, during
    assert summary["best_eval"]["eval_success"] == max(during)

    best = PPO.load(tmp_path / "run" / "policy_best.zip", device="cpu")
    kept = evaluate(FastLiftEnv(), lambda o: best.predict(o, deterministic=True)[0], SEEDS)
    assert kept.success_rate >= 0.3, kept.summary()
    assert kept.mean_return > random_policy.mean_return + 20
