"""Reference-state initialisation: start some training episodes from states of the demos.

With probability ``prob`` a reset puts the env into a state drawn uniformly from the demos'
``states`` (Peng et al. 2018, "DeepMimic", RSI), so the generator meets the later stages of the task
(grasped, lifted) long before its own exploration would reach them, and the discriminator sees
generator samples along the whole expert manifold. Evaluation envs never use it.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np


class DemoStateReset(gym.Wrapper):
    """Reset to a random demo state with probability ``prob`` (the env must have ``set_state``)."""

    def __init__(self, env: gym.Env, states: np.ndarray, prob: float) -> None:
        super().__init__(env)
        if not 0.0 <= prob <= 1.0:
            raise ValueError(f"demo reset probability must be in [0, 1], got {prob}")
        if len(states) == 0:
            raise ValueError("no demo states to reset to")
        if not hasattr(env.unwrapped, "set_state"):
            raise ValueError(f"{env.unwrapped!r} has no set_state(), so it cannot start from demo states")
        self.states = np.asarray(states)
        self.prob = prob
        self._rng = np.random.default_rng()

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict]:
        """Reset the env; then, with probability ``prob``, jump to a demo state."""
        obs, info = self.env.reset(seed=seed, options=options)
        if seed is not None:
            self._rng = np.random.default_rng([seed, 1])
        if self._rng.random() < self.prob:
            state = self.states[self._rng.integers(len(self.states))]
            obs = self.env.unwrapped.set_state(state)
            info = {**info, "demo_reset": True}
        return obs, info
