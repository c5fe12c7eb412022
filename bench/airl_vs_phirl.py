"""AIRL vs PHIRL on the fast lift task: mixed-skill demos, 20% annotated, several seeds.

    python bench/airl_vs_phirl.py [--seeds 5] [--steps 300000] [--demos 60] [--workers 2] [--source rl]

Generates an MH-style dataset, labels every demo
with a simulated annotator (noise 3, multiples of 5), trains both methods on the same data and
seeds, evaluates each final policy on 100 env seeds from 2,000,000,000 (the defaults; demos reset
at 0.. or 1000..), and reports mean +- std (ddof 1) across seeds
of the eval return and success, Welch's t-test on the per-seed returns, and the wall-time ratio
PHIRL / AIRL at an equal step budget. Writes ``bench/out/airl_vs_phirl.json`` and a PNG of the
learning curves.

``--source scripted`` (default): six scripted operators, two each better / okay / worse.
``--source rl``: three PPO experts trained on the shaped reward for 250k / 170k / 130k steps
("better" / "okay" / "worse", a third of the demos each, sampled actions, full horizon); AIRL only
learns this task from demos of its own kind (docs/BENCHMARKS.md).
"""

from __future__ import annotations

import argparse
import json
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

OUT = Path(__file__).resolve().parent / "out"


def run(algo: str, seed: int, steps: int, demos: str, labels: str) -> dict:
    from phirl.train import TrainConfig, Trainer

    cfg = TrainConfig(
        algo=algo,
        task="fastlift",
        demos=demos,
        labels=labels if algo == "phirl" else None,
        annotated_fraction=0.2,
        total_steps=steps,
        seed=seed,
        eval_every=10,
        eval_episodes=100,
        eval_episodes_during=10,
        checkpoint_every=0,
    )
    out = OUT / f"fastlift_{algo}_s{seed}"
    summary = Trainer(cfg, out).run()
    curve = [json.loads(x) for x in (out / "metrics.jsonl").read_text().splitlines()]
    summary["curve"] = [(c["steps"], c["eval_return"]) for c in curve if "eval_return" in c]
    return summary


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--steps", type=int, default=300_000)
    ap.add_argument("--demos", type=int, default=60)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--source", choices=("scripted", "rl"), default="scripted")
    args = ap.parse_args()
    from phirl.common.stats import welch_t_test
    from phirl.demos.generate import generate_fastlift
    from phirl.demos.hdf5 import write_dataset
    from phirl.labels.reference_json import write_labels
    from phirl.labels.simulated import SimulatedAnnotator
    from phirl.tasks.fastlift import progress_from_state

    OUT.mkdir(exist_ok=True)
    ds = generate_fastlift("mh", args.demos, seed=0) if args.source == "scripted" else rl_mh(args.demos)
    demos = OUT / f"fastlift_mh_{args.source}.hdf5"
    write_dataset(demos, ds)
    rng = np.random.default_rng(0)
    ann = SimulatedAnnotator(noise=3.0, rounding=5.0)
    labels = OUT / f"fastlift_mh_{args.source}_labels"
    write_labels(labels, [ann.annotate(d, progress_from_state, rng) for d in ds.demos])

    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        futures = {
            (algo, seed): pool.submit(run, algo, seed, args.steps, str(demos), str(labels))
            for seed in range(args.seeds)
            for algo in ("airl", "phirl")
        }
        results = {k: f.result() for k, f in futures.items()}

    table = {}
    for algo in ("airl", "phirl"):
        runs = [results[(algo, s)] for s in range(args.seeds)]
        table[algo] = {
            "return_mean": float(np.mean([r["eval_return"] for r in runs])),
            "return_std": float(np.std([r["eval_return"] for r in runs], ddof=1)) if len(runs) > 1 else 0.0,
            "success_mean": float(np.mean([r["eval_success"] for r in runs])),
            "success_std": float(np.std([r["eval_success"] for r in runs], ddof=1)) if len(runs) > 1 else 0.0,
            "train_time_mean": float(np.mean([r["train_time_s"] for r in runs])),
            "per_seed_return": [r["eval_return"] for r in runs],
        }
    t, p = welch_t_test(table["phirl"]["per_seed_return"], table["airl"]["per_seed_return"])
    ratio = table["phirl"]["train_time_mean"] / table["airl"]["train_time_mean"]
    print(f"{args.seeds} seeds x {args.steps} steps, {args.demos} MH demos ({args.source}), 20% annotated")
    for algo, row in table.items():
        print(
            f"{algo:6s} return {row['return_mean']:7.2f} +- {row['return_std']:6.2f}   "
            f"success {row['success_mean']:.2f} +- {row['success_std']:.2f}   "
            f"train {row['train_time_mean']:.1f}s"
        )
    print(f"Welch t = {t:.3f}, p = {p:.3g}; wall-time ratio PHIRL/AIRL = {ratio:.3f}")
    (OUT / f"airl_vs_phirl_{args.source}.json").write_text(
        json.dumps(
            {
                "args": vars(args),
                "table": table,
                "welch_t": t,
                "welch_p": p,
                "time_ratio": ratio,
                "curves": {f"{a}_s{s}": r["curve"] for (a, s), r in results.items()},
            },
            indent=2,
        )
    )
    plot(results, args.seeds, OUT / f"airl_vs_phirl_{args.source}.png", args.source)


def _train_expert(steps: int) -> bytes:
    import io

    from phirl.demos.rl_expert import RLExpertConfig, train_rl_expert

    buf = io.BytesIO()
    train_rl_expert(RLExpertConfig(steps=steps, seed=0)).save(buf)
    return buf.getvalue()


def rl_mh(num: int, heldout: int = 0):
    """MH-style demos from three PPO experts of graded training (see the module docstring).

    Demos reset with seeds 1000..; with ``heldout`` > 0 also returns that many more demos of the
    same experts from disjoint scenes (seeds 5000..), as ``(train, heldout)``.
    """
    import io

    from stable_baselines3 import PPO

    from phirl.demos.generate import build_masks
    from phirl.demos.rl_expert import record_policy_demos

    skills = {"better": 250_000, "okay": 170_000, "worse": 130_000}
    with ProcessPoolExecutor(max_workers=2) as pool:
        blobs = dict(zip(skills, pool.map(_train_expert, skills.values()), strict=True))
    sets = []
    for total, first_seed in ((num, 1000), (heldout, 5000)):
        demos, ops, part = [], [], None
        for k, skill in enumerate(skills):
            expert = PPO.load(io.BytesIO(blobs[skill]), device="cpu")
            n = total // 3 + (1 if k < total % 3 else 0)
            if n == 0:
                continue
            part = record_policy_demos(expert, n, seed=first_seed + len(demos))
            for d in part.demos:
                d.name, d.operator = f"demo_{len(demos)}", f"{skill}_ppo_expert"
                demos.append(d)
            ops.append((f"{skill}_ppo_expert", skill))
        if part is not None:
            part.demos, part.masks = demos, build_masks(demos, ops, 0)
        sets.append(part)
    return (sets[0], sets[1]) if heldout else sets[0]


def plot(results: dict, seeds: int, path: Path, source: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.5))
    for algo, color in (("airl", "tab:blue"), ("phirl", "tab:orange")):
        curves = [np.array(results[(algo, s)]["curve"]) for s in range(seeds)]
        steps = curves[0][:, 0]
        vals = np.stack([c[:, 1] for c in curves])
        ax.plot(steps, vals.mean(0), color=color, label=algo.upper())
        band = vals.std(0, ddof=1) if len(vals) > 1 else np.zeros_like(vals[0])  # across seeds
        ax.fill_between(steps, vals.mean(0) - band, vals.mean(0) + band, color=color, alpha=0.2)
    ax.set_xlabel("env steps")
    ax.set_ylabel("eval return (10 episodes)")
    ax.set_title(f"fast lift, MH demos ({source}), 20% annotated")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)


if __name__ == "__main__":
    sys.exit(main())
