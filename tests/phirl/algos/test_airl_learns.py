"""AIRL learns the fast lift task's reward from an RL expert's demos (issue 2's point, re-stated).

Demos come from a PPO expert trained on the env's shaped reward (``phirl.demos.rl_expert``); the
learner sees only those demos and AIRL's reward. Seed 0, the library's defaults (the
discriminator's logit ``f`` alone, PPO on ``f``: docs/BENCHMARKS.md, "Protocol decisions"), 300k
env steps. Asserted, on evaluation seeds and held-out demos no training demo started in: the
final policy gets far more return than a random one (it reaches the cube), and the learned ``g``
rises with the task's true progress on held-out demos.

Whether the policy also lifts within 300k steps is not seed-robust with these defaults, so it is
measured over seeds in ``bench/airl_fastlift_rl_expert.py`` and ``bench/specs/decisions``, not
asserted here: on these demos 2 of 4 seeds end at 100% success and 2 at 0% (final return 40-91,
held-out Spearman 0.32-0.60); on the study's MH demos 5 of 5 end at 41-100% (docs/BENCHMARKS.md).
"""

from pathlib import Path

import numpy as np
import pytest

from phirl.demos.hdf5 import write_dataset
from phirl.demos.rl_expert import RLExpertConfig, record_policy_demos, train_rl_expert
from phirl.evaluate import FINAL_FIRST_SEED, evaluate, seed_range
from phirl.reward_quality import progress_correlation
from phirl.tasks.fastlift import FastLiftEnv
from phirl.train import TrainConfig, Trainer

pytestmark = pytest.mark.slow


def test_airl_learns_a_reward_that_tracks_progress_and_a_policy_that_reaches(tmp_path: Path) -> None:
    expert = train_rl_expert(RLExpertConfig(seed=0))
    demos = record_policy_demos(expert, 50, seed=1000)
    assert all(d.states[:, 6].max() > 0.04 for d in demos.demos), "the expert must lift in every demo"
    write_dataset(tmp_path / "demos.hdf5", demos)
    held = record_policy_demos(expert, 10, seed=5000)  # other scenes
    for i, d in enumerate(held.demos):
        d.name = f"heldout_{i}"

    rng = np.random.default_rng(0)
    seeds = seed_range(FINAL_FIRST_SEED, 50)
    random_policy = evaluate(FastLiftEnv(), lambda _o: rng.uniform(-1, 1, size=4), seeds)
    assert random_policy.success_rate == 0.0

    cfg = TrainConfig(
        algo="airl",
        demos=str(tmp_path / "demos.hdf5"),
        total_steps=300_000,
        seed=0,
        eval_every=10,
        eval_episodes_during=10,
        eval_episodes=50,
        checkpoint_every=0,
    )
    summary = Trainer(cfg, tmp_path / "run").run()
    assert summary["eval_seeds"] == {"first": FINAL_FIRST_SEED, "count": 50}
    assert summary["eval_return"] > random_policy.mean_return + 20, (summary["eval_return"], random_policy)
    quality = progress_correlation(tmp_path / "run", held)
    assert quality["pooled"] >= 0.25, quality
