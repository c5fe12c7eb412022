"""Do rollouts collected in the env processes learn as SB3's own collection does?

    phirl experiment run bench/specs/collector/sb3.yaml --workers 2
    phirl experiment run bench/specs/collector/workers.yaml --workers 2
    phirl experiment run bench/specs/collector/async.yaml --workers 2
    python bench/collector_comparison.py [--root data/experiments] [--arms workers,async]
    python bench/collector_comparison.py --root results/collector   (from the kept per-run summaries)

Issue 15's check of the collectors that run PPO's rollouts in the env processes with a NumPy copy
of the policy (``TrainConfig.collector``, ``phirl.common.collector``): "workers" (SB3's order,
other action noise streams) and "async" (also one update behind). Their runs cannot give the
numbers SB3's synchronous ``collect_rollouts`` gives, so each is compared with it over the same
seeds (10) of the fast task with everything else equal. Primary: the final policy's return and
success (100 episodes from env seed 2,000,000,000), paired by seed, Welch's t beside. Learning
curves: the in-training evaluations' return (every 10 rounds, 10 episodes) at each point, and each
run's mean over its curve (area under it), compared the same way. With 10 seeds only a large
difference would show; "statistically the same" here means no difference at that power, and the
seeds a difference of the observed size would need are given. ``--root`` may be given more than
once (kept results and new runs together; a seed found in an earlier root is kept). Writes the
JSON summary and ``docs/img/collector_curves.png``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np


def load(folder: Path) -> dict[int, dict[str, Any]]:
    """Per seed: the summary and the in-training evaluation curve (steps, return).

    ``folder``: an experiment's output folder, or its runs as ``bench/study_results.py export``
    keeps them in ``results/`` (one ``seed<k>.json`` per run).
    """
    runs = {}
    for kept in sorted(folder.glob("*/*/seed*.json")):
        data = json.loads(kept.read_text())
        curve = [(ln["steps"], ln["eval_return"]) for ln in data["curve"] if "eval_return" in ln]
        runs[int(data["summary"]["seed"])] = {"summary": data["summary"], "curve": curve}
    if runs:
        return runs
    for summary_file in sorted(folder.glob("*/*/seed*/summary.json")):
        summary = json.loads(summary_file.read_text())
        lines = [json.loads(x) for x in (summary_file.parent / "metrics.jsonl").read_text().splitlines() if x]
        curve = [(ln["steps"], ln["eval_return"]) for ln in lines if "eval_return" in ln]
        runs[int(summary["seed"])] = {"summary": summary, "curve": curve}
    return runs


LABELS = {
    "collector-sb3": ("SB3 collect_rollouts (sync)", "tab:blue"),
    "collector-workers": ("env processes, NumPy policy (workers)", "tab:green"),
    "collector-async": ("env processes, one update behind (async)", "tab:orange"),
}


def load_arm(roots: list[Path], arm: str) -> dict[int, dict[str, Any]]:
    """An arm's runs from every root; a seed found in an earlier root is kept."""
    runs: dict[int, dict[str, Any]] = {}
    for root in roots:
        for seed, run in load(root / arm).items():
            runs.setdefault(seed, run)
    return runs


def compare_arm(fast: dict[int, dict[str, Any]], sb3: dict[int, dict[str, Any]], name: str) -> dict[str, Any]:
    """One collector against SB3's, paired by seed: final return and success, curve mean."""
    from phirl.common.stats import compare, paired, seeds_needed

    seeds = sorted(set(sb3) & set(fast))
    for seed in seeds:  # a pair is the same run but for the collector: same labels, same demos
        a, b = fast[seed]["summary"], sb3[seed]["summary"]
        for key in ("label_hash", "demo_seeds", "annotated_demos", "steps"):
            if a.get(key) != b.get(key):
                raise SystemExit(
                    f"seed {seed}: {name} and sb3 differ in {key}: not a pair (rerun one of them)"
                )

    def metric(runs: dict[int, dict[str, Any]], key: str) -> list[float]:
        return [float(runs[s]["summary"][key]) for s in seeds]

    def auc(runs: dict[int, dict[str, Any]]) -> list[float]:
        return [float(np.mean([r for _, r in runs[s]["curve"]])) for s in seeds]

    rows: dict[str, Any] = {}
    for metric_name, a, b in (
        ("final_return", metric(fast, "eval_return"), metric(sb3, "eval_return")),
        ("final_success", metric(fast, "eval_success"), metric(sb3, "eval_success")),
        ("curve_mean_return", auc(fast), auc(sb3)),
    ):
        welch = compare(a, b)
        d = welch.get("hedges_g")
        rows[metric_name] = {
            name: a,
            "sb3": b,
            "welch": welch,
            "paired": paired(a, b),
            "seeds_for_observed_effect": seeds_needed(abs(d)) if d else None,
        }
    points = sorted(
        {st for s in seeds for st, _ in sb3[s]["curve"]} & {st for s in seeds for st, _ in fast[s]["curve"]}
    )
    per_point = []
    for st in points:
        a = [r for s in seeds for x, r in fast[s]["curve"] if x == st]
        b = [r for s in seeds for x, r in sb3[s]["curve"] if x == st]
        if len(a) == len(b) == len(seeds):
            c = compare(a, b)
            per_point.append({"steps": st, name: float(np.mean(a)), "sb3": float(np.mean(b)), "p": c["p"]})
    return {"seeds": seeds, "metrics": rows, "curve": per_point}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument(
        "--root",
        type=Path,
        action="append",
        help="experiment folders or kept results, each holding collector-<arm>/ (repeatable; "
        "default data/experiments)",
    )
    ap.add_argument("--arms", default="workers,async", help="collectors to compare with sb3")
    ap.add_argument("--out", type=Path, default=Path("results/collector-comparison.json"))
    ap.add_argument("--figure", type=Path, default=Path("docs/img/collector_curves.png"))
    args = ap.parse_args()
    roots = args.root or [Path("data/experiments")]
    sb3 = load_arm(roots, "collector-sb3")
    arms = {name: load_arm(roots, f"collector-{name}") for name in args.arms.split(",")}
    result: dict[str, Any] = {"reference": "sb3", "comparisons": {}}
    for name, runs in arms.items():
        if not set(sb3) & set(runs):
            raise SystemExit(f"no seeds finished in both collector-sb3 and collector-{name} under {roots}")
        row = compare_arm(runs, sb3, name)
        result["comparisons"][name] = row
        print(f"{name} vs sb3, seeds {row['seeds']}:")
        for metric_name, m in row["metrics"].items():
            w, p = m["welch"], m["paired"]
            print(
                f"  {metric_name:18s} {name} {w['mean_a']:8.3f} +- {w['std_a'] or 0:7.3f}   sb3 "
                f"{w['mean_b']:8.3f} +- {w['std_b'] or 0:7.3f}   diff {w['diff']:+8.3f} CI "
                f"[{w['ci_low']:+.3f}, {w['ci_high']:+.3f}]  Welch t {w['t']:+.2f} p {w['p']:.3f}  "
                f"paired {p['diff']:+.3f} CI [{p['ci_low']:+.3f}, {p['ci_high']:+.3f}] p {p['p']:.3f}  "
                f"g {w['hedges_g']:+.2f}  seeds for that effect "
                f"{m['seeds_for_observed_effect']}"
            )
        low = [pt for pt in row["curve"] if pt["p"] is not None and pt["p"] < 0.05]
        print(
            f"  curve points with Welch p < 0.05: {len(low)} of {len(row['curve'])} "
            f"(about {0.05 * len(row['curve']):.1f} by chance)"
        )
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2))

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    for arm, runs in (("collector-sb3", sb3), *((f"collector-{n}", r) for n, r in arms.items())):
        label, colour = LABELS.get(arm, (arm, None))
        seeds = sorted(runs)
        points = sorted({st for s in seeds for st, _ in runs[s]["curve"]})
        for s in seeds:
            xs, ys = zip(*runs[s]["curve"], strict=True)
            ax.plot(xs, ys, color=colour, alpha=0.15, lw=1)
        mean = [np.mean([r for s in seeds for x, r in runs[s]["curve"] if x == st]) for st in points]
        ax.plot(points, mean, color=colour, lw=2.5, label=f"{label}, mean of {len(seeds)} seeds")
    ax.set_xlabel("env steps")
    ax.set_ylabel("in-training evaluation return (10 episodes)")
    ax.set_title("PHIRL on the fast task: PPO rollout collectors")
    ax.legend(loc="lower right", fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    args.figure.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.figure, dpi=120)
    print(f"wrote {args.out} and {args.figure}")


if __name__ == "__main__":
    main()
