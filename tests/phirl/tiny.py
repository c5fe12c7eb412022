"""The CI-sized training config the loop's tests share (2 envs x 256 steps a round)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from phirl.algos.airl import AIRLConfig
from phirl.train import PPOConfig, TrainConfig

TINY: dict[str, Any] = dict(
    n_envs=2,
    total_steps=2048,
    eval_every=2,
    eval_episodes=3,
    eval_episodes_during=2,
    checkpoint_every=2,
    ppo=PPOConfig(n_steps=256, batch_size=128, n_epochs=2),
    airl=AIRLConfig(disc_batch_size=128),
)


def tiny_config(files: tuple[Path, Path], algo: str = "phirl", **kw: Any) -> TrainConfig:
    """A tiny run on ``files`` = (demos, labels); keyword arguments override any field."""
    demos, labels = files
    return TrainConfig(**{"algo": algo, "demos": str(demos), "labels": str(labels), **TINY, **kw})
