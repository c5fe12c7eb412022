"""The small interface every reward-learning method implements.

The training loop, the CLI, the worker and the experiment runner only use this interface, so no
method is special-cased anywhere else.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Protocol

import numpy as np
import torch

from phirl.common.types import Transitions
from phirl.rewards.net import RewardNet

#: ``log_pi(obs, acts) -> log pi(a|s)`` under the current policy, no gradient.
LogPiFn = Callable[[torch.Tensor, torch.Tensor], torch.Tensor]


class RewardLearner(Protocol):
    """A method that learns a reward from demonstrations (and possibly labels) alongside PPO."""

    reward_net: RewardNet

    @property
    def reward_uses_log_pi(self) -> bool:
        """Whether :meth:`policy_reward` reads ``log_pi`` (an off-policy learner skips it if not)."""
        ...

    def policy_reward(self, batch: Transitions, log_pi: np.ndarray) -> np.ndarray:
        """The reward PPO is trained on for a rollout (``log_pi``: the policy's log-probabilities)."""
        ...

    def update(self, generated: Transitions, log_pi_fn: LogPiFn) -> dict[str, float]:
        """One round of reward learning after a rollout; returns scalar metrics for the log."""
        ...

    def state_dict(self) -> dict[str, Any]:
        """Everything needed to resume (net weights, optimisers)."""
        ...

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore from :meth:`state_dict`."""
        ...
