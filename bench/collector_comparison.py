"""Do rollouts collected in the env processes, one update behind, learn as SB3's collection does?

    phirl experiment run bench/specs/collector/sb3.yaml --workers 2
    phirl experiment run bench/specs/collector/async.yaml --workers 2
    python bench/collector_comparison.py [--root data/experiments] [--out results/collector-comparison.json]
    python bench/collector_comparison.py --root results/collector   (from the kept per-run summaries)

Issue 15's check of the asynchronous collector (``TrainConfig.collector="async"``, the default on
subprocess vec envs; ``phirl.common.collector``): its runs cannot give the numbers SB3's
synchronous ``collect_rollouts`` gives (other action noise, and the policy collecting is one
update behind), so the two are compared over 5 seeds of the fast task with everything else equal.
Primary: the final policy's return and success (100 episodes from env seed 2,000,000,000), paired
by seed, Welch's t beside. Learning curves: the in-training evaluations' return (every 10 rounds,
10 episodes) at each point, and each run's mean over its curve (area under it), compared the same
way. With 5 seeds only a large difference would show; "statistically the same" here means no
difference at that power, and the seeds a difference of the observed size would need are given.
Writes the JSON summary and ``docs/img/collector_curves.png``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np

ARMS = ("collector-sb3", "collector-async")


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


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--root", type=Path, default=Path("data/experiments"))
    ap.add_argument("--out", type=Path, default=Path("results/collector-comparison.json"))
    ap.add_argument("--figure", type=Path, default=Path("docs/img/collector_curves.png"))
    args = ap.parse_args()
    from phirl.common.stats import compare, paired, seeds_needed

    sb3, fast = (load(args.root / arm) for arm in ARMS)
    seeds = sorted(set(sb3) & set(fast))
    if not seeds:
        raise SystemExit(f"no finished runs in both {args.root / ARMS[0]} and {args.root / ARMS[1]}")

    def metric(runs: dict[int, dict[str, Any]], key: str) -> list[float]:
        return [float(runs[s]["summary"][key]) for s in seeds]

    def auc(runs: dict[int, dict[str, Any]]) -> list[float]:
        return [float(np.mean([r for _, r in runs[s]["curve"]])) for s in seeds]

    rows: dict[str, Any] = {}
    for name, a, b in (
        ("final_return", metric(fast, "eval_return"), metric(sb3, "eval_return")),
        ("final_success", metric(fast, "eval_success"), metric(sb3, "eval_success")),
        ("curve_mean_return", auc(fast), auc(sb3)),
        ("train_time_s", metric(fast, "train_time_s"), metric(sb3, "train_time_s")),
    ):
        welch = compare(a, b)
        d = welch.get("hedges_g")
        rows[name] = {
            "async": a,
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
            per_point.append({"steps": st, "async": float(np.mean(a)), "sb3": float(np.mean(b)), "p": c["p"]})
    result = {
        "seeds": seeds,
        "arms": dict(zip(("sb3", "async"), ARMS, strict=True)),
        "metrics": rows,
        "curve": per_point,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2))
    for name, row in rows.items():
        w, p = row["welch"], row["paired"]
        print(
            f"{name:18s} async {w['mean_a']:9.3f} +- {w['std_a'] or 0:7.3f}   sb3 {w['mean_b']:9.3f} +- "
            f"{w['std_b'] or 0:7.3f}   diff {w['diff']:+8.3f} CI [{w['ci_low']:+.3f}, {w['ci_high']:+.3f}]  "
            f"Welch t {w['t']:+.2f} p {w['p']:.3f}  paired p {p['p']:.3f}  g {w['hedges_g']:+.2f}  "
            f"seeds for that effect {row['seeds_for_observed_effect']}"
        )
    low = [pt for pt in per_point if pt["p"] is not None and pt["p"] < 0.05]
    print(
        f"curve points with Welch p < 0.05: {len(low)} of {len(per_point)} "
        f"(about {0.05 * len(per_point):.1f} by chance)"
    )

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    for runs, label, colour in (
        (sb3, "SB3 collect_rollouts (sync)", "tab:blue"),
        (fast, "env processes, one update behind (async)", "tab:orange"),
    ):
        for s in seeds:
            xs, ys = zip(*runs[s]["curve"], strict=True)
            ax.plot(xs, ys, color=colour, alpha=0.25, lw=1)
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
