"""PPO rollouts collected inside the env processes, optionally one policy update behind.

SB3's ``collect_rollouts`` runs the policy in the main process at every vector step: the env
processes wait while it computes, it waits while they step, and a round's PPO update, reward
learner steps and relabelling leave them idle. :class:`WorkerCollector` instead sends each env
process of a :class:`~phirl.common.vec_env.GroupedSubprocVecEnv` the policy's weights once a
round; the process steps its envs for a whole rollout on its own, sampling actions from a NumPy
copy of the policy (:class:`NumpyPolicy`: SB3's ``MlpPolicy`` with a diagonal Gaussian, the same
forward pass in float32), and sends back the rollout in one message.

With ``lag=1`` (asynchronous collection) the next rollout is sent off before the current one is
learned from, so the env processes step while the main process updates: the rollout a round
learns from was collected by the policy of one update before (PPO's importance ratio and clipping
see the true behaviour log-probabilities, which the rollout carries; GAE uses the collecting
policy's values, bootstrapped at the rollout's end by the newer policy's value). ``lag=0`` keeps
SB3's order: collect with the current policy, then update.

What a rollout fills is what SB3's ``collect_rollouts`` fills: the rollout buffer (observations,
unclipped actions, rewards with the time-limit bootstrap ``gamma * V(terminal observation)``,
episode starts, values, log-probabilities), ``num_timesteps``, ``_last_obs`` and
``_last_episode_starts``; plus the recorder's transitions ``(s, a, s', terminated)`` with the
env rewards, and the finished episodes' returns and successes.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from phirl.common.types import Transitions

LOG_2PI = float(np.log(2.0 * np.pi))


class NumpyPolicy:
    """SB3's ``MlpPolicy`` (tanh MLPs for policy and value, Gaussian actions) in NumPy, float32.

    ``params``: :func:`policy_params` of an SB3 ``ActorCriticPolicy``.
    """

    def __init__(self, params: dict[str, np.ndarray]) -> None:
        self.pi = self._layers(params, "mlp_extractor.policy_net.")
        self.vf = self._layers(params, "mlp_extractor.value_net.")
        self.action_w, self.action_b = params["action_net.weight"], params["action_net.bias"]
        self.value_w, self.value_b = params["value_net.weight"], params["value_net.bias"]
        self.log_std = params["log_std"]
        self.std = np.exp(self.log_std)

    @staticmethod
    def random_params(
        obs_dim: int, act_dim: int, seed: int = 0, scale: float = 0.5, hidden: int = 64
    ) -> dict[str, np.ndarray]:
        """Random but fixed weights in SB3's ``MlpPolicy`` layout, two tanh layers of ``hidden``.

        For tests and benchmarks that need a policy without training one.
        """
        rng = np.random.default_rng(seed)
        shapes = {
            "mlp_extractor.policy_net.0": (hidden, obs_dim),
            "mlp_extractor.policy_net.2": (hidden, hidden),
            "mlp_extractor.value_net.0": (hidden, obs_dim),
            "mlp_extractor.value_net.2": (hidden, hidden),
            "action_net": (act_dim, hidden),
            "value_net": (1, hidden),
        }
        params = {}
        for name, shape in shapes.items():
            params[f"{name}.weight"] = rng.normal(0, scale, shape).astype(np.float32)
            params[f"{name}.bias"] = rng.normal(0, scale / 5, shape[0]).astype(np.float32)
        params["log_std"] = np.full(act_dim, -0.5, dtype=np.float32)
        return params

    @staticmethod
    def _layers(params: dict[str, np.ndarray], prefix: str) -> list[tuple[np.ndarray, np.ndarray]]:
        indices = sorted({int(k[len(prefix) :].split(".")[0]) for k in params if k.startswith(prefix)})
        return [(params[f"{prefix}{i}.weight"], params[f"{prefix}{i}.bias"]) for i in indices]

    @staticmethod
    def _mlp(layers: list[tuple[np.ndarray, np.ndarray]], x: np.ndarray) -> np.ndarray:
        for weight, bias in layers:
            x = np.tanh(x @ weight.T + bias)
        return x

    def mean(self, obs: np.ndarray) -> np.ndarray:
        """The Gaussian's mean: the deterministic action, before clipping."""
        return self._mlp(self.pi, obs) @ self.action_w.T + self.action_b

    def value(self, obs: np.ndarray) -> np.ndarray:
        """V(obs), shape ``(n,)``."""
        return (self._mlp(self.vf, obs) @ self.value_w.T + self.value_b)[:, 0]

    def sample(
        self, obs: np.ndarray, rng: np.random.Generator | Sequence[np.random.Generator]
    ) -> tuple[np.ndarray, np.ndarray]:
        """Actions drawn from the policy and their log-probabilities (summed over dimensions).

        ``rng``: one generator for all rows, or one per row (each env its own noise stream).
        """
        mean = self.mean(obs)
        if isinstance(rng, np.random.Generator):
            noise = rng.standard_normal(mean.shape).astype(np.float32)
        else:
            noise = np.stack([r.standard_normal(mean.shape[1]) for r in rng]).astype(np.float32)
        actions = mean + self.std * noise
        log_prob = (-0.5 * noise.astype(np.float64) ** 2 - self.log_std - 0.5 * LOG_2PI).sum(axis=1)
        return actions.astype(np.float32), log_prob.astype(np.float32)


def policy_params(policy: Any) -> dict[str, np.ndarray]:
    """The weights :class:`NumpyPolicy` needs, as float32 arrays, from an SB3 ``ActorCriticPolicy``."""
    return {k: v.detach().cpu().numpy().astype(np.float32) for k, v in policy.state_dict().items()}


def supports(model: Any) -> str | None:
    """Why ``model`` (an SB3 PPO) cannot collect in the env processes, or None when it can."""
    from gymnasium import spaces
    from stable_baselines3.common.torch_layers import FlattenExtractor

    policy = model.policy
    if not isinstance(model.action_space, spaces.Box):
        return "a non-Box action space"
    if model.use_sde:
        return "gSDE exploration"
    if policy.squash_output:
        return "squashed actions"
    if not isinstance(policy.features_extractor, FlattenExtractor) or not policy.share_features_extractor:
        return "a features extractor other than SB3's shared flatten"
    if policy.normalize_images and len(model.observation_space.shape) != 1:
        return "image observations"
    import torch

    for module in (policy.mlp_extractor.policy_net, policy.mlp_extractor.value_net):
        for layer in module:
            if not isinstance(layer, torch.nn.Linear | torch.nn.Tanh):
                return f"a {type(layer).__name__} layer (the NumPy policy knows Linear and Tanh)"
    return None


def rollout(
    envs: list[Any],
    state: dict[str, Any],
    params: dict[str, np.ndarray],
    n_steps: int,
    seeds: Sequence[Any],
    gamma: float,
) -> dict[str, Any]:
    """``n_steps`` steps of each env in ``envs`` (one env process's share), as the worker runs them.

    ``state`` holds the envs' last observations (``obs``, ``(k, obs_dim)``), episode-start flags
    (``starts``) and running episode returns (``returns``) across calls; the envs auto-reset at an
    episode's end as in a vec env. ``seeds``: one per env, seeding its action noise.
    """
    policy = NumpyPolicy(params)
    rng = [np.random.default_rng(seed) for seed in seeds]
    k = len(envs)
    obs = state["obs"]
    low, high = envs[0].action_space.low, envs[0].action_space.high
    out_obs = np.empty((n_steps, k, obs.shape[1]), dtype=np.float32)
    out_next = np.empty_like(out_obs)
    out_actions = np.empty((n_steps, k, low.shape[0]), dtype=np.float32)
    rewards = np.empty((n_steps, k))
    bootstrap = np.zeros((n_steps, k))
    starts = np.empty((n_steps, k), dtype=np.float32)
    values = np.empty((n_steps, k), dtype=np.float32)
    log_probs = np.empty((n_steps, k), dtype=np.float32)
    terminated = np.zeros((n_steps, k), dtype=np.float32)
    episodes: list[tuple[int, int, float, bool]] = []  # (step, env in this process, return, success)
    for t in range(n_steps):
        out_obs[t] = obs
        starts[t] = state["starts"]
        # One env's row at a time: a float32 product's rounding depends on the batch's shape, and
        # each env's numbers must not depend on which envs share its process.
        actions = np.empty((k, low.shape[0]), dtype=np.float32)
        for i in range(k):
            row = obs[i : i + 1]
            actions[i : i + 1], log_probs[t, i : i + 1] = policy.sample(row, rng[i : i + 1])
            values[t, i] = policy.value(row)[0]
        out_actions[t] = actions
        clipped = np.clip(actions, low, high)
        new_obs = np.empty_like(obs)
        done_now = np.zeros(k, dtype=np.float32)
        for i, env in enumerate(envs):
            o, r, term, trunc, info = env.step(clipped[i])
            rewards[t, i] = r
            out_next[t, i] = o
            state["returns"][i] += r
            if term or trunc:
                terminated[t, i] = 1.0 if term else 0.0
                if trunc and not term:
                    bootstrap[t, i] = gamma * float(policy.value(np.asarray(o, dtype=np.float32)[None])[0])
                episodes.append((t, i, float(state["returns"][i]), bool(info.get("is_success", False))))
                state["returns"][i] = 0.0
                o, _ = env.reset()
                done_now[i] = 1.0
            new_obs[i] = o
        obs = new_obs
        state["starts"] = done_now
    state["obs"] = obs
    return {
        "obs": out_obs,
        "next_obs": out_next,
        "actions": out_actions,
        "rewards": rewards,
        "bootstrap": bootstrap,
        "starts": starts,
        "values": values,
        "log_probs": log_probs,
        "terminated": terminated,
        "last_obs": obs.copy(),
        "last_starts": state["starts"].copy(),
        "episodes": episodes,
    }


@dataclass
class Collected:
    """One round's rollout from every env, in env order: what the trainer learns from."""

    #: ``(s, a, s', terminated)`` and env rewards, flattened step-major (the recorder's layout).
    transitions: Transitions
    #: Env rewards, ``(n_steps, n_envs)``.
    env_rewards: np.ndarray
    #: Finished episodes' env returns and successes.
    episode_returns: list[float]
    episode_successes: list[bool]


class WorkerCollector:
    """Collects PPO rollouts in a grouped subprocess vec env's processes (see the module docstring).

    ``lag``: 0 collects each round with the current policy (SB3's order); 1 starts the next
    round's collection before the current round is learned from.
    """

    def __init__(self, venv: Any, model: Any, n_steps: int, seed: int, lag: int = 1) -> None:
        if lag not in (0, 1):
            raise ValueError(f"lag must be 0 or 1, got {lag}")
        self.venv = venv
        self.model = model
        self.n_steps = n_steps
        self.seed = seed
        self.lag = lag
        self._round = 0
        self._in_flight = False
        self._pending: list[dict[str, Any]] | None = None

    def start(self, model: Any, round_index: int) -> None:
        """Collect for ``model`` from round ``round_index`` on.

        ``model``: the run's PPO (a loaded checkpoint replaces it); a resumed run's noise streams
        continue from its round instead of repeating.
        """
        self.close()
        self.model = model
        self._round = round_index

    def _send(self) -> None:
        params = policy_params(self.model.policy)
        self._in_flight = True
        self._round += 1
        self.venv.rollout_async(params, self.n_steps, (self.seed, self._round), self.model.gamma)

    def collect(self, more: bool) -> Collected:
        """The round's rollout, written into the model's rollout buffer.

        Returns and advantages are left to the caller, who relabels the rewards first. ``more``:
        whether another round follows (with ``lag=1`` its collection starts before this returns).
        """
        if self._pending is not None:
            parts, self._pending = self._pending, None
        else:
            if not self._in_flight:
                self._send()
            self._in_flight = False  # received or broken: nothing to wait for afterwards
            parts = self.venv.rollout_wait()
        if self.lag == 1 and more:
            self._send()
        return self._fill(parts)

    def drain(self) -> None:
        """Receive a rollout still under way and keep it for the next :meth:`collect`.

        The env processes can then take other commands (evaluation episodes) meanwhile.
        """
        if self._in_flight:
            self._in_flight = False
            self._pending = self.venv.rollout_wait()

    def close(self) -> None:
        """Wait for a collection still under way and drop it."""
        self.drain()
        self._pending = None

    def _fill(self, parts: list[dict[str, Any]]) -> Collected:
        def cat(key: str) -> np.ndarray:
            return np.concatenate([p[key] for p in parts], axis=1)

        obs, next_obs, actions = cat("obs"), cat("next_obs"), cat("actions")
        rewards, bootstrap = cat("rewards"), cat("bootstrap")
        model = self.model
        buf = model.rollout_buffer
        buf.reset()
        n = self.n_steps
        buf.observations[:n] = obs.reshape(buf.observations[:n].shape)
        buf.actions[:n] = actions.reshape(buf.actions[:n].shape)
        buf.rewards[:n] = (rewards + bootstrap).astype(np.float32)
        buf.episode_starts[:n] = cat("starts")
        buf.values[:n] = cat("values")
        buf.log_probs[:n] = cat("log_probs")
        buf.pos = n
        buf.full = n == buf.buffer_size
        model.num_timesteps += n * obs.shape[1]
        model._last_obs = np.concatenate([p["last_obs"] for p in parts])
        model._last_episode_starts = np.concatenate([p["last_starts"] for p in parts])
        flat = Transitions(
            obs.reshape(-1, obs.shape[-1]),
            actions.clip(model.action_space.low, model.action_space.high).reshape(-1, actions.shape[-1]),
            next_obs.reshape(-1, next_obs.shape[-1]),
            cat("terminated").reshape(-1),
            rewards.reshape(-1).astype(np.float64),
        )
        # In step order, then env order, as a vec env's recorder lists them (whatever the grouping).
        offsets = np.cumsum([0] + [p["obs"].shape[1] for p in parts])
        episodes = sorted(
            (t, offsets[g] + i, r, s) for g, p in enumerate(parts) for t, i, r, s in p["episodes"]
        )
        return Collected(flat, rewards, [e[2] for e in episodes], [e[3] for e in episodes])
