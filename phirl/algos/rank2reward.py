"""Rank2Reward: progress by ranking each demo's frames in time, and a state discriminator.

Yang et al., 2024, "Rank2Reward: Learning shaped reward functions from passive video". The
discriminator keeps the policy near the demos' states.

- Ranking: a utility ``u(s)`` (the reward net's ``g``) with ``P(s_j after s_i) = sigmoid(u(s_j) -
  u(s_i))`` for frames ``i < j`` of one demo, trained by cross-entropy on random such pairs
  (:func:`ranking_loss`). The progress estimate is ``p(s) = sigmoid(u(s))``.
- Discriminator: ``D(s) = sigmoid(d(s))``, expert states 1, the policy's states 0 (logistic
  regression on balanced batches, as AIRL's discriminator but on states only).
- Reward for ``s'``: ``log p(s') + alpha (log D(s') - log(1 - D(s')))`` =
  ``logsigmoid(u(s')) + alpha d(s')``: progress, minus ``alpha`` times the divergence from the
  demo state distribution that Rank2Reward's adversarial objective penalises.

Deviations: the paper ranks image frames with a pretrained visual encoder; here the inputs are the
task's low-dim observations. Bradley-Terry ranking fixes ``u`` only up to a constant, so
:func:`anchor_loss` also pulls ``p`` towards 0 at each demo's first frame and 1 at its last, which
makes ``p`` a progress estimate (progress ~ normalised time) whose log is a usable reward.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from torch.nn import functional as F  # noqa: N812

from phirl.algos.base import LogPiFn
from phirl.common import streams
from phirl.common.types import Transitions
from phirl.rewards.net import RewardNet, mlp


def ranking_loss(u_early: torch.Tensor, u_late: torch.Tensor) -> torch.Tensor:
    """``mean -log sigmoid(u_late - u_early)``: later frames of a demo rank higher."""
    if u_early.numel() == 0:
        return u_early.new_zeros(())
    return F.softplus(u_early - u_late).mean()


def anchor_loss(u_first: torch.Tensor, u_last: torch.Tensor) -> torch.Tensor:
    """Cross-entropy of ``p = sigmoid(u)`` against 0 at demos' first frames and 1 at their last."""
    return 0.5 * (F.softplus(u_first).mean() + F.softplus(-u_last).mean())


def rank2reward_reward(u: torch.Tensor, d: torch.Tensor, alpha: float) -> torch.Tensor:
    """``log sigmoid(u) + alpha d``: ``log p(s)`` plus ``alpha`` times the discriminator logit."""
    return F.logsigmoid(u) + alpha * d


@dataclass
class Rank2RewardConfig:
    """Rank2Reward's hyperparameters."""

    #: Adam learning rate of the ranking net (``g``).
    rank_lr: float = 3e-4
    #: Ranking steps per round.
    rank_steps: int = 4
    #: Frame pairs per ranking step.
    rank_batch: int = 512
    #: Weight of the first/last-frame anchors in the ranking loss.
    anchor_weight: float = 1.0
    #: Adam learning rate of the state discriminator.
    disc_lr: float = 3e-4
    #: Discriminator steps per round.
    disc_steps: int = 4
    #: States per discriminator step, half expert and half the policy's.
    disc_batch: int = 512
    #: Hidden layer widths of the discriminator.
    disc_hidden: tuple[int, ...] = (64, 64)
    #: Weight of the discriminator term in the reward.
    alpha: float = 1.0


class Rank2Reward:
    """Temporal ranking plus a state discriminator (module docstring)."""

    def __init__(
        self,
        reward_net: RewardNet,
        frames: Mapping[str, np.ndarray],
        config: Rank2RewardConfig,
        seed: int = 0,
    ) -> None:
        demos = [np.asarray(f, dtype=np.float32) for f in frames.values() if len(f) >= 2]
        if not demos:
            raise ValueError("Rank2Reward needs at least one demo with two frames")
        self.reward_net = reward_net
        self.config = config
        self.rng = streams.stream(seed, streams.RANK)
        self._frames = np.concatenate(demos)
        self._lengths = np.array([len(f) for f in demos])
        self._starts = np.concatenate([[0], np.cumsum(self._lengths)[:-1]])
        self._first = torch.as_tensor(self._frames[self._starts])
        self._last = torch.as_tensor(self._frames[self._starts + self._lengths - 1])
        self.disc = mlp(reward_net.obs_dim, config.disc_hidden)
        self.rank_opt = torch.optim.Adam(reward_net.g_net.parameters(), lr=config.rank_lr)
        self.disc_opt = torch.optim.Adam(self.disc.parameters(), lr=config.disc_lr)

    def d(self, obs: torch.Tensor) -> torch.Tensor:
        """The discriminator's logit ``d(s)`` (inputs normalised as the reward net's)."""
        return self.disc(self.reward_net._norm(obs)).squeeze(-1)

    def reward(self, obs: torch.Tensor) -> torch.Tensor:
        """Rank2Reward's reward of states ``obs``."""
        return rank2reward_reward(self.reward_net.g(obs), self.d(obs), self.config.alpha)

    #: The reward is the net's alone; the policy's log-probabilities are never read.
    reward_uses_log_pi = False

    def policy_reward(self, batch: Transitions, log_pi: np.ndarray) -> np.ndarray:
        """The reward of the state each transition reaches."""
        with torch.no_grad():
            return (
                self.reward(torch.as_tensor(batch.next_obs, dtype=torch.float32)).numpy().astype(np.float64)
            )

    def _pairs(self, n: int) -> tuple[torch.Tensor, torch.Tensor]:
        """``n`` random frame pairs ``i < j`` within one demo (demos drawn by length)."""
        demo = self.rng.choice(len(self._lengths), size=n, p=self._lengths / self._lengths.sum())
        a = self.rng.integers(0, self._lengths[demo])
        b = self.rng.integers(0, self._lengths[demo] - 1)
        b = b + (b >= a)  # a different frame of the same demo
        early, late = np.minimum(a, b), np.maximum(a, b)
        base = self._starts[demo]
        return torch.as_tensor(self._frames[base + early]), torch.as_tensor(self._frames[base + late])

    def _rank_step(self) -> float:
        early, late = self._pairs(self.config.rank_batch)
        net = self.reward_net
        loss = ranking_loss(net.g(early), net.g(late))
        if self.config.anchor_weight > 0:
            loss = loss + self.config.anchor_weight * anchor_loss(net.g(self._first), net.g(self._last))
        self.rank_opt.zero_grad()
        loss.backward()
        self.rank_opt.step()
        return float(loss.item())

    def _disc_step(self, generated: Transitions) -> tuple[float, float]:
        half = max(1, self.config.disc_batch // 2)
        exp = torch.as_tensor(self._frames[self.rng.integers(0, len(self._frames), size=half)])
        gen = torch.as_tensor(
            generated.next_obs[self.rng.integers(0, len(generated), size=half)], dtype=torch.float32
        )
        logit_e, logit_g = self.d(exp), self.d(gen)
        loss = 0.5 * (F.softplus(-logit_e).mean() + F.softplus(logit_g).mean())
        self.disc_opt.zero_grad()
        loss.backward()
        self.disc_opt.step()
        acc = 0.5 * ((logit_e > 0).float().mean() + (logit_g < 0).float().mean())
        return float(loss.item()), float(acc.item())

    def update(self, generated: Transitions, log_pi_fn: LogPiFn) -> dict[str, float]:
        """Ranking steps on the demos, then discriminator steps against the rollout's states."""
        rank = [self._rank_step() for _ in range(self.config.rank_steps)]
        disc = [self._disc_step(generated) for _ in range(self.config.disc_steps)]
        out: dict[str, float] = {}
        if rank:
            out["rank_loss"] = float(np.mean(rank))
        if disc:
            out["disc_loss"] = float(np.mean([x[0] for x in disc]))
            out["disc_acc"] = float(np.mean([x[1] for x in disc]))
        return out

    def state_dict(self) -> dict[str, Any]:
        """Ranking net (in the reward net), discriminator, optimisers, RNG."""
        return {
            "reward_net": self.reward_net.state_dict(),
            "disc": self.disc.state_dict(),
            "rank_opt": self.rank_opt.state_dict(),
            "disc_opt": self.disc_opt.state_dict(),
            "rng": self.rng.bit_generator.state,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore from :meth:`state_dict`."""
        self.reward_net.load_state_dict(state["reward_net"])
        self.disc.load_state_dict(state["disc"])
        self.rank_opt.load_state_dict(state["rank_opt"])
        self.disc_opt.load_state_dict(state["disc_opt"])
        self.rng.bit_generator.state = state["rng"]
