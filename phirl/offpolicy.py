"""An off-policy generator for every reward method: SB3's SAC with a relabelled replay buffer.

``TrainConfig.learner = "sac"`` (``phirl train --learner sac``; settings in ``TrainConfig.sac``).
The rounds stay those of :class:`phirl.train.Trainer` (``n_envs * sac.steps_per_round`` env
steps, then the reward learner's update and, every ``eval_every`` rounds, an evaluation on the
selection seeds), but within a round SAC takes ``sac.gradient_steps`` gradient steps after each
step of the vec env, on minibatches drawn from its whole replay buffer.

The buffer stores the env's transitions, never a reward: each sampled minibatch is rewarded by
the learner's reward *at sampling time* (``RewardLearner.policy_reward``, scaled by the run's
running reward statistics as PPO's rollouts are), so old transitions are judged by today's
reward. The discriminator (AIRL, PHIRL, AIRL+Pref) is trained on the round's own transitions,
the most recent in the buffer, against the demos, with ``log pi`` from SAC's squashed Gaussian
actor. This is the form of Kostrikov et al., "Discriminator-Actor-Critic" (ICLR 2019; replay
samples, reward recomputed from the current discriminator) and of Arnob, "Off-Policy Adversarial
Inverse Reinforcement Learning" (arXiv:2005.01138, 2020: AIRL's ``f`` with SAC). SAC's entropy
bonus already stands for AIRL's ``-log pi`` term, so keep ``airl.entropy_in_reward`` off.

A deviation from the paper (which trains PPO): offered because PPO on robosuite Lift rises and
collapses within the budgets this project runs (docs/RESULTS.md, "The budget where Lift is
learnable").
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch
from stable_baselines3 import SAC
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.type_aliases import ReplayBufferSamples, TrainFreq, TrainFrequencyUnit

from phirl.common.types import Transitions
from phirl.train import TrainConfig, Trainer

#: ``reward(samples) -> rewards (n, 1)``: the learned reward of a replay minibatch.
SampleReward = Callable[[ReplayBufferSamples], torch.Tensor]


class RelabelledReplayBuffer(ReplayBuffer):
    """SB3's replay buffer whose minibatches carry the reward of :attr:`reward_fn` at sampling time.

    Without a ``reward_fn`` it is SB3's buffer unchanged (the env's stored rewards).
    """

    reward_fn: SampleReward | None = None

    def _get_samples(self, batch_inds: np.ndarray, env: Any = None) -> ReplayBufferSamples:
        samples = super()._get_samples(batch_inds, env)
        if self.reward_fn is None:
            return samples
        return samples._replace(rewards=self.reward_fn(samples))

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state.pop("reward_fn", None)  # a bound method of the trainer: re-attached on load
        return state


class SACTrainer(Trainer):
    """:class:`phirl.train.Trainer` with SAC as the generator (see the module docstring)."""

    learner_name = "sac"

    def __init__(self, config: TrainConfig, out: str | Path) -> None:
        if config.online.every:
            raise ValueError("online labelling is a PPO option for now: use learner 'ppo' with online.every")
        if config.bc_epochs:
            raise ValueError(
                "the behaviour-cloning warm start (bc_epochs) is a PPO option: use learner 'ppo'"
            )
        if config.sac.steps_per_round < 1 or config.sac.gradient_steps < 0 or config.sac.batch_size < 1:
            raise ValueError(
                "sac: steps_per_round and batch_size must be >= 1 and gradient_steps >= 0, got "
                f"{config.sac.steps_per_round}, {config.sac.batch_size}, {config.sac.gradient_steps}"
            )
        super().__init__(config, out)

    @staticmethod
    def round_steps(config: TrainConfig) -> int:
        """Steps per env in one round."""
        return config.sac.steps_per_round

    def make_model(self) -> SAC:
        """SB3's SAC on the vec env, its buffer rewarding samples with the learner's reward."""
        s, cfg = self.config.sac, self.config
        model = SAC(
            "MlpPolicy",
            self.venv,
            learning_rate=s.learning_rate,
            buffer_size=s.buffer_size,
            learning_starts=s.learning_starts,
            batch_size=s.batch_size,
            tau=s.tau,
            gamma=cfg.gamma,
            train_freq=1,
            gradient_steps=s.gradient_steps,
            ent_coef=s.ent_coef,
            replay_buffer_class=RelabelledReplayBuffer,
            policy_kwargs={"net_arch": list(s.net_arch)},
            seed=cfg.seed,
            device="cpu",
            verbose=0,
        )
        model.replay_buffer.reward_fn = self._sample_reward
        return model

    def _make_collector(self, kind: str | None = None) -> None:
        """SAC collects through SB3 in the main process ("auto" and "sb3")."""
        kind = self.config.collector if kind is None else kind
        if kind not in ("auto", "sb3"):
            raise ValueError(f"collector {kind!r} cannot be used with learner 'sac': use 'auto' or 'sb3'")
        return None

    # -- the policy's log-probabilities and the sampled reward ---------------------------------
    def log_pi(self, obs: torch.Tensor, acts: torch.Tensor) -> torch.Tensor:
        """Log pi(a|s) of env actions under SAC's squashed Gaussian actor (no gradient)."""
        policy = self.model.policy
        scaled = torch.as_tensor(policy.scale_action(acts.numpy()), dtype=torch.float32)
        scaled = scaled.clamp(-1 + 1e-6, 1 - 1e-6)  # a demo's action at the bound is finite
        with torch.no_grad():
            mean, log_std, _ = policy.actor.get_action_dist_params(obs)
            dist = policy.actor.action_dist.proba_distribution(mean, log_std)
            return dist.log_prob(scaled)

    def _learned(self, batch: Transitions) -> np.ndarray:
        """The learner's reward of ``batch`` (unscaled)."""
        if not self.learner.reward_uses_log_pi:  # an actor pass per minibatch saved
            return self.learner.policy_reward(batch, np.zeros(len(batch)))
        obs = torch.as_tensor(batch.obs, dtype=torch.float32)
        log_pi = self.log_pi(obs, torch.as_tensor(batch.acts, dtype=torch.float32)).numpy()
        return self.learner.policy_reward(batch, log_pi.astype(np.float64))

    def _scaled(self, learned: np.ndarray) -> np.ndarray:
        if not self.config.normalize_reward:
            return learned
        return (learned - self.reward_stats.mean) / np.sqrt(self.reward_stats.var + 1e-8)

    def _sample_reward(self, samples: ReplayBufferSamples) -> torch.Tensor:
        policy = self.model.policy
        batch = Transitions(
            samples.observations.numpy(),
            policy.unscale_action(samples.actions.numpy()),
            samples.next_observations.numpy(),
            samples.dones.numpy().reshape(-1),
            samples.rewards.numpy().reshape(-1),  # the env's own (for "ppo": the true reward)
        )
        rewards = self._scaled(self._learned(batch)).reshape(-1, 1)
        return torch.as_tensor(rewards, dtype=samples.rewards.dtype)

    # -- checkpoints: the replay buffer too ----------------------------------------------------
    def _save_extra(self, folder: Path) -> None:
        self.model.save_replay_buffer(folder / "replay_buffer.pkl")

    def _load_extra(self, folder: Path) -> None:
        self.model.load_replay_buffer(folder / "replay_buffer.pkl")
        self.model.replay_buffer.reward_fn = self._sample_reward

    # -- the rounds -----------------------------------------------------------------------------
    def _rounds(self, on_round: Callable[[dict[str, Any]], None] | None, rollout: int) -> None:
        cfg, model, s = self.config, self.model, self.config.sac
        callback = self._callback
        one_step = TrainFreq(1, TrainFrequencyUnit.STEP)
        with (self.out / "metrics.jsonl").open("a") as metrics_file:
            while model.num_timesteps < cfg.total_steps:
                t0 = time.perf_counter()
                updates = 0
                for _ in range(s.steps_per_round):
                    model.collect_rollouts(
                        model.env, callback, one_step, model.replay_buffer, learning_starts=s.learning_starts
                    )
                    if model.num_timesteps > s.learning_starts:
                        model._update_current_progress_remaining(model.num_timesteps, cfg.total_steps)
                        model.train(gradient_steps=s.gradient_steps, batch_size=s.batch_size)
                        updates += s.gradient_steps
                generated, _ = self.venv.pop()
                returns, successes = self.venv.pop_episodes()
                learned = self._learned(generated)
                if cfg.normalize_reward:
                    self.reward_stats.update(learned.reshape(-1))
                learner_metrics = self.learner.update(generated, self.log_pi)
                self.round += 1
                line: dict[str, Any] = {
                    "round": self.round,
                    "steps": int(model.num_timesteps),
                    "learned_reward": float(learned.mean()),
                    "train_env_return": float(np.mean(returns)) if returns else None,
                    "train_success": float(np.mean(successes)) if successes else None,
                    "sac_updates": updates,
                    "sac_ent_coef": float(torch.exp(model.log_ent_coef.detach()))
                    if model.log_ent_coef is not None
                    else float(model.ent_coef_tensor),
                    **learner_metrics,
                }
                self._end_round(line, t0, rollout, metrics_file, on_round)
