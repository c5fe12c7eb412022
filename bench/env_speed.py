"""Env step speed for the robosuite tasks: robosuite's own path against raw physics (issue 7).

    MUJOCO_GL=egl python bench/env_speed.py [--steps 2000]

Single thread, one process, for Lift and PickPlaceCan as training builds them
(``phirl.tasks.robosuite_tasks``: Panda, OSC_POSE, 20 Hz control, 500 Hz physics):

- ``robosuite``: ``env.step`` with uniform random actions (controller, interpolation, gripper,
  observations, reward, success), resetting at the horizon;
- ``raw physics``: the same simulator, ``mj_step`` as many times as one control step has
  substeps, zero control: the limit a faster control path can approach.

A fast control path (issue 7's subject) adds a third row when it lands. Writes
``bench/out/env_speed.json`` and prints steps/s per row.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import numpy as np

OUT = Path(__file__).resolve().parent / "out"


def robosuite_path(env: Any, steps: int, rng: np.random.Generator) -> float:
    env.reset(seed=0)
    low, high = env.action_space.low, env.action_space.high
    t0 = time.perf_counter()
    for _ in range(steps):
        _, _, terminated, truncated, _ = env.step(rng.uniform(low, high))
        if terminated or truncated:
            env.reset()
    return steps / (time.perf_counter() - t0)


def raw_physics(env: Any, steps: int) -> tuple[float, int]:
    import mujoco

    env.reset(seed=0)
    inner = env.unwrapped._env
    model, data = inner.sim.model._model, inner.sim.data._data
    substeps = round(inner.control_timestep / inner.model_timestep)
    data.ctrl[:] = 0.0
    t0 = time.perf_counter()
    for _ in range(steps):
        for _ in range(substeps):
            mujoco.mj_step(model, data)
    return steps / (time.perf_counter() - t0), substeps


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=2000)
    args = ap.parse_args()
    import torch

    from phirl.tasks import make_env

    torch.set_num_threads(1)
    OUT.mkdir(exist_ok=True)
    rows = []
    for task in ("lift", "can"):
        env = make_env(task)
        rng = np.random.default_rng(0)
        robo = robosuite_path(env, args.steps, rng)
        raw, substeps = raw_physics(env, args.steps)
        env.close()
        rows.append(
            {
                "task": task,
                "robosuite_steps_per_s": round(robo, 1),
                "raw_physics_steps_per_s": round(raw, 1),
                "substeps": substeps,
                "robosuite_fraction_of_raw": round(robo / raw, 3),
            }
        )
        print(
            f"{task:5s} robosuite {robo:8.1f} steps/s   raw physics ({substeps} x mj_step) {raw:8.1f} "
            f"steps/s   robosuite = {robo / raw:.1%} of raw"
        )
    (OUT / "env_speed.json").write_text(json.dumps({"steps": args.steps, "rows": rows}, indent=2))


if __name__ == "__main__":
    main()
