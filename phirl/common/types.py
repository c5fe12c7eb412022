"""Plain data types passed between the training loop and the algorithms."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    import torch


@dataclass
class Transitions:
    """A batch of ``(s, a, s', terminated)`` transitions as numpy arrays with a common first axis."""

    obs: np.ndarray
    acts: np.ndarray
    next_obs: np.ndarray
    terminated: np.ndarray
    #: The env's own rewards, where known (a rollout's; not demos').
    env_rewards: np.ndarray | None = None

    def __len__(self) -> int:
        return int(self.obs.shape[0])

    def take(self, idx: np.ndarray) -> Transitions:
        """The transitions at the given indices."""
        rews = self.env_rewards[idx] if self.env_rewards is not None else None
        return Transitions(self.obs[idx], self.acts[idx], self.next_obs[idx], self.terminated[idx], rews)

    def tensors(self) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """``(obs, acts, next_obs, terminated)`` as float32 tensors."""
        import torch  # here, so env processes that pass Transitions around never load torch

        return tuple(
            torch.as_tensor(x, dtype=torch.float32)
            for x in (  # type: ignore[return-value]
                self.obs,
                self.acts,
                self.next_obs,
                self.terminated,
            )
        )

    @staticmethod
    def concatenate(parts: list[Transitions]) -> Transitions:
        """Join several batches."""
        return Transitions(
            np.concatenate([p.obs for p in parts]),
            np.concatenate([p.acts for p in parts]),
            np.concatenate([p.next_obs for p in parts]),
            np.concatenate([p.terminated for p in parts]),
            np.concatenate([p.env_rewards for p in parts])  # type: ignore[misc]
            if all(p.env_rewards is not None for p in parts)
            else None,
        )
