"""Does this tree train to the same numbers as an older one, where the design is deterministic?

    git worktree add /tmp/phirl-old <commit>
    MUJOCO_GL=egl python bench/same_numbers.py --old /tmp/phirl-old [--task lift] [--steps 4096]

Runs the same short PHIRL training (10 MH demos of the task, half labelled; 8 envs in
subprocesses; an in-training evaluation every round, 4 episodes; a 4-episode final evaluation)
with the code of ``--old`` and of this tree, each in its own Python process (``PYTHONPATH``), and
compares every logged number (``metrics.jsonl`` without times, the summary's evaluation returns).
Both trees run with the same rollout collector (``--collector``, default "workers", the default
since session 9; "sb3" for trees older than that, which had no other): the fast step's changes
(fewer sensors, observations and checks computed directly, the goal without the controller
update, session 15's compiled goal, reward and observation) must not change a number.
Exit status 1 when anything differs.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

OUT = Path(__file__).resolve().parent / "out" / "same_numbers"
HERE = Path(__file__).resolve().parent.parent

RUN = """
import json, sys
from phirl.train import TrainConfig, Trainer
cfg = json.loads(sys.argv[1])
known = set(TrainConfig.__dataclass_fields__)
trainer = Trainer(TrainConfig.from_dict({k: v for k, v in cfg.items() if k in known}), sys.argv[2])
trainer.run()
"""


def run(tree: Path, config: dict, out: Path) -> tuple[list[dict], list[float]]:
    """Train with the code in ``tree``; the metrics lines (no times) and final returns."""
    env = {**os.environ, "PYTHONPATH": str(tree)}
    subprocess.run([sys.executable, "-c", RUN, json.dumps(config), str(out)], check=True, env=env, cwd=tree)
    lines = [json.loads(x) for x in (out / "metrics.jsonl").read_text().splitlines() if x]
    summary = json.loads((out / "summary.json").read_text())
    return [{k: v for k, v in ln.items() if k not in ("time_s", "fps")} for ln in lines], summary[
        "eval_returns"
    ]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--old", type=Path, required=True, help="a worktree of the older commit")
    ap.add_argument("--task", default="lift", choices=["lift", "can"])
    ap.add_argument("--steps", type=int, default=4096)
    ap.add_argument("--collector", default="workers", choices=["workers", "sb3", "async"])
    ap.add_argument("--out", type=Path, default=None, help="also write the comparison as JSON here")
    args = ap.parse_args()
    sys.path.insert(0, str(HERE / "bench"))
    from lift_throughput import make_data

    demos, labels = make_data(args.task, 10)
    config = {
        "algo": "phirl",
        "task": args.task,
        "demos": str(demos),
        "labels": str(labels),
        "annotated_fraction": 0.5,
        "total_steps": args.steps,
        "n_envs": 8,
        "vec_env": "subproc",
        "eval_every": 1,
        "eval_episodes_during": 4,
        "eval_episodes": 4,
        "checkpoint_every": 0,
        "seed": 3,
        "collector": args.collector,
    }
    old_lines, old_returns = run(args.old.resolve(), config, OUT / "old")
    new_lines, new_returns = run(HERE, config, OUT / "new")
    same = old_lines == new_lines and old_returns == new_returns
    for a, b in zip(old_lines, new_lines, strict=False):
        for key in sorted(set(a) | set(b)):
            if a.get(key) != b.get(key):
                print(f"round {a.get('round')}: {key}: old {a.get(key)!r} new {b.get(key)!r}")
    print(f"final evaluation returns: old {old_returns}\n                          new {new_returns}")
    numbers = sum(len(x) for x in old_lines) + len(old_returns)
    print(f"{len(old_lines)} rounds compared, {numbers} numbers: {'the same' if same else 'DIFFERENT'}")
    if args.out is not None:

        def git(tree: Path, *cmd: str) -> str:
            return subprocess.run(
                ["git", "-C", str(tree), *cmd], capture_output=True, text=True
            ).stdout.strip()

        old_commit = git(args.old, "rev-parse", "HEAD")
        new_commit = git(HERE, "rev-parse", "HEAD")
        new_dirty = bool(git(HERE, "status", "--porcelain", "--untracked-files=no"))
        args.out.write_text(
            json.dumps(
                {
                    "task": args.task,
                    "old_commit": old_commit,
                    "new_commit": new_commit,
                    "new_tree_has_uncommitted_changes": new_dirty,
                    "config": config,
                    "rounds": len(old_lines),
                    "numbers": numbers,
                    "same": same,
                    "old": {"metrics": old_lines, "eval_returns": old_returns},
                    "new": {"metrics": new_lines, "eval_returns": new_returns},
                },
                indent=1,
            )
        )
    sys.exit(0 if same else 1)


if __name__ == "__main__":
    main()
