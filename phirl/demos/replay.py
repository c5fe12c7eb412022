"""Rebuild a dataset's env from ``env_args`` and replay stored simulator states.

robomimic files carry everything needed to restore a scene: ``env_args`` (env name and the kwargs
given to ``robosuite.make``), each demo's ``model_file`` (the MJCF it was recorded in) and
``states``. Replaying states recomputes observations, which checks a file (stored and recomputed
observations must agree), fills in observations for files stored without them, and lets the
privileged progress oracle label a demo.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from phirl.demos.hdf5 import ENV_TYPE_GYM, ENV_TYPE_ROBOSUITE, DatasetFormatError, Demo, DemoDataset


def env_for_dataset(dataset: DemoDataset, **overrides: Any) -> Any:
    """The (unwrapped) env a dataset was recorded in, built from its ``env_args``.

    Type 1 (robosuite) datasets get a :class:`~phirl.tasks.robosuite_tasks.RobosuiteTaskEnv`;
    type 2 datasets name a gymnasium env id. Unknown env names raise :class:`DatasetFormatError`.
    """
    args = dataset.env_args
    kwargs = {**dict(args.get("env_kwargs") or {}), **overrides}
    env_type = args.get("type")
    if env_type == ENV_TYPE_ROBOSUITE:
        from phirl.tasks.robosuite_tasks import ENV_CLASSES

        name = dataset.env_name
        if name not in ENV_CLASSES:
            raise DatasetFormatError(
                f"robosuite env {name!r} is not supported: use one of {sorted(ENV_CLASSES)}"
            )
        return ENV_CLASSES[name](**kwargs)
    if env_type == ENV_TYPE_GYM:
        import gymnasium as gym

        import phirl.tasks  # noqa: F401  (registers the phirl/* ids)

        if dataset.env_name not in gym.registry:
            raise DatasetFormatError(f"gymnasium env {dataset.env_name!r} is not registered")
        return gym.make(dataset.env_name, **kwargs).unwrapped
    raise DatasetFormatError(f"env_args type {env_type!r} is not supported (1 robosuite, 2 gymnasium)")


def restore_scene(env: Any, demo: Demo) -> str:
    """Put ``env`` into the scene of ``demo`` at its first state; returns which scene was used.

    ``"model_file"``: the demo's own MJCF. ``"own"``: robosuite could not load that MJCF (files
    recorded with another robosuite version name bodies and sites differently), so the states are
    replayed in the scene this env builds itself, which works when both scenes have the same
    joints (same state size). Otherwise :class:`DatasetFormatError` explains.
    """
    from phirl.tasks.robosuite_tasks import SceneLoadError

    try:
        env.reset_to(demo.states[0], demo.model_file or None)
        return "model_file" if demo.model_file else "own"
    except SceneLoadError as exc:
        own = env.get_state().shape[0]
        if demo.states.shape[1] != own:
            raise DatasetFormatError(
                f"{demo.name}: robosuite cannot load its model_file ({exc}) and its states have "
                f"{demo.states.shape[1]} values where this env's scene has {own}"
            ) from exc
        env.restore_own_scene(demo.states[0])
        return "own"


def replay_observations(env: Any, demo: Demo) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """``(obs, next_obs)`` recomputed from a demo's states (robosuite envs).

    ``next_obs[t]`` is ``obs[t + 1]``; the last one comes from the state after the last action,
    which robomimic does not store, so it is re-simulated by taking the last action from the last
    state (as robomimic's own ``dataset_states_to_obs`` does).
    """
    restore_scene(env, demo)
    frames = []
    for state in demo.states:
        env.set_state(state)
        frames.append(env.obs_dict())
    env.set_state(demo.states[-1])
    env.step(demo.actions[-1])
    frames.append(env.obs_dict())
    keys = sorted(frames[0])
    obs = {k: np.stack([f[k] for f in frames[:-1]]) for k in keys}
    next_obs = {k: np.stack([f[k] for f in frames[1:]]) for k in keys}
    return obs, next_obs


@dataclass
class ReplayReport:
    """How well recomputed observations match stored ones."""

    demos: int
    #: Largest absolute difference per observation key, over every checked demo and frame.
    max_abs_diff: dict[str, float]
    #: Keys stored in the file that the env does not produce (not compared).
    unmatched_keys: list[str]
    #: How many demos were replayed in their own ``model_file`` scene and how many in the env's.
    scenes: dict[str, int] = field(default_factory=dict)

    @property
    def worst(self) -> float:
        """The largest difference over all keys."""
        return max(self.max_abs_diff.values(), default=0.0)


def check_replay(env: Any, demos: Iterable[Demo]) -> ReplayReport:
    """Replay states and compare recomputed ``obs`` with the stored ones.

    The last ``next_obs`` is not compared: it follows from the simulator's dynamics, not from a
    stored state.
    """
    diffs: dict[str, float] = {}
    unmatched: set[str] = set()
    scenes = {"model_file": 0, "own": 0}
    count = 0
    for demo in demos:
        if not demo.obs:
            continue
        scenes[restore_scene(env, demo)] += 1
        for t, state in enumerate(demo.states):
            env.set_state(state)
            frame = env.obs_dict()
            for key, stored in demo.obs.items():
                if key not in frame:
                    unmatched.add(key)
                    continue
                d = float(np.max(np.abs(np.ravel(stored[t]) - np.ravel(frame[key]))))
                diffs[key] = max(diffs.get(key, 0.0), d)
        count += 1
    return ReplayReport(count, diffs, sorted(unmatched), scenes)


def progress_oracle(env: Any, demo: Demo) -> Callable[[np.ndarray], float]:
    """A ``state -> progress`` function for one robosuite demo (restores its scene first)."""
    restore_scene(env, demo)
    return env.progress_of_state
