"""AIRL learns the fast lift task: PPO on the learned reward grasps and lifts (issue 2's point).

Demos come from PPO experts trained on the env's shaped reward (``phirl.demos.rl_expert``): one
training run's policy at 130k, 170k and 250k steps ("worse", "okay", "better"), an MH-style mix
like the study's data (``bench/fastlift_grid_data.py``); the learner then sees only those demos and
AIRL's reward. Seed 0, the library's defaults (the discriminator's logit ``f`` alone, PPO on ``f``:
docs/BENCHMARKS.md, "Protocol decisions"), 300k env steps; the primary metric, the final policy's
success on evaluation seeds no demo started in, is what is asserted. With these defaults AIRL
learns later than with the old policy term but keeps what it learns: on the study's MH data, 5 of
5 seeds end at 41-100% success; on 50 demos of one expert 2 of 4 seeds learn by 300k
(``bench/airl_fastlift_rl_expert.py``).
"""

import json
from pathlib import Path

import numpy as np
import pytest

from phirl.demos.generate import build_masks
from phirl.demos.hdf5 import write_dataset
from phirl.demos.rl_expert import RLExpertConfig, record_policy_demos, train_rl_expert
from phirl.evaluate import FINAL_FIRST_SEED, evaluate, seed_range
from phirl.tasks.fastlift import FastLiftEnv
from phirl.train import TrainConfig, Trainer

pytestmark = pytest.mark.slow

SEEDS = seed_range(FINAL_FIRST_SEED, 50)


def test_ppo_on_the_airl_reward_learns_to_lift(tmp_path: Path) -> None:
    experts = train_rl_expert(RLExpertConfig(seed=0), snapshots=(130_000, 170_000, 250_000))
    demos, ops, part = [], [], None
    for k, (steps, skill) in enumerate(((250_000, "better"), (170_000, "okay"), (130_000, "worse"))):
        part = record_policy_demos(experts[steps], 20 if k < 2 else 16, seed=1000 + len(demos))
        for d in part.demos:
            d.name, d.operator = f"demo_{len(demos)}", f"{skill}_ppo_expert"
            demos.append(d)
        ops.append((f"{skill}_ppo_expert", skill))
    assert part is not None
    part.demos, part.masks = demos, build_masks(demos, ops, 0)
    lifted = [d.states[:, 6].max() > 0.04 for d in demos]
    assert all(lifted[:20]) and 0 < np.mean(lifted) < 1, "better lifts every time, the mix not always"
    write_dataset(tmp_path / "demos.hdf5", part)

    rng = np.random.default_rng(0)
    random_policy = evaluate(FastLiftEnv(), lambda _o: rng.uniform(-1, 1, size=4), SEEDS)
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
    lines = [json.loads(x) for x in (tmp_path / "run" / "metrics.jsonl").read_text().splitlines()]
    assert len(lines) == summary["rounds"]
    assert summary["eval_success"] >= 0.3, summary["eval_success"]
    assert summary["eval_return"] > random_policy.mean_return + 20
