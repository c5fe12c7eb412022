"""A fast step before and after the compiled parts (sessions 15 and 18), interleaved in one run (issue 15).

    MUJOCO_GL=egl python bench/step_ab.py [--task lift] [--block 500] [--rounds 8]

One process, uniform random actions, resetting at the horizon. Four arms take turns in blocks of
``--block`` control steps, ``--rounds`` times, so that the machine's drifts (this 2-vCPU VM's raw
physics rate moves by 20-30% within minutes) fall on every arm alike:

- ``before``: the fast path as it was, ``compiled=False`` (robosuite's ``transform_utils`` for
  the arm's goal and its gripper code, robosuite's ``reward()``, a full ``mj_forward`` after the
  step, the fast observer);
- ``after``: the default now (the compiled goal and gripper, :mod:`phirl.tasks.fast_goal`; on
  Lift the compiled reward, kinematics-only forward and observation, :mod:`phirl.tasks.fast_task`;
  on PickPlaceCan the compiled staged reward and success, :mod:`phirl.tasks.fast_pickplace`,
  the kinematics-only forward and the fast observer);
- ``no_kernel``: the default without the task's compiled reward and success (Lift's
  ``LiftKernel``, PickPlaceCan's ``PickPlaceKernel``): what the task kernel alone adds;
- ``raw``: 25 x ``mj_step`` with zero control after a reset (the physics limit's measure).

Prints each arm's median steps/s over the rounds, ``after / before``, ``after / no_kernel`` and
each arm over raw,
and writes ``bench/out/step_ab_<task>.json``.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

OUT = Path(__file__).resolve().parent / "out"
sys.path.insert(0, str(Path(__file__).resolve().parent))  # env_speed, a sibling script


def _block(env: Any, steps: int, rng: np.random.Generator) -> float:
    low, high = env.action_space.low, env.action_space.high
    t0 = time.perf_counter()
    for _ in range(steps):
        _, _, terminated, truncated, _ = env.step(rng.uniform(low, high))
        if terminated or truncated:
            env.reset()
    return steps / (time.perf_counter() - t0)


def _raw_block(env: Any, steps: int) -> float:
    from env_speed import raw_physics  # the physics limit's measure, as bench/env_speed.py takes it

    rate, _ = raw_physics(env, steps)
    env.reset(seed=0)
    return rate


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--task", default="lift", choices=["lift", "can"])
    ap.add_argument("--block", type=int, default=500)
    ap.add_argument("--rounds", type=int, default=8)
    args = ap.parse_args()
    from phirl.tasks import make_env

    before, after, raw_env = make_env(args.task, compiled=False), make_env(args.task), make_env(args.task)
    no_kernel = make_env(args.task)
    no_kernel.unwrapped._task_kernel = lambda: None  # also when robosuite rebuilds the sim
    no_kernel.unwrapped._kernel = None
    rngs = {name: np.random.default_rng(0) for name in ("before", "after", "no_kernel")}
    envs = {"before": before, "after": after, "no_kernel": no_kernel}
    for name, env in envs.items():
        env.reset(seed=0)
        _block(env, 50, rngs[name])  # compiled code loads, caches warm
    rates: dict[str, list[float]] = {"before": [], "after": [], "no_kernel": [], "raw": []}
    for _ in range(args.rounds):
        for name, env in envs.items():
            rates[name].append(_block(env, args.block, rngs[name]))
        rates["raw"].append(_raw_block(raw_env, args.block))
    med = {k: statistics.median(v) for k, v in rates.items()}
    assert after.unwrapped._fast._goal_inputs is not None and before.unwrapped._fast._goal_inputs is None
    assert no_kernel.unwrapped._kernel is None
    result = {
        "task": args.task,
        "block": args.block,
        "rounds": args.rounds,
        "compiled_task_kernel": after.unwrapped._kernel is not None,
        "steps_per_s": {k: [round(x, 1) for x in v] for k, v in rates.items()},
        "median_steps_per_s": {k: round(v, 1) for k, v in med.items()},
        "after_over_before": round(med["after"] / med["before"], 3),
        "after_over_no_kernel": round(med["after"] / med["no_kernel"], 3),
        "median_of_round_ratios_after_over_no_kernel": round(
            statistics.median(a / b for a, b in zip(rates["after"], rates["no_kernel"], strict=True)), 3
        ),
        "before_over_raw": round(med["before"] / med["raw"], 3),
        "after_over_raw": round(med["after"] / med["raw"], 3),
    }
    for env in (before, after, no_kernel, raw_env):
        env.close()
    print(
        f"{args.task}: median steps/s over {args.rounds} rounds of {args.block}: before {med['before']:.1f}, "
        f"after {med['after']:.1f}, no task kernel {med['no_kernel']:.1f}, raw physics {med['raw']:.1f}; "
        f"after / before {result['after_over_before']:.3f}; after / no task kernel "
        f"{result['after_over_no_kernel']:.3f}; of raw: before {result['before_over_raw']:.3f}, "
        f"after {result['after_over_raw']:.3f}"
    )
    OUT.mkdir(exist_ok=True)
    (OUT / f"step_ab_{args.task}.json").write_text(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
