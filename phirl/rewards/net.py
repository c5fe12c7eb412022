"""Reward nets: a state-only reward g(s) and a potential h(s), AIRL's f = g + gamma (1 - done) h' - h."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import torch
from torch import nn


def mlp(in_dim: int, hidden: Sequence[int], out_dim: int = 1) -> nn.Sequential:
    """A ReLU MLP with a linear output layer."""
    layers: list[nn.Module] = []
    last = in_dim
    for width in hidden:
        layers += [nn.Linear(last, width), nn.ReLU()]
        last = width
    layers.append(nn.Linear(last, out_dim))
    return nn.Sequential(*layers)


class RewardNet(nn.Module):
    """State-only reward ``g`` and potential ``h`` over normalised observations.

    Inputs are normalised with a fixed mean and std (set from the expert demos with
    :meth:`fit_normalizer`), so the nets see unit-scale features whatever the task's units.
    """

    def __init__(self, obs_dim: int, gamma: float, hidden: Sequence[int] = (64, 64)) -> None:
        super().__init__()
        self.obs_dim = int(obs_dim)
        self.gamma = float(gamma)
        self.hidden = tuple(int(h) for h in hidden)
        self.g_net = mlp(obs_dim, self.hidden)
        self.h_net = mlp(obs_dim, self.hidden)
        self.register_buffer("obs_mean", torch.zeros(obs_dim))
        self.register_buffer("obs_std", torch.ones(obs_dim))

    def fit_normalizer(self, obs: np.ndarray, eps: float = 1e-3) -> None:
        """Set the input normalisation from a batch of observations ``(N, obs_dim)``."""
        obs_t = torch.as_tensor(obs, dtype=torch.float32)
        self.obs_mean.copy_(obs_t.mean(0))
        self.obs_std.copy_(obs_t.std(0).clamp_min(eps) if len(obs_t) > 1 else torch.ones(self.obs_dim))

    def _norm(self, obs: torch.Tensor) -> torch.Tensor:
        return (obs - self.obs_mean) / self.obs_std

    def g(self, obs: torch.Tensor) -> torch.Tensor:
        """The state-only reward g(s), shape ``(B,)``: what a policy is trained and evaluated with."""
        return self.g_net(self._norm(obs)).squeeze(-1)

    def h(self, obs: torch.Tensor) -> torch.Tensor:
        """The potential h(s) (PHIRL's Phi), shape ``(B,)``."""
        return self.h_net(self._norm(obs)).squeeze(-1)

    def f(self, obs: torch.Tensor, next_obs: torch.Tensor, terminated: torch.Tensor) -> torch.Tensor:
        """AIRL's f(s, a, s') = g(s) + gamma (1 - terminated) h(s') - h(s).

        ``terminated`` is the MDP's termination, never a time-limit truncation.
        """
        return self.g(obs) + self.gamma * (1.0 - terminated.float()) * self.h(next_obs) - self.h(obs)

    def config(self) -> dict[str, Any]:
        """Constructor arguments, saved with the weights so the net can be rebuilt."""
        return {"obs_dim": self.obs_dim, "gamma": self.gamma, "hidden": list(self.hidden)}

    def save(self, path: str) -> None:
        """Save config and weights to one file."""
        torch.save({"config": self.config(), "state_dict": self.state_dict()}, path)

    @classmethod
    def load(cls, path: str) -> RewardNet:
        """Rebuild a net saved with :meth:`save`."""
        blob = torch.load(path, map_location="cpu", weights_only=True)
        net = cls(**blob["config"])
        net.load_state_dict(blob["state_dict"])
        return net
