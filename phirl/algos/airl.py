"""AIRL (Fu et al., 2018) with a state-only reward, alternating with PPO as imitation does.

With ``f = g(s) + gamma (1 - terminated) h(s') - h(s)``, the discriminator is a logistic
regression of expert against generator transitions on a logit that is either ``f`` alone
(``disc_policy_term=False``, the default: ``D = sigmoid(f)``, a GAIL-style classifier with AIRL's
reward structure) or Fu et al.'s ``f - log pi(a|s)`` (``D = exp(f) / (exp(f) + pi(a|s))``). Each
round the loop collects a PPO rollout (rewarded by the current discriminator), takes PPO's
update, then calls :meth:`AIRL.update`: ``disc_updates_per_round`` steps on balanced expert /
generator batches (with the policy term, ``log pi`` is evaluated under the current policy for
both).

The objective is consistent in every offered form: the generator is trained on the
discriminator's own logit. Default: logit ``f``, PPO on ``f``, no entropy term on either side.
Fu et al.: logit ``f - log pi`` and PPO on ``log D - log(1 - D) = f - log pi``
(``entropy_in_reward=True``, ``ent_coef`` 0); or logit ``f - log pi`` with PPO on ``f`` plus an
entropy bonus (``ent_coef`` > 0, imitation's form). The old default, logit ``f - log pi`` with PPO
on ``f`` and no entropy bonus, left ``log pi`` of expert actions a free feature for the
discriminator. Chosen by measurement (docs/BENCHMARKS.md, "Protocol decisions"; fast task, 5
seeds each): logit ``f`` 75.2 +- 14.7 final return and 80% success, Fu et al.'s form 62.2 and
46%, the entropy bonus 58.9 and 41%, the old default 47.2 and 26%; and only the default's ``g``
rises with true progress on held-out demos (Spearman 0.52 against -0.10 to -0.25). The reward to
evaluate a policy with, and to reuse, is ``g`` (state-only, shaping-free); ``f`` is what the
discriminator learned and is saved with it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from torch.nn import functional as F  # noqa: N812

from phirl.algos.base import LogPiFn
from phirl.common import streams
from phirl.common.types import Transitions
from phirl.rewards.net import RewardNet


@dataclass
class AIRLConfig:
    """AIRL's hyperparameters (the discount is the loop's one ``gamma``)."""

    #: Adam learning rate of the discriminator (the reward net's g and h).
    disc_lr: float = 3e-4
    #: Discriminator gradient steps after each PPO rollout.
    disc_updates_per_round: int = 4
    #: Transitions per discriminator step, half expert and half generator.
    disc_batch_size: int = 512
    #: Hidden layer widths of g and h.
    hidden: tuple[int, ...] = (64, 64)
    #: Train PPO on ``f - log pi`` (True; Fu et al., with the policy term) or on ``f`` (False).
    entropy_in_reward: bool = False
    #: L2 penalty on the reward net's weights (Adam weight decay).
    weight_decay: float = 0.0
    #: Subtract ``log pi(a|s)`` in the discriminator's logit (Fu et al.'s ``D = exp f / (exp f + pi)``;
    #: pair it with ``entropy_in_reward`` or an entropy bonus). False (default): the logit is ``f``
    #: alone; with the policy term, expert transitions whose action the policy finds unlikely (a
    #: grasp it has never tried) are classified for free and ``f`` is never pushed up there.
    disc_policy_term: bool = False
    #: Weight of a gradient penalty on expert transitions: ``E ||d f / d(s, s')||^2`` with respect
    #: to the normalised inputs (R1, as AMP uses); 0 disables it.
    grad_penalty: float = 0.0


class AIRL:
    """Adversarial IRL on a :class:`RewardNet`; see the module docstring for the exact losses."""

    def __init__(self, reward_net: RewardNet, expert: Transitions, config: AIRLConfig, seed: int = 0) -> None:
        if len(expert) == 0:
            raise ValueError("AIRL needs at least one expert transition")
        self.reward_net = reward_net
        self.expert = expert
        self.config = config
        self.rng = streams.stream(seed, streams.DISC)
        self.disc_opt = torch.optim.Adam(
            reward_net.parameters(), lr=config.disc_lr, weight_decay=config.weight_decay
        )

    # -- discriminator --------------------------------------------------------------------------
    def disc_logits(self, batch: Transitions, log_pi: torch.Tensor) -> torch.Tensor:
        """``logit D = f(s, a, s') - log pi(a|s)`` (high for expert; ``f`` alone without the policy term)."""
        obs, _acts, next_obs, term = batch.tensors()
        f = self.reward_net.f(obs, next_obs, term)
        return f - log_pi if self.config.disc_policy_term else f

    @property
    def reward_uses_log_pi(self) -> bool:
        """Only the entropy-regularised reward ``f - log pi`` reads the policy."""
        return self.config.entropy_in_reward

    def policy_reward(self, batch: Transitions, log_pi: np.ndarray) -> np.ndarray:
        """Reward for PPO: ``log D - log(1 - D)`` = ``f - log pi`` (or ``f``, see config)."""
        with torch.no_grad():
            obs, _acts, next_obs, term = batch.tensors()
            f = self.reward_net.f(obs, next_obs, term).numpy().astype(np.float64)
        return f - log_pi if self.config.entropy_in_reward else f

    def _disc_step(self, generated: Transitions, log_pi_fn: LogPiFn) -> dict[str, float]:
        half = max(1, self.config.disc_batch_size // 2)
        exp = self.expert.take(self.rng.integers(0, len(self.expert), size=half))
        gen = generated.take(self.rng.integers(0, len(generated), size=half))
        with torch.no_grad():
            lp_e = log_pi_fn(torch.as_tensor(exp.obs, dtype=torch.float32), torch.as_tensor(exp.acts))
            lp_g = log_pi_fn(torch.as_tensor(gen.obs, dtype=torch.float32), torch.as_tensor(gen.acts))
        logit_e = self.disc_logits(exp, lp_e)
        logit_g = self.disc_logits(gen, lp_g)
        logits = torch.cat([logit_e, logit_g])
        labels = torch.cat([torch.ones_like(logit_e), torch.zeros_like(logit_g)])
        loss = F.binary_cross_entropy_with_logits(logits, labels)
        penalty = torch.zeros(())
        if self.config.grad_penalty > 0:
            penalty = self._grad_penalty(exp)
            loss = loss + self.config.grad_penalty * penalty
        self.disc_opt.zero_grad()
        loss.backward()
        self.disc_opt.step()
        with torch.no_grad():
            acc_e = (logit_e > 0).float().mean().item()
            acc_g = (logit_g < 0).float().mean().item()
        return {
            "disc_loss": loss.item(),
            "disc_acc": 0.5 * (acc_e + acc_g),
            "disc_acc_expert": acc_e,
            "disc_acc_gen": acc_g,
            "disc_grad_penalty": penalty.item(),
        }

    def _grad_penalty(self, batch: Transitions) -> torch.Tensor:
        """``E ||d f / d(s, s')||^2`` over a batch, with respect to the normalised inputs."""
        obs, _acts, next_obs, term = batch.tensors()
        obs.requires_grad_(True)
        next_obs.requires_grad_(True)
        f = self.reward_net.f(obs, next_obs, term)
        g_obs, g_next = torch.autograd.grad(f.sum(), (obs, next_obs), create_graph=True)
        std = self.reward_net.obs_std  # chain rule: d/d(normalised x) = std * d/dx
        return (((g_obs * std) ** 2).sum(-1) + ((g_next * std) ** 2).sum(-1)).mean()

    def update(self, generated: Transitions, log_pi_fn: LogPiFn) -> dict[str, float]:
        """``disc_updates_per_round`` discriminator steps; metrics are averaged over them."""
        steps = [self._disc_step(generated, log_pi_fn) for _ in range(self.config.disc_updates_per_round)]
        return {k: float(np.mean([s[k] for s in steps])) for k in steps[0]} if steps else {}

    # -- persistence --------------------------------------------------------------------------
    def state_dict(self) -> dict[str, Any]:
        """Reward net, optimiser and sampling RNG."""
        return {
            "reward_net": self.reward_net.state_dict(),
            "disc_opt": self.disc_opt.state_dict(),
            "rng": self.rng.bit_generator.state,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore from :meth:`state_dict`."""
        self.reward_net.load_state_dict(state["reward_net"])
        self.disc_opt.load_state_dict(state["disc_opt"])
        self.rng.bit_generator.state = state["rng"]
