"""Generate demonstration datasets with scripted operators (robomimic layout).

Profiles follow robomimic: ``ph`` is one proficient operator ("better"); ``mh`` is six operators,
two each "better", "okay" and "worse", with an equal share of the demos; ``better``, ``okay`` and
``worse`` are one operator of that skill.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from phirl.demos.hdf5 import ENV_TYPE_GYM, Demo, DemoDataset
from phirl.demos.operators.fastlift import SKILLS, FastLiftOperator
from phirl.tasks import FASTLIFT_ID
from phirl.tasks.fastlift import FastLiftEnv, obs_from_state, split_obs

PROFILES = ("ph", "mh", "better", "okay", "worse")


def operators_for_profile(profile: str) -> list[tuple[str, str]]:
    """``(operator id, skill)`` pairs for a profile, in the order demos are assigned."""
    if profile == "ph":
        return [("better_operator_1", "better")]
    if profile == "mh":
        return [(f"{skill}_operator_{i}", skill) for skill in ("better", "okay", "worse") for i in (1, 2)]
    if profile in SKILLS:
        return [(f"{profile}_operator_1", profile)]
    raise ValueError(f"unknown profile {profile!r}: use one of {PROFILES}")


def record_fastlift_demo(
    env: FastLiftEnv,
    operator: FastLiftOperator,
    seed: int,
    name: str,
    operator_id: str,
    full_horizon: bool = False,
) -> Demo:
    """Roll one operator episode out from ``reset(seed=seed)`` and record it.

    By default the demo stops once the operator is done (as robomimic's demos end shortly after
    success) or at its skill's ``max_steps``; with ``full_horizon`` it runs exactly the env's
    horizon, the operator holding the cube up once lifted (fixed-horizon demos, as imitation's
    AIRL requires).
    """
    env.reset(seed=seed)
    operator.reset()
    states, actions, rewards = [], [], []
    for _ in range(env.horizon if full_horizon else operator.skill.max_steps):
        state = env.get_state()
        action = operator.act(state)
        if operator.done and not full_horizon:
            break
        _, reward, _, _, _ = env.step(action)
        states.append(state)
        actions.append(action)
        rewards.append(reward)
    states_arr = np.asarray(states, dtype=np.float64)
    next_states = np.concatenate([states_arr[1:], env.get_state()[None]], axis=0)
    obs = np.stack([obs_from_state(s) for s in states_arr])
    next_obs = np.stack([obs_from_state(s) for s in next_states])
    dones = np.zeros(len(actions), dtype=np.int64)
    dones[-1] = 1  # robomimic marks the last step of every demo
    return Demo(
        name=name,
        states=states_arr,
        actions=np.asarray(actions, dtype=np.float64),
        rewards=np.asarray(rewards, dtype=np.float64),
        dones=dones,
        obs={k: v.astype(np.float64) for k, v in split_obs(obs).items()},
        next_obs={k: v.astype(np.float64) for k, v in split_obs(next_obs).items()},
        operator=operator_id,
    )


def generate_fastlift(
    profile: str,
    num: int,
    seed: int = 0,
    horizon: int = 100,
    on_demo: Callable[[int], None] | None = None,
    full_horizon: bool = False,
) -> DemoDataset:
    """Generate ``num`` FastLift demos with the operators of ``profile``.

    ``full_horizon`` makes every demo exactly ``horizon`` steps long (see
    :func:`record_fastlift_demo`).

    Demo ``i`` starts from ``reset(seed=seed + i)``; operator randomness is seeded from ``seed`` too,
    so the same arguments give the same file. ``on_demo`` is called after each demo (progress bars).
    """
    if num < 1:
        raise ValueError("num must be >= 1")
    ops = operators_for_profile(profile)
    env = FastLiftEnv(horizon=horizon)
    rng = np.random.default_rng(seed)
    operators = {oid: FastLiftOperator(SKILLS[skill], rng) for oid, skill in ops}
    demos: list[Demo] = []
    masks: dict[str, list[str]] = {}
    for i in range(num):
        oid, skill = ops[i * len(ops) // num]
        demo = record_fastlift_demo(
            env, operators[oid], seed=seed + i, name=f"demo_{i}", operator_id=oid, full_horizon=full_horizon
        )
        demos.append(demo)
        masks.setdefault(skill, []).append(demo.name)
        if len(ops) > 1:
            masks.setdefault(oid, []).append(demo.name)
        if on_demo is not None:
            on_demo(i)
    order = np.random.default_rng(seed + 1).permutation(num)
    n_valid = max(1, num // 10) if num >= 2 else 0
    masks["valid"] = [demos[j].name for j in sorted(order[:n_valid])]
    masks["train"] = [demos[j].name for j in sorted(order[n_valid:])]
    env_args = {
        "env_name": FASTLIFT_ID,
        "type": ENV_TYPE_GYM,
        "env_kwargs": {"horizon": horizon, "cube_range": env.cube_range},
    }
    return DemoDataset(env_args=env_args, demos=demos, masks=masks)


def demo_succeeded(demo: Demo) -> bool:
    """Whether a FastLift demo reached the task's success state."""
    from phirl.tasks.fastlift import SUCCESS_HEIGHT

    return bool(np.any(demo.states[:, 6] > SUCCESS_HEIGHT))
