"""Where a fast robosuite step's time goes, part by part, against raw physics (issue 15).

    MUJOCO_GL=egl python bench/step_breakdown.py [--task lift|can] [--steps 2000]

One process, one env as training builds it (``phirl.tasks.make_env``, the fast path), uniform
random actions, resetting at the horizon. Each part of a step is timed with ``perf_counter``
around it (the wrappers add about a microsecond a call):

- **kernel substeps**: the compiled loop of physics substeps with the arm's OSC torques;
- **first substep's step1**: MuJoCo's ``mj_step1`` before the policy substep reads the state;
- **policy substep**: the arm's goal from the action and the gripper's command;
- **reward**: robosuite's ``_post_action`` (its ``reward()``: grasp and distance checks);
- **forward after step**: the ``mj_forward`` that makes the observation a function of the state;
- **observation**, **is_success**; **rest**: the wrapper, clipping, the random actions, resets.

Then raw physics on the same simulator (25 x ``mj_step``) for as many steps, twice: with the last
step's torques held (the arm keeps moving) and with zero control after a reset (what
``bench/env_speed.py`` and the physics limit use: the arm sags onto the table, and its contacts
cost more); and the worker collector's NumPy policy (sample and value of one row). Writes
``bench/out/step_breakdown_<task>.json`` and prints microseconds and shares per part.
"""

from __future__ import annotations

import argparse
import collections
import json
import time
from pathlib import Path
from typing import Any

import numpy as np

OUT = Path(__file__).resolve().parent / "out"


def _timed(obj: Any, name: str, key: str, acc: collections.Counter[str]) -> None:
    """Replace ``obj.name`` by a wrapper that adds its wall time to ``acc[key]``."""
    fn = getattr(obj, name)

    def wrapper(*args: Any, **kwargs: Any) -> Any:
        t0 = time.perf_counter()
        try:
            return fn(*args, **kwargs)
        finally:
            acc[key] += time.perf_counter() - t0

    setattr(obj, name, wrapper)


def _numpy_policy_us(obs_dim: int, act_dim: int, calls: int = 5000) -> float:
    """What the worker collector adds per env step: the NumPy policy's sample and value on a row."""
    from phirl.common.collector import NumpyPolicy

    rng = np.random.default_rng(0)
    params = NumpyPolicy.random_params(obs_dim, act_dim, scale=0.3)
    policy = NumpyPolicy(params)
    row = rng.normal(size=(1, obs_dim)).astype(np.float32)
    noise = [np.random.default_rng(1)]
    t0 = time.perf_counter()
    for _ in range(calls):
        policy.sample(row, noise)
        policy.value(row)
    return (time.perf_counter() - t0) / calls * 1e6


def breakdown(task: str, steps: int, compiled: bool = True) -> dict[str, Any]:
    """Per-part seconds of ``steps`` fast steps, and raw physics for as many.

    ``compiled=False``: the env without session 15's compiled parts (robosuite's goal and gripper
    code, reward, a full forward pass and the fast observer), as before.
    """
    import mujoco

    from phirl.tasks import make_env

    env = make_env(task, compiled=compiled)
    outer = env.unwrapped
    fast, inner = outer._fast, outer._env
    if fast is None:
        raise SystemExit(f"the fast path is off for {task}")
    acc: collections.Counter[str] = collections.Counter()
    kernel = outer._kernel
    if kernel is not None:
        _timed(kernel, "reward", "reward (compiled)", acc)
        _timed(kernel, "observe", "observation and is_success (compiled)", acc)
        _timed(kernel, "after_physics", "after physics", acc)
    _timed(fast, "_run_substeps", "kernel substeps", acc)
    _timed(outer, "_kinematics", "mj_kinematics after step", acc)
    _timed(inner.sim, "step1", "first substep's step1", acc)
    _timed(fast, "_policy_substep", "policy substep (goal, gripper)", acc)
    _timed(inner, "_post_action", "reward", acc)
    _timed(inner.sim, "forward", "forward after step", acc)
    _timed(outer, "_flat_obs", "observation", acc)
    _timed(outer, "is_success", "is_success", acc)
    rng = np.random.default_rng(0)
    env.reset(seed=0)
    for _ in range(20):  # compiled code loads, caches warm
        env.step(rng.uniform(-1, 1, 7))
    acc.clear()
    t0 = time.perf_counter()
    for _ in range(steps):
        _, _, terminated, truncated, _ = env.step(rng.uniform(-1, 1, 7))
        if terminated or truncated:
            env.reset()
    total = time.perf_counter() - t0
    model, data = inner.sim.model._model, inner.sim.data._data
    substeps = round(inner.control_timestep / inner.model_timestep)

    def raw_physics() -> float:
        t0 = time.perf_counter()
        for _ in range(steps):
            for _ in range(substeps):
                mujoco.mj_step(model, data)
        return time.perf_counter() - t0

    held = raw_physics()  # the last step's torques held: the arm keeps moving
    env.reset(seed=0)
    data.ctrl[:] = 0.0
    raw = raw_physics()  # zero control after a reset, as bench/env_speed.py: the arm sags
    policy_us = _numpy_policy_us(int(outer.observation_space.shape[0]), int(outer.action_space.shape[0]))
    env.close()
    if kernel is not None:  # what after_physics spends beside the two compiled calls
        acc["mj_kinematics after step"] = (
            acc.pop("after physics") - acc["reward (compiled)"] - acc["observation and is_success (compiled)"]
        )
    parts = {k: v / steps * 1e6 for k, v in acc.most_common()}
    parts["rest (wrapper, clip, actions, resets)"] = (total - sum(acc.values())) / steps * 1e6
    return {
        "task": task,
        "compiled": compiled,
        "compiled_task_kernel": kernel is not None,
        "steps": steps,
        "step_us": total / steps * 1e6,
        "raw_physics_us": raw / steps * 1e6,
        "raw_over_step": raw / total,
        "raw_physics_torques_held_us": held / steps * 1e6,
        "numpy_policy_us_per_env_step": policy_us,
        "parts_us": {k: round(v, 1) for k, v in parts.items()},
    }


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--task", default="lift", choices=["lift", "can"])
    ap.add_argument("--steps", type=int, default=2000)
    args = ap.parse_args()
    OUT.mkdir(exist_ok=True)
    # with the compiled parts and without (compiled=False), in the same run, to compare
    results = [breakdown(args.task, args.steps), breakdown(args.task, args.steps, compiled=False)]
    for result in results:
        step = result["step_us"]
        label = "compiled" if result["compiled"] else "compiled=False"
        print(
            f"{args.task} ({label}): step {step:.0f} us; raw physics, zero control "
            f"{result['raw_physics_us']:.0f} us ({result['raw_over_step']:.3f} of the step), last torques "
            f"held {result['raw_physics_torques_held_us']:.0f} us; NumPy policy "
            f"{result['numpy_policy_us_per_env_step']:.0f} us per env step"
        )
        for name, us in result["parts_us"].items():
            print(f"  {name:38s} {us:7.1f} us  {us / step:6.1%}")
    out = {"compiled": results[0], "compiled_false": results[1]}
    (OUT / f"step_breakdown_{args.task}.json").write_text(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
