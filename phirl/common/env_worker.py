"""The env processes' side of :mod:`phirl.common.vec_env`: no torch, no stable-baselines3.

Each process of a grouped vec env or an episode pool imports this module, its envs' own modules
and NumPy; importing torch there (SB3's ``vec_env`` package does) would cost about 180 MB of
resident memory per process for nothing. Env constructors arrive cloudpickled (:class:`Pickled`);
gymnasium envs need no patching, and an old gym env is patched with SB3's ``_patch_env``
(imported only then).
"""

from __future__ import annotations

import contextlib
import ctypes
import sys
from typing import Any

import gymnasium as gym
import numpy as np


class Pickled:
    """A value sent to an env process with cloudpickle (lambdas, partials of local functions).

    SB3's ``CloudpickleWrapper``, without importing SB3 (and torch) where it is unpickled.
    """

    def __init__(self, var: Any) -> None:
        self.var = var

    def __getstate__(self) -> bytes:
        import cloudpickle

        return cloudpickle.dumps(self.var)

    def __setstate__(self, state: bytes) -> None:
        import pickle

        self.var = pickle.loads(state)


def seeded_env(make: Any, action_seed: int | None) -> gym.Env:
    """``make()`` with its action space seeded (as SB3's ``make_vec_env`` seeds env ``i``)."""
    env = make()
    if action_seed is not None:
        env.action_space.seed(action_seed)
    return env


class EnvBuildError(Exception):
    """An env process could not build its envs; the message says why."""


def _patch_env(env: Any) -> gym.Env:
    if isinstance(env, gym.Env):
        return env
    from stable_baselines3.common.vec_env.patch_gym import _patch_env as patch

    return patch(env)


def _is_wrapped(env: gym.Env, wrapper_class: type) -> bool:
    """SB3's ``is_wrapped``: whether ``wrapper_class`` is among the env's wrappers."""
    current = env
    while isinstance(current, gym.Wrapper):
        if isinstance(current, wrapper_class):
            return True
        current = current.env
    return False


def trim_heap() -> None:
    """Free what building envs leaves behind: MuJoCo's asset cache and unused heap.

    Building a robosuite env compiles MJCF twice and decodes meshes; MuJoCo keeps the decoded
    assets in a process-wide cache (about 100 MB for Lift; it speeds up building the next env
    of the same scene) and glibc keeps the freed memory resident (about 130 MB). Called once a
    process has built its envs. ``malloc_trim`` is glibc's; elsewhere only the cache is cleared.
    """
    mujoco = sys.modules.get("mujoco")
    if mujoco is not None and hasattr(mujoco, "mj_clearCache"):
        mujoco.mj_clearCache(mujoco.mj_getCache())
    with contextlib.suppress(OSError, AttributeError):
        ctypes.CDLL("libc.so.6").malloc_trim(0)


def local_episode(env: Any, params: dict[str, np.ndarray], seed: int) -> tuple[float, bool]:
    """One seeded evaluation episode played here by the policy's deterministic action.

    ``params``: :func:`phirl.common.collector.policy_params` of the policy; its NumPy copy
    (:class:`~phirl.common.collector.NumpyPolicy`) acts, as SB3's ``predict(deterministic=True)``
    does: the Gaussian's mean, clipped to the action space. Returns ``(return, ever succeeded)``.
    """
    from phirl.common.collector import NumpyPolicy

    policy = NumpyPolicy(params)
    low, high = env.action_space.low, env.action_space.high
    obs, _info = env.reset(seed=seed)
    total, ever, done = 0.0, False, False
    while not done:
        action = np.clip(policy.mean(np.asarray(obs, dtype=np.float32)[None])[0], low, high)
        obs, reward, terminated, truncated, info = env.step(action)
        total += float(reward)
        ever = ever or bool(info.get("is_success", False))
        done = terminated or truncated
    return total, ever


def _episode_command(env: Any, cmd: str, data: Any) -> Any:
    """An evaluation episode's command, as an episode pool sends it.

    ``reset`` (seed -> obs), ``step`` (action -> obs, reward, ends, success) or a whole
    ``episode`` ((policy params, seed) -> return, success: :func:`local_episode`).
    """
    if env is None:
        raise RuntimeError("no evaluation env in this process (send 'eval_env' first)")
    if cmd == "episode":
        params, seed = data
        return local_episode(env, params, seed)
    if cmd == "reset":
        obs, _info = env.reset(seed=data)
        return obs
    obs, reward, terminated, truncated, info = env.step(data)
    return obs, float(reward), bool(terminated), bool(truncated), bool(info.get("is_success", False))


def episode_worker(remote: Any, parent_remote: Any, env_fn: Any) -> None:
    """An :class:`~phirl.common.vec_env.EpisodePool` process of its own: one env, whole episodes."""
    parent_remote.close()
    env = env_fn.var()
    trim_heap()
    while True:
        try:
            cmd, data = remote.recv()
        except (EOFError, KeyboardInterrupt):
            break
        if cmd in ("reset", "step", "episode"):
            remote.send(_episode_command(env, cmd, data))
        elif cmd == "close":
            env.close()
            remote.close()
            break
        else:
            raise NotImplementedError(f"{cmd!r} is not a command of the episode worker")


def vec_worker(remote: Any, parent_remote: Any, env_fns: Any) -> None:
    """A :class:`~phirl.common.vec_env.GroupedSubprocVecEnv` process: its envs, stepped in turn.

    Commands as SB3's ``SubprocVecEnv`` worker's, plus ``rollout`` (a whole PPO rollout with a
    NumPy copy of the policy, :func:`phirl.common.collector.rollout`) and ``eval_env`` /
    ``eval_reset`` / ``eval_step`` / ``eval_episode`` / ``eval_close`` (an evaluation env of its
    own, for :class:`~phirl.common.vec_env.EpisodePool`).
    """
    from phirl.common.collector import rollout

    parent_remote.close()
    try:
        envs = [_patch_env(fn()) for fn in env_fns.var]
    except Exception as exc:  # say why to the main process instead of dying silently
        remote.recv()
        remote.send(EnvBuildError(f"{type(exc).__name__}: {exc}"))
        remote.close()
        return
    trim_heap()
    eval_env: Any = None  # an evaluation env of this process ("eval_*" commands, EpisodePool)
    # Each env's last observation, whether it starts an episode, its return so far: where a
    # rollout in this process (``rollout`` command) continues from.
    state: dict[str, Any] = {"obs": None, "starts": np.ones(len(envs), dtype=np.float32)}
    state["returns"] = np.zeros(len(envs))
    while True:
        try:
            cmd, data = remote.recv()
        except (EOFError, KeyboardInterrupt):
            break
        if cmd == "step":
            out = []
            for i, (env, action) in enumerate(zip(envs, data, strict=True)):
                obs, reward, terminated, truncated, info = env.step(action)
                done = terminated or truncated
                info["TimeLimit.truncated"] = truncated and not terminated
                reset_info: dict[str, Any] = {}
                state["returns"][i] += reward
                if done:
                    info["terminal_observation"] = obs
                    obs, reset_info = env.reset()
                    state["returns"][i] = 0.0
                out.append((obs, reward, done, info, reset_info))
                state["starts"][i] = float(done)
            state["obs"] = np.stack([np.asarray(o, dtype=np.float32) for o, *_ in out])
            remote.send(out)
        elif cmd == "reset":
            out = []
            for env, (seed, options) in zip(envs, data, strict=True):
                out.append(env.reset(seed=seed, **({"options": options} if options else {})))
            state["obs"] = np.stack([np.asarray(o, dtype=np.float32) for o, _ in out])
            state["starts"][:] = 1.0
            state["returns"][:] = 0.0
            remote.send(out)
        elif cmd == "rollout":
            params, n_steps, seed, gamma = data
            remote.send(rollout(envs, state, params, n_steps, seed, gamma))
        elif cmd == "eval_env":
            if eval_env is not None:
                eval_env.close()
            eval_env = data.var()
            trim_heap()
            remote.send(True)
        elif cmd in ("eval_reset", "eval_step", "eval_episode"):
            remote.send(_episode_command(eval_env, cmd[5:], data))
        elif cmd == "eval_close":
            if eval_env is not None:
                eval_env.close()
                eval_env = None
            remote.send(True)
        elif cmd == "close":
            for env in envs:
                env.close()
            remote.close()
            break
        elif cmd == "get_spaces":
            remote.send((envs[0].observation_space, envs[0].action_space))
        elif cmd == "env_method":
            name, args, kwargs, local = data
            remote.send([envs[i].get_wrapper_attr(name)(*args, **kwargs) for i in local])
        elif cmd == "get_attr":
            name, local = data
            remote.send([envs[i].get_wrapper_attr(name) for i in local])
        elif cmd == "has_attr":
            try:
                for env in envs:
                    env.get_wrapper_attr(data)
                remote.send(True)
            except AttributeError:
                remote.send(False)
        elif cmd == "set_attr":
            name, value, local = data
            remote.send([setattr(envs[i], name, value) for i in local])
        elif cmd == "is_wrapped":
            cls, local = data
            remote.send([_is_wrapped(envs[i], cls) for i in local])
        elif cmd == "render":
            remote.send([env.render() for env in envs])
        else:
            raise NotImplementedError(f"{cmd!r} is not a command of the grouped env worker")
