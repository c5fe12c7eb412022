"""PHIRL training throughput with and without session 15's compiled step parts, alternating (issue 15).

    MUJOCO_GL=egl python bench/training_ab.py [--task lift] [--steps 8192] [--repeats 4]

The same short PHIRL training as ``bench/lift_throughput.py`` (10 MH demos, half labelled; 8 envs
in 2 processes; the default worker collector; no evaluations), ``--repeats`` times each way,
alternating: ``after`` the default env, ``before`` with ``env_kwargs={"compiled": False}`` (the
fast path's physics with robosuite's Python for the goal, the gripper, Lift's reward and
observation, and a full forward pass after each step: the fast step as it was before session
15; the same numbers either way, ``tests/phirl/tasks/test_fast_control.py``). Raw physics on one
core (the physics limit's measure) is taken before each pair, so every ratio is within its pair.
Prints the medians, ``after / before`` and each over the physics limit (2 x raw); writes
``bench/out/training_ab_<task>.json``.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from pathlib import Path

OUT = Path(__file__).resolve().parent / "out"
sys.path.insert(0, str(Path(__file__).resolve().parent))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--task", default="lift", choices=["lift", "can"])
    ap.add_argument("--steps", type=int, default=8192)
    ap.add_argument("--repeats", type=int, default=4)
    args = ap.parse_args()
    from lift_throughput import make_data, physics_steps_per_s, train_run

    from phirl.common.vec_env import available_cores

    demos, labels = make_data(args.task, 10)
    cores = available_cores()
    pairs = []
    for k in range(args.repeats):
        physics, _ = physics_steps_per_s(args.task, 500)
        limit = cores * physics
        pair = {"physics_limit": round(limit, 1)}
        order = ("after", "before") if k % 2 == 0 else ("before", "after")
        for arm in order:
            extra = {} if arm == "after" else {"compiled": False}
            run = train_run(
                "phirl", args.task, str(demos), str(labels), 8, args.steps, True, 0, "workers", extra
            )
            pair[arm] = run["steps_per_s"]
            pair[f"{arm}_over_limit"] = round(run["steps_per_s"] / limit, 3)
        pair["after_over_before"] = round(pair["after"] / pair["before"], 3)
        pairs.append(pair)
        print(json.dumps(pair), flush=True)
    med = {
        key: statistics.median(p[key] for p in pairs)
        for key in ("after", "before", "after_over_limit", "before_over_limit", "after_over_before")
    }
    result = {"task": args.task, "steps": args.steps, "cores": cores, "pairs": pairs, "median": med}
    OUT.mkdir(exist_ok=True)
    (OUT / f"training_ab_{args.task}.json").write_text(json.dumps(result, indent=2))
    print(
        f"{args.task}: PHIRL training, median of {args.repeats} pairs: after {med['after']:.1f} steps/s "
        f"({med['after_over_limit']:.3f} of the physics limit), before {med['before']:.1f} "
        f"({med['before_over_limit']:.3f}); after / before {med['after_over_before']:.3f}"
    )


if __name__ == "__main__":
    main()
