"""Shared setting of the Pendulum AIRL comparison: the PPO expert and its demos.

rl-zoo's PPO hyperparameters for Pendulum-v1; 50 expert episodes saved in robomimic layout (env type
2, one observation key ``obs``) so phirl reads them like any other demo file.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

PPO_KWARGS = dict(
    n_steps=1024,
    gae_lambda=0.95,
    gamma=0.9,
    n_epochs=10,
    ent_coef=0.0,
    learning_rate=1e-3,
    clip_range=0.2,
    use_sde=True,
    sde_sample_freq=4,
)


def train_expert(out: Path, steps: int = 200_000, seed: int = 0) -> Path:
    """Train (or reuse) the PPO expert; returns the policy path."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env

    path = out / "pendulum_expert.zip"
    if path.exists():
        return path
    venv = make_vec_env("Pendulum-v1", n_envs=4, seed=seed)
    model = PPO("MlpPolicy", venv, seed=seed, device="cpu", verbose=0, **PPO_KWARGS)
    model.learn(steps)
    model.save(path)
    return path


def write_demos(policy_path: Path, out: Path, episodes: int = 50, seed: int = 1000) -> tuple[Path, float]:
    """Roll the expert out deterministically; write the HDF5 file; returns (path, mean return)."""
    import gymnasium as gym
    from stable_baselines3 import PPO

    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from phirl.demos.hdf5 import ENV_TYPE_GYM, Demo, DemoDataset, write_dataset

    model = PPO.load(policy_path, device="cpu")
    env = gym.make("Pendulum-v1")
    demos, returns = [], []
    for i in range(episodes):
        obs, _ = env.reset(seed=seed + i)
        o, a, r, n = [], [], [], []
        done = False
        while not done:
            act = model.predict(obs, deterministic=True)[0]
            nxt, rew, term, trunc, _ = env.step(act)
            o.append(obs)
            a.append(act)
            r.append(rew)
            n.append(nxt)
            obs, done = nxt, term or trunc
        returns.append(sum(r))
        demos.append(
            Demo.from_episode(f"demo_{i}", o, a, r, {"obs": np.asarray([*o, n[-1]])}, reset_seed=seed + i)
        )
    path = out / "pendulum_expert.hdf5"
    write_dataset(
        path, DemoDataset({"env_name": "Pendulum-v1", "type": ENV_TYPE_GYM, "env_kwargs": {}}, demos)
    )
    return path, float(np.mean(returns))
