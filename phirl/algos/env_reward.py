"""The ``ppo`` reference: PPO on the env's own dense reward, through the same loop.

Not a reward learner: the policy's reward is the task's shaped reward (robosuite's
``reward_shaping=True``, FastLift's staged reward), the upper reference the learned rewards are
compared against. The reward net is kept (untrained) so the run's artefacts have the same shape.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from phirl.algos.base import LogPiFn
from phirl.common.types import Transitions
from phirl.rewards.net import RewardNet


class EnvReward:
    """A :class:`~phirl.algos.base.RewardLearner` that hands PPO the env's rewards."""

    def __init__(self, reward_net: RewardNet) -> None:
        self.reward_net = reward_net

    #: The reward is the net's alone; the policy's log-probabilities are never read.
    reward_uses_log_pi = False

    def policy_reward(self, batch: Transitions, log_pi: np.ndarray) -> np.ndarray:
        """The rollout's env rewards."""
        if batch.env_rewards is None:
            raise ValueError("the ppo reference needs the rollout's env rewards")
        return np.asarray(batch.env_rewards, dtype=np.float64)

    def update(self, generated: Transitions, log_pi_fn: LogPiFn) -> dict[str, float]:
        """Nothing to learn."""
        return {}

    def state_dict(self) -> dict[str, Any]:
        """The (untrained) reward net."""
        return {"reward_net": self.reward_net.state_dict()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore from :meth:`state_dict`."""
        self.reward_net.load_state_dict(state["reward_net"])
