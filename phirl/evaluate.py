"""Evaluation: a deterministic policy on a separate env, seeds 1..N, env return and success."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass

import gymnasium as gym
import numpy as np
from scipy import stats


@dataclass
class EvalResult:
    """Per-episode env returns and successes, with their summaries."""

    returns: list[float]
    successes: list[bool]

    @property
    def mean_return(self) -> float:
        """Mean env return."""
        return float(np.mean(self.returns))

    @property
    def std_return(self) -> float:
        """Population std of the env return (as numpy's default)."""
        return float(np.std(self.returns))

    @property
    def success_rate(self) -> float:
        """Fraction of episodes in which the env's success check held at some step."""
        return float(np.mean(self.successes))

    def summary(self) -> dict[str, float | int]:
        """Mean, std, success rate and episode count."""
        return {
            "eval_return": self.mean_return,
            "eval_return_std": self.std_return,
            "eval_success": self.success_rate,
            "eval_episodes": len(self.returns),
        }

    def to_dict(self) -> dict[str, object]:
        """Everything, for JSON."""
        return {**asdict(self), **self.summary()}


Policy = Callable[[np.ndarray], np.ndarray]


def evaluate(env: gym.Env, policy: Policy, seeds: Sequence[int]) -> EvalResult:
    """Run one episode per seed (``reset(seed=s)``) and record return and success.

    An episode succeeds if ``info["is_success"]`` was true at any step, robomimic's rollout
    convention (it stops a rollout at the first success); the return still runs to the horizon, as
    the paper reports it.
    """
    returns, successes = [], []
    for seed in seeds:
        obs, _ = env.reset(seed=int(seed))
        total, done, ever = 0.0, False, False
        while not done:
            obs, reward, terminated, truncated, info = env.step(policy(obs))
            total += float(reward)
            ever = ever or bool(info.get("is_success", False))
            done = terminated or truncated
        returns.append(total)
        successes.append(ever)
    return EvalResult(returns, successes)


def welch_t_test(a: Sequence[float], b: Sequence[float]) -> tuple[float, float]:
    """Welch's t statistic and two-sided p-value for ``mean(a) != mean(b)``."""
    res = stats.ttest_ind(np.asarray(a, dtype=float), np.asarray(b, dtype=float), equal_var=False)
    return float(res.statistic), float(res.pvalue)
