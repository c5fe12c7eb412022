"""Demonstrations from a reinforcement-learning expert: PPO trained on the env's own reward.

The scripted operators (``phirl.demos.operators``) act like people: smooth, deliberate commands.
AIRL's usual benchmarks (and imitation's) instead learn from an RL expert whose actions are sampled
from a Gaussian policy of the learner's own kind. On FastLift that difference decides whether AIRL
learns at all: against smooth scripted commands the discriminator separates expert from learner by
action style alone (with position control ``s' - s`` reveals the action), and the learner never
grasps; against a PPO expert's sampled actions it has to look at what the expert achieves
(docs/BENCHMARKS.md, "AIRL on the fast lift task").

FastLift only for now: a robosuite PPO expert needs hours on this machine's CPUs.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from phirl.demos.generate import build_masks, record_fastlift_demo
from phirl.demos.hdf5 import ENV_TYPE_GYM, DemoDataset
from phirl.tasks import FASTLIFT_ID
from phirl.tasks.fastlift import FastLiftEnv, obs_from_state

#: The operator id (and HDF5 ``operator`` attribute) of RL-expert demos.
RL_EXPERT_ID = "ppo_expert"


@dataclass
class RLExpertConfig:
    """How the expert is trained (PPO on FastLift's shaped reward)."""

    #: Env steps of PPO training. 250k reach 100% success on FastLift (horizon 100).
    steps: int = 250_000
    #: Parallel training envs (one process).
    n_envs: int = 8
    #: Steps per env per PPO rollout.
    n_steps: int = 256
    #: Initial log std of the Gaussian policy; the same as the AIRL learner's default, so expert
    #: and learner explore with the same noise.
    log_std_init: float = -0.5
    #: Discount.
    gamma: float = 0.99
    #: Seed of PPO and the training envs.
    seed: int = 0


def train_rl_expert(
    config: RLExpertConfig,
    env_kwargs: dict[str, Any] | None = None,
    on_steps: Callable[[int], None] | None = None,
    snapshots: Sequence[int] = (),
) -> Any:
    """Train a PPO expert on FastLift's shaped reward; returns the stable-baselines3 model.

    ``on_steps(n)`` is called after every rollout with the env steps just taken (progress bars).
    With ``snapshots`` (env step counts), returns ``{steps: model}`` instead: the policy as it was
    at the first rollout end at or past each count (the final model for ``config.steps``), experts
    of graded skill from one training run.
    """
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import DummyVecEnv

    kwargs = dict(env_kwargs or {})
    kwargs["reward_shaping"] = True
    torch.set_num_threads(1)
    venv = make_vec_env(
        lambda: FastLiftEnv(**kwargs), n_envs=config.n_envs, seed=config.seed, vec_env_cls=DummyVecEnv
    )
    model = PPO(
        "MlpPolicy",
        venv,
        n_steps=config.n_steps,
        batch_size=256,
        gamma=config.gamma,
        seed=config.seed,
        policy_kwargs={"net_arch": [64, 64], "log_std_init": config.log_std_init},
        device="cpu",
        verbose=0,
    )

    import io

    taken: dict[int, Any] = {}
    pending = sorted(int(n) for n in snapshots if int(n) < config.steps)

    class _Progress(BaseCallback):
        def _on_step(self) -> bool:
            return True

        def _on_rollout_end(self) -> None:
            if on_steps is not None:
                on_steps(config.n_envs * config.n_steps)
            while pending and self.model.num_timesteps >= pending[0]:
                buf = io.BytesIO()
                self.model.save(buf)
                buf.seek(0)
                taken[pending.pop(0)] = PPO.load(buf, device="cpu")

    model.learn(config.steps, callback=_Progress())
    venv.close()
    if not snapshots:
        return model
    taken.update({int(n): model for n in snapshots if int(n) >= config.steps})
    return taken


class PolicyOperator:
    """Adapts a policy (observation -> action) to the operator interface demo recording uses."""

    done = False

    def __init__(self, policy: Any, deterministic: bool, horizon: int) -> None:
        self.policy = policy
        self.deterministic = deterministic
        self.max_steps = horizon

    def reset(self) -> None:
        """Nothing to reset: the policy is stateless."""

    def act(self, state: np.ndarray) -> np.ndarray:
        """The policy's action for the observation of ``state``, clipped to the action box."""
        action, _ = self.policy.predict(obs_from_state(state), deterministic=self.deterministic)
        return np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0)


def record_policy_demos(
    policy: Any,
    num: int,
    seed: int = 0,
    horizon: int = 100,
    cube_range: float = 0.03,
    deterministic: bool = False,
    on_demo: Callable[[int], None] | None = None,
) -> DemoDataset:
    """Roll ``num`` full-horizon FastLift episodes out with ``policy`` (anything with SB3's ``predict``).

    Demo ``i`` starts from ``reset(seed=seed + i)``. Actions are sampled from the policy unless
    ``deterministic``; sampled actions are what makes them look like the learner's (module docstring).
    """
    if num < 1:
        raise ValueError("num must be >= 1")
    env = FastLiftEnv(horizon=horizon, cube_range=cube_range)
    operator = PolicyOperator(policy, deterministic, horizon)
    demos = []
    for i in range(num):
        demos.append(
            record_fastlift_demo(
                env, operator, seed=seed + i, name=f"demo_{i}", operator_id=RL_EXPERT_ID, full_horizon=True
            )
        )
        if on_demo is not None:
            on_demo(i)
    env_args = {
        "env_name": FASTLIFT_ID,
        "type": ENV_TYPE_GYM,
        "env_kwargs": {"horizon": horizon, "cube_range": cube_range},
    }
    return DemoDataset(env_args=env_args, demos=demos, masks=build_masks(demos, [(RL_EXPERT_ID, "rl")], seed))
