"""Behaviour cloning warm start: it fits the demos' actions and rejects bad input."""

import numpy as np
import pytest
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.env_util import make_vec_env

from phirl.algos.bc import behaviour_clone
from phirl.common.types import Transitions


def linear_expert(n: int, seed: int = 0) -> Transitions:
    """Pendulum-shaped data whose expert action is a fixed linear function of the state (in bounds)."""
    rng = np.random.default_rng(seed)
    obs = rng.uniform(-1, 1, size=(n, 3)).astype(np.float32)
    acts = np.clip(obs @ np.array([[1.5], [-0.5], [0.8]], dtype=np.float32), -2.0, 2.0)
    return Transitions(obs, acts, obs, np.zeros(n, dtype=np.float32))


def policy() -> PPO:
    return PPO("MlpPolicy", make_vec_env("Pendulum-v1", n_envs=1, seed=0), seed=0, device="cpu")


def test_cloning_fits_the_demo_actions() -> None:
    demos = linear_expert(2000)
    model = policy()
    obs = torch.as_tensor(demos.obs)
    with torch.no_grad():
        before = np.mean((model.policy.get_distribution(obs).distribution.mean.numpy() - demos.acts) ** 2)
    nll = behaviour_clone(model.policy, demos, epochs=40, lr=3e-3, batch_size=256)
    with torch.no_grad():
        after = np.mean((model.policy.get_distribution(obs).distribution.mean.numpy() - demos.acts) ** 2)
    assert before > 0.5
    assert after < 0.02 * before
    assert np.isfinite(nll)
    assert not model.policy.training  # left in eval mode, as SB3 expects between updates


def test_actions_beyond_the_bounds_are_clipped() -> None:
    demos = linear_expert(500)
    wide = Transitions(demos.obs, demos.acts * 100.0, demos.next_obs, demos.terminated)
    model = policy()
    behaviour_clone(model.policy, wide, epochs=30, lr=3e-3)
    with torch.no_grad():
        mean = model.policy.get_distribution(torch.as_tensor(wide.obs)).distribution.mean.numpy()
    assert np.abs(mean).max() < 3.0  # fitted to the clipped targets (|a| <= 2), not to |a| ~ 100


def test_zero_epochs_changes_nothing_and_bad_input_is_rejected() -> None:
    model = policy()
    before = [p.detach().clone() for p in model.policy.parameters()]
    behaviour_clone(model.policy, linear_expert(10), epochs=0)
    assert all(torch.equal(a, b) for a, b in zip(before, model.policy.parameters(), strict=True))
    with pytest.raises(ValueError, match="epochs"):
        behaviour_clone(model.policy, linear_expert(10), epochs=-1)
    empty = Transitions(
        np.zeros((0, 3), np.float32), np.zeros((0, 1), np.float32), np.zeros((0, 3)), np.zeros(0)
    )
    with pytest.raises(ValueError, match="at least one"):
        behaviour_clone(model.policy, empty, epochs=1)
