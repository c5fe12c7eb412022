"""Success rate and demo length per operator profile, for each task (the table in the docs).

    MUJOCO_GL=egl python bench/operator_stats.py [--num 20] [--tasks fastlift,lift,can] [--seed 0]

Generates ``num`` demos per skill ("better", "okay", "worse") with the library's generator and
reports success (the env's own check, by replay) and length mean / std / min / median / max.
Writes ``bench/out/operator_stats.json``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

OUT = Path(__file__).resolve().parent / "out"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--num", type=int, default=20)
    ap.add_argument("--tasks", default="fastlift,lift,can")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    from phirl.demos.generate import generate
    from phirl.demos.summary import demo_success

    OUT.mkdir(exist_ok=True)
    rows = []
    for task in args.tasks.split(","):
        for skill in ("better", "okay", "worse"):
            ds = generate(task, skill, args.num, seed=args.seed)
            success = demo_success(ds)
            lengths = np.array([len(d) for d in ds.demos])
            row = {
                "task": task,
                "profile": skill,
                "demos": args.num,
                "success": float(np.mean(list(success.values()))),
                "length_mean": float(lengths.mean()),
                "length_std": float(lengths.std()),
                "length_min": int(lengths.min()),
                "length_median": float(np.median(lengths)),
                "length_max": int(lengths.max()),
            }
            rows.append(row)
            print(
                f"{task:9s} {skill:7s} success {row['success']:.0%}  length {row['length_mean']:.1f} "
                f"+- {row['length_std']:.1f} (min {row['length_min']}, median {row['length_median']:.0f}, "
                f"max {row['length_max']})",
                flush=True,
            )
    (OUT / "operator_stats.json").write_text(json.dumps(rows, indent=2))


if __name__ == "__main__":
    main()
