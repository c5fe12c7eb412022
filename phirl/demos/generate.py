"""Generate demonstration datasets with scripted operators (robomimic layout).

Profiles follow robomimic: ``ph`` is one proficient operator ("better"); ``mh`` is six operators,
two each "better", "okay" and "worse", with an equal share of the demos; ``better``, ``okay`` and
``worse`` are one operator of that skill. Tasks: ``fastlift`` (numpy), ``lift`` and ``can``
(robosuite; needs the ``sim`` extra).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Protocol

import numpy as np

from phirl.demos.hdf5 import ENV_TYPE_GYM, Demo, DemoDataset
from phirl.demos.operators.fastlift import SKILLS, FastLiftOperator
from phirl.tasks import FASTLIFT_ID
from phirl.tasks.fastlift import FastLiftEnv, obs_from_state, split_obs

PROFILES = ("ph", "mh", "better", "okay", "worse")
#: Tasks the generator has operators for.
GENERATOR_TASKS = ("fastlift", "lift", "can")


def operators_for_profile(profile: str) -> list[tuple[str, str]]:
    """``(operator id, skill)`` pairs for a profile, in the order demos are assigned."""
    if profile == "ph":
        return [("better_operator_1", "better")]
    if profile == "mh":
        return [(f"{skill}_operator_{i}", skill) for skill in ("better", "okay", "worse") for i in (1, 2)]
    if profile in SKILLS:
        return [(f"{profile}_operator_1", profile)]
    raise ValueError(f"unknown profile {profile!r}: use one of {PROFILES}")


class FastLiftActor(Protocol):
    """What records a FastLift demo: a scripted operator or a policy (``phirl.demos.rl_expert``)."""

    @property
    def done(self) -> bool:
        """True once the actor considers its demo finished."""
        ...

    def reset(self) -> None:
        """Start a new demo."""

    def act(self, state: np.ndarray) -> np.ndarray:
        """The action for a FastLift state vector."""
        ...


def record_fastlift_demo(
    env: FastLiftEnv,
    operator: FastLiftActor,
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
    budget = env.horizon if full_horizon else operator.skill.max_steps  # type: ignore[attr-defined]
    for _ in range(budget):
        state = env.get_state()
        action = operator.act(state)
        if operator.done and not full_horizon:
            break
        _, reward, terminated, _, _ = env.step(action)
        states.append(state)
        actions.append(action)
        rewards.append(reward)
        if terminated:
            break
    states_arr = np.asarray(states, dtype=np.float64)
    all_states = np.concatenate([states_arr, env.get_state()[None]], axis=0)
    frames = split_obs(np.stack([obs_from_state(s) for s in all_states]))
    return Demo.from_episode(
        name, states_arr, actions, rewards, frames, operator=operator_id, reset_seed=seed
    )


def generate_fastlift(
    profile: str,
    num: int,
    seed: int = 0,
    horizon: int = 100,
    on_demo: Callable[[int], None] | None = None,
    full_horizon: bool = False,
    cube_range: float = 0.03,
    terminate_on_success: bool = False,
) -> DemoDataset:
    """Generate ``num`` FastLift demos with the operators of ``profile``.

    ``cube_range`` is the env's half-width of the cube's random start position (0: fixed).
    ``terminate_on_success`` records demos in (and names in ``env_args``) the env variant that
    terminates on success: each demo then ends on its first successful step.

    ``full_horizon`` makes every demo exactly ``horizon`` steps long (see
    :func:`record_fastlift_demo`).

    Demo ``i`` starts from ``reset(seed=seed + i)``; operator randomness is seeded from ``seed`` too,
    so the same arguments give the same file. ``on_demo`` is called after each demo (progress bars).
    """
    if num < 1:
        raise ValueError("num must be >= 1")
    ops = operators_for_profile(profile)
    env = FastLiftEnv(horizon=horizon, cube_range=cube_range, terminate_on_success=terminate_on_success)
    rng = np.random.default_rng(seed)
    operators = {oid: FastLiftOperator(SKILLS[skill], rng) for oid, skill in ops}
    demos: list[Demo] = []
    for i in range(num):
        oid, _skill = ops[i * len(ops) // num]
        demo = record_fastlift_demo(
            env, operators[oid], seed=seed + i, name=f"demo_{i}", operator_id=oid, full_horizon=full_horizon
        )
        demos.append(demo)
        if on_demo is not None:
            on_demo(i)
    env_kwargs: dict[str, Any] = {"horizon": horizon, "cube_range": env.cube_range}
    if terminate_on_success:
        env_kwargs["terminate_on_success"] = True
    env_args = {"env_name": FASTLIFT_ID, "type": ENV_TYPE_GYM, "env_kwargs": env_kwargs}
    return DemoDataset(env_args=env_args, demos=demos, masks=build_masks(demos, ops, seed))


def build_masks(demos: list[Demo], ops: list[tuple[str, str]], seed: int) -> dict[str, list[str]]:
    """Robomimic's filter masks: one per skill, one per operator (MH), and a seeded train/valid split."""
    skill_of = dict(ops)
    masks: dict[str, list[str]] = {}
    for demo in demos:
        oid = demo.operator or ""
        masks.setdefault(skill_of.get(oid, "unknown"), []).append(demo.name)
        if len(ops) > 1:
            masks.setdefault(oid, []).append(demo.name)
    num = len(demos)
    order = np.random.default_rng(seed + 1).permutation(num)
    n_valid = max(1, num // 10) if num >= 2 else 0
    masks["valid"] = [demos[j].name for j in sorted(order[:n_valid])]
    masks["train"] = [demos[j].name for j in sorted(order[n_valid:])]
    return masks


def record_robosuite_demo(env: Any, operator: Any, seed: int, name: str, operator_id: str) -> Demo:
    """Roll one robosuite operator episode out from ``reset(seed=seed)`` and record it.

    Observations are the env's :meth:`obs_dict` (every key robomimic stores), read from the
    simulator state before each action (``obs``) and after it (``next_obs``); ``states`` are
    MuJoCo's flattened states, so replaying them reproduces ``obs`` exactly.
    """
    env.reset(seed=seed)
    operator.reset()
    model_file = env.model_xml()
    states, actions, rewards, obs = [], [], [], []
    for _ in range(operator.max_steps(env)):
        state, ob = env.get_state(), env.obs_dict()
        action = operator.act(env)
        if operator.done:
            break
        _, reward, _, _, _ = env.step(action)
        states.append(state)
        obs.append(ob)
        actions.append(action)
        rewards.append(reward)
    obs.append(env.obs_dict())
    frames = {k: np.stack([o[k] for o in obs]) for k in sorted(obs[0])}
    return Demo.from_episode(
        name, states, actions, rewards, frames, operator=operator_id, model_file=model_file, reset_seed=seed
    )


def generate_robosuite(
    task: str,
    profile: str,
    num: int,
    seed: int = 0,
    horizon: int = 256,
    on_demo: Callable[[int], None] | None = None,
) -> DemoDataset:
    """Generate ``num`` demos of robosuite ``lift`` or ``can`` with the operators of ``profile``.

    Demo ``i`` starts from ``reset(seed=seed + i)``; the same arguments give the same file.
    ``horizon`` is the env's (stored in ``env_args``); a demo's length is its operator's budget.
    """
    from phirl.demos.operators.robosuite_ops import ARM_SKILLS, PickOperator
    from phirl.tasks.robosuite_tasks import LiftEnv, PickPlaceCanEnv

    if num < 1:
        raise ValueError("num must be >= 1")
    if task not in ("lift", "can"):
        raise ValueError(f"no robosuite operators for task {task!r}: use lift or can")
    ops = operators_for_profile(profile)
    env = (LiftEnv if task == "lift" else PickPlaceCanEnv)(horizon=horizon)
    try:
        rng = np.random.default_rng(seed)
        operators = {oid: PickOperator(ARM_SKILLS[skill], rng) for oid, skill in ops}
        demos = []
        for i in range(num):
            oid, _skill = ops[i * len(ops) // num]
            demos.append(
                record_robosuite_demo(env, operators[oid], seed=seed + i, name=f"demo_{i}", operator_id=oid)
            )
            if on_demo is not None:
                on_demo(i)
        env_args = env.env_args()
    finally:
        env.close()
    return DemoDataset(env_args=env_args, demos=demos, masks=build_masks(demos, ops, seed))


#: Scripted reward-hacking behaviours, by name, with the task each belongs to.
HACKING = {"lift-drop-loop": "lift", "touch-and-stay": "can"}


def generate_hacking(kind: str, num: int, seed: int = 0, horizon: int = 256) -> DemoDataset:
    """Record ``num`` scripted reward-hacking trajectories (see :data:`HACKING`), ``horizon`` long.

    They are for analysing learned rewards (what does a reward pay for looping or poking?), not
    for training; every trajectory's operator id is the behaviour's name.
    """
    from phirl.demos.operators.robosuite_ops import LiftDropLoopOperator, TouchAndStayOperator
    from phirl.tasks.robosuite_tasks import LiftEnv, PickPlaceCanEnv

    if kind not in HACKING:
        raise ValueError(f"unknown reward-hacking behaviour {kind!r}: use one of {sorted(HACKING)}")
    if num < 1:
        raise ValueError("num must be >= 1")
    rng = np.random.default_rng(seed)
    if kind == "lift-drop-loop":
        env: Any = LiftEnv(horizon=horizon)
        operator: Any = LiftDropLoopOperator(rng, steps=horizon)
    else:
        env = PickPlaceCanEnv(horizon=horizon)
        operator = TouchAndStayOperator(rng, steps=horizon)
    try:
        demos = [
            record_robosuite_demo(env, operator, seed=seed + i, name=f"demo_{i}", operator_id=kind)
            for i in range(num)
        ]
        env_args = env.env_args()
    finally:
        env.close()
    return DemoDataset(env_args=env_args, demos=demos, masks={kind: [d.name for d in demos]})


def generate(
    task: str,
    profile: str,
    num: int,
    seed: int = 0,
    horizon: int | None = None,
    on_demo: Callable[[int], None] | None = None,
    terminate_on_success: bool = False,
) -> DemoDataset:
    """Generate a dataset for any task in :data:`GENERATOR_TASKS` (default horizons 100 / 256).

    ``terminate_on_success`` (FastLift only) records demos in the env variant that ends episodes on
    success, and names that variant in the file's ``env_args`` so training uses it too.
    """
    if task == "fastlift":
        return generate_fastlift(
            profile,
            num,
            seed=seed,
            horizon=horizon or 100,
            on_demo=on_demo,
            terminate_on_success=terminate_on_success,
        )
    if terminate_on_success:
        raise ValueError("terminate_on_success is a FastLift option; robosuite tasks only truncate")
    if task in ("lift", "can"):
        return generate_robosuite(task, profile, num, seed=seed, horizon=horizon or 256, on_demo=on_demo)
    raise ValueError(f"no scripted operators for task {task!r}: use one of {GENERATOR_TASKS}")


def demo_succeeded(demo: Demo) -> bool:
    """Whether a FastLift demo reached the task's success state (its last next state included)."""
    from phirl.tasks.fastlift import SUCCESS_HEIGHT

    final = demo.next_obs.get("cube_pos")
    ended_lifted = final is not None and len(final) > 0 and float(final[-1, 2]) > SUCCESS_HEIGHT
    return ended_lifted or bool(np.any(demo.states[:, 6] > SUCCESS_HEIGHT))


def robosuite_demo_succeeded(env: Any, demo: Demo) -> bool:
    """Whether a robosuite demo's replayed states ever pass the env's success check."""
    from phirl.demos.replay import restore_scene

    restore_scene(env, demo)
    for state in demo.states:
        env.set_sim_state(state)  # the check needs kinematics, not observations
        if env.is_success():
            return True
    return False
