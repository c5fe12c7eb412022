"""Behaviour cloning as a warm start for the generator's policy (optional, off by default).

Adversarial imitation on manipulation tasks is commonly started from a policy cloned from the
demonstrations (Rajeswaran et al. 2018, DAPG; Jena et al. 2020, "Augmenting GAIL with BC"): a policy
that starts out never closing its gripper near the object never shows the discriminator a grasp,
so the learned reward never gets a chance to pay for one. This module maximises ``log pi(a|s)`` of
the demos' actions under a stable-baselines3 policy; the value function is left alone.
"""

from __future__ import annotations

import numpy as np
import torch
from stable_baselines3.common.policies import ActorCriticPolicy

from phirl.common.types import Transitions


def behaviour_clone(
    policy: ActorCriticPolicy,
    demos: Transitions,
    epochs: int,
    lr: float = 1e-3,
    batch_size: int = 256,
    seed: int = 0,
) -> float:
    """Fit ``policy`` to the demos' actions by maximum likelihood; returns the last epoch's mean NLL.

    Actions are clipped to the policy's action bounds first (the env clips them the same way, so a
    stored action beyond the bounds means the bound).
    """
    if epochs < 0:
        raise ValueError(f"epochs must be >= 0, got {epochs}")
    if len(demos) == 0:
        raise ValueError("behaviour cloning needs at least one demo transition")
    space = policy.action_space
    low = np.asarray(space.low, dtype=np.float32)  # type: ignore[attr-defined]
    high = np.asarray(space.high, dtype=np.float32)  # type: ignore[attr-defined]
    obs = torch.as_tensor(demos.obs, dtype=torch.float32)
    acts = torch.as_tensor(np.clip(demos.acts, low, high), dtype=torch.float32)
    opt = torch.optim.Adam(policy.parameters(), lr=lr)
    gen = torch.Generator().manual_seed(seed)
    policy.set_training_mode(True)
    last = float("nan")
    for _ in range(epochs):
        perm = torch.randperm(len(obs), generator=gen)
        losses = []
        for i in range(0, len(obs), batch_size):
            idx = perm[i : i + batch_size]
            _, log_prob, _ = policy.evaluate_actions(obs[idx], acts[idx])
            loss = -log_prob.mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
            losses.append(loss.item())
        last = float(np.mean(losses))
    policy.set_training_mode(False)
    return last
