"""Where a training round's time goes: collection, relabelling, PPO's update, the reward learner.

    MUJOCO_GL=egl python bench/round_breakdown.py [--task lift] [--algo phirl] [--collector workers]
        [--rounds 6]

A run with the library's defaults (8 envs in one process per core, 2,048 steps a round; 10 MH
demos and, for PHIRL, their simulated labels, as ``bench/lift_throughput.py`` makes them) with a
timer around each part of a round; no evaluations. Prints each part's seconds per round (mean of
the rounds after the first) and writes ``bench/out/round_breakdown_<task>_<algo>_<collector>.json``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

OUT = Path(__file__).resolve().parent / "out"
sys.path.insert(0, str(Path(__file__).resolve().parent))  # lift_throughput, a sibling script


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--task", default="lift", choices=["lift", "can"])
    ap.add_argument("--algo", default="phirl", choices=["phirl", "airl"])
    ap.add_argument("--collector", default="workers", choices=["sb3", "workers", "async"])
    ap.add_argument("--rounds", type=int, default=6)
    args = ap.parse_args()
    from lift_throughput import make_data

    from phirl.train import TrainConfig, Trainer

    OUT.mkdir(exist_ok=True)
    demos, labels = make_data(args.task, 10)
    cfg = TrainConfig(
        algo=args.algo,
        task=args.task,
        demos=str(demos),
        labels=str(labels) if args.algo == "phirl" else None,
        annotated_fraction=0.5,
        total_steps=8 * 256 * args.rounds,
        vec_env="subproc",
        eval_every=0,
        eval_episodes=0,
        checkpoint_every=0,
        collector=args.collector,
    )
    name = f"{args.task}_{args.algo}_{args.collector}"
    trainer = Trainer(cfg, OUT / f"round_breakdown_{name}")
    times: dict[str, list[float]] = {}

    def timed(part: str, fn: Any) -> Any:
        def wrapper(*a: Any, **k: Any) -> Any:
            t0 = time.perf_counter()
            try:
                return fn(*a, **k)
            finally:
                times.setdefault(part, []).append(time.perf_counter() - t0)

        return wrapper

    model = trainer.model
    if trainer._collector is not None:
        trainer._collector.collect = timed("collection", trainer._collector.collect)  # type: ignore[method-assign]
    else:
        model.collect_rollouts = timed("collection", model.collect_rollouts)  # type: ignore[method-assign]
    trainer._relabel = timed("relabelling", trainer._relabel)  # type: ignore[method-assign]
    trainer.learner.update = timed("reward learner", trainer.learner.update)  # type: ignore[method-assign]
    model.train = timed("PPO update", model.train)  # type: ignore[method-assign]
    rounds: list[float] = []

    def on_round(line: dict[str, Any]) -> None:
        rounds.append(float(line["time_s"]))
        if line["steps"] >= cfg.total_steps:  # before the run saves the model: its own methods back
            for attr in ("train", "collect_rollouts"):
                model.__dict__.pop(attr, None)

    try:
        trainer.run(on_round=on_round)
    finally:
        trainer.close()
    per_round = [b - a for a, b in zip([0.0, *rounds[:-1]], rounds, strict=True)]
    mean = {part: sum(v[1:]) / max(1, len(v) - 1) for part, v in times.items()}
    whole = sum(per_round[1:]) / max(1, len(per_round) - 1)
    result = {
        "task": args.task,
        "algo": args.algo,
        "collector": trainer.collector_kind,
        "steps_per_round": 8 * 256,
        "round_s": round(whole, 4),
        "parts_s": {k: round(v, 4) for k, v in mean.items()},
        "rounds_measured": len(per_round) - 1,
    }
    print(f"{name}: {whole:.3f} s a round (mean of rounds 2..{len(per_round)})")
    for part, seconds in sorted(mean.items(), key=lambda kv: -kv[1]):
        print(f"  {part:16s} {seconds:7.3f} s  {seconds / whole:6.1%}")
    (OUT / f"round_breakdown_{name}.json").write_text(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
