"""The budget B where PPO lifts (issue 16, part 2), from a budget experiment's kept runs.

    phirl experiment run bench/specs/budget/lift_ppo.yaml --out data/experiments/budget_lift_ppo --workers 2
    python bench/study_results.py export data/experiments/budget_lift_ppo results/budget/lift_ppo
    python bench/budget_curve.py results/budget/lift_ppo [--figure docs/img/budget_lift_ppo.png]

The runs' learning rate is constant, so a run's policy after b steps is the final policy of a run
with budget b: each in-training evaluation (20 episodes on selection seeds) is a point of the
success-against-budget curve. B is the first evaluated budget where the mean success over the
seeds reaches the target (80%) and stays there at every later point (a budget where PPO passes
80% once and falls back is not one a study can rely on); "not reached" when no such point
exists. The final evaluation (100 episodes on the final seeds) of the last policy is reported
beside, with its mean, std (ddof 1) and 95% CI over seeds. Writes ``budget.json`` beside the runs.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np


def load(root: Path) -> dict[int, dict[str, Any]]:
    """Per seed: the run's summary and its in-training curve [(steps, success, return)]."""
    runs = {}
    for kept in sorted(root.glob("*/*/seed*.json")):
        data = json.loads(kept.read_text())
        curve = [
            (c["steps"], c["eval_success"], c["eval_return"]) for c in data["curve"] if "eval_success" in c
        ]
        runs[int(data["summary"]["seed"])] = {"summary": data["summary"], "curve": curve}
    return runs


def budget(runs: dict[int, dict[str, Any]], target: float = 0.8) -> dict[str, Any]:
    """The curve over seeds at the budgets every run evaluated, and B (None when not reached)."""
    from phirl.common.stats import describe

    steps = sorted(set.intersection(*(set(s for s, _, _ in r["curve"]) for r in runs.values())))
    points = []
    for b in steps:
        success = [next(x for s, x, _ in r["curve"] if s == b) for r in runs.values()]
        ret = [next(x for s, _, x in r["curve"] if s == b) for r in runs.values()]
        points.append(
            {
                "steps": b,
                "success_mean": float(np.mean(success)),
                "success_min": float(np.min(success)),
                "return_mean": float(np.mean(ret)),
            }
        )
    held = None
    for i, p in enumerate(points):
        if all(q["success_mean"] >= target for q in points[i:]):
            held = p["steps"]
            break
    finals = [r["summary"] for r in runs.values()]
    return {
        "seeds": sorted(runs),
        "target_success": target,
        "budget_B": held,
        "first_reached": next((p["steps"] for p in points if p["success_mean"] >= target), None),
        "curve": points,
        "final_steps": sorted({int(s["steps"]) for s in finals}),
        "final_success": describe([float(s["eval_success"]) for s in finals]),
        "final_return": describe([float(s["eval_return"]) for s in finals]),
        "final_per_seed": {
            int(s["seed"]): {"success": s["eval_success"], "return": round(float(s["eval_return"]), 2)}
            for s in finals
        },
        "best_in_training": {int(s["seed"]): s.get("best_eval") for s in finals},
    }


def figure(runs: dict[int, dict[str, Any]], result: dict[str, Any], path: Path, title: str) -> None:
    """Success against budget: each seed thin, the mean thick, the target dashed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(11, 4))
    for seed, r in sorted(runs.items()):
        s = [c[0] for c in r["curve"]]
        ax.plot(s, [c[1] for c in r["curve"]], lw=0.8, alpha=0.6, label=f"seed {seed}")
        ax2.plot(s, [c[2] for c in r["curve"]], lw=0.8, alpha=0.6)
    pts = result["curve"]
    ax.plot([p["steps"] for p in pts], [p["success_mean"] for p in pts], "k-", lw=2.2, label="mean")
    ax2.plot([p["steps"] for p in pts], [p["return_mean"] for p in pts], "k-", lw=2.2)
    ax.axhline(result["target_success"], color="grey", ls="--", lw=1)
    ax.set(xlabel="env steps (budget)", ylabel="success (20 selection episodes)", ylim=(-0.02, 1.02))
    ax2.set(xlabel="env steps (budget)", ylabel="return (20 selection episodes)")
    ax.set_title(f"{title}: success")
    ax2.set_title("return")
    ax.legend(fontsize=7, loc="upper left")
    for a in (ax, ax2):
        a.grid(alpha=0.3)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)


def main() -> int:
    """Print and write the budget summary; optionally the figure."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("root", type=Path, help="results/budget/<name> (bench/study_results.py export)")
    ap.add_argument("--target", type=float, default=0.8)
    ap.add_argument("--figure", type=Path, default=None)
    ap.add_argument("--title", default="PPO, tuned, on Lift's true reward", help="The figure's title.")
    args = ap.parse_args()
    runs = load(args.root)
    if not runs:
        raise SystemExit(f"no kept runs under {args.root}")
    result = budget(runs, args.target)
    (args.root / "budget.json").write_text(json.dumps(result, indent=1))
    print(json.dumps({k: v for k, v in result.items() if k != "curve"}, indent=1))
    if args.figure is not None:
        figure(runs, result, args.figure, args.title)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
