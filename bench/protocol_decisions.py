"""Issue 14's decisions, read from the runs of ``bench/specs/decisions/*.yaml``.

    python bench/protocol_decisions.py [--root data/experiments/decisions]
        [--out results/protocol_decisions.json]

For each arm (one experiment folder of 5 seeds): the primary metric (final policy's evaluation
return and success over 100 episodes from seed 2,000,000,000, disjoint from the demos' 1000..1059),
the in-training best (secondary), and the learned reward on 30 held-out demos from disjoint scenes
(reset seeds 5000..): Spearman of ``g`` with true progress and with the dense reward, and what the
completion term is about, whether a failed demo earns less in total than a successful one: the AUC
of ``sum of g over a demo's frames`` separating held-out demos that succeed (true final progress
>= 90) from those that fail, and its Spearman with the demo's true return. Each comparison pair
(``COMPARISONS``) gets :func:`phirl.common.stats.compare` on the primary metric.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

#: (question, arm, reference arm)
COMPARISONS = [
    ("entropy: f - log pi vs the old default", "entropy-f-minus-logpi", "entropy-f-noent"),
    ("entropy: f + entropy bonus vs the old default", "entropy-f-entbonus", "entropy-f-noent"),
    ("entropy: no policy term vs the old default", "entropy-f-nopolicyterm", "entropy-f-noent"),
    ("entropy: f + entropy bonus vs f - log pi", "entropy-f-entbonus", "entropy-f-minus-logpi"),
    ("completion: sum_g vs increments", "completion-sum-g", "completion-increments"),
    ("margin: 1% of g's span vs 0.1 absolute", "margin-relative", "completion-increments"),
]


def completion_quality(run: Path, held: object, success: dict[str, bool], returns: dict[str, float]) -> dict:
    """AUC of sum-of-g for success vs failure on held-out demos, and Spearman with true return."""
    from scipy import stats

    from phirl.trained_reward import load_trained_reward

    reward = load_trained_reward(run, held)  # type: ignore[arg-type]
    totals = {d.name: float(reward.g(d.flat_obs(reward.keys)).sum()) for d in reward.demos.demos}
    ok = [totals[n] for n in totals if success[n]]
    bad = [totals[n] for n in totals if not success[n]]
    auc = None
    if ok and bad:
        u = stats.mannwhitneyu(ok, bad, alternative="two-sided").statistic
        auc = float(u / (len(ok) * len(bad)))
    names = sorted(totals)
    rho = float(stats.spearmanr([totals[n] for n in names], [returns[n] for n in names]).statistic)
    return {"sum_g_auc_success": auc, "sum_g_spearman_return": rho}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--root", type=Path, default=Path("data/experiments/decisions"))
    ap.add_argument("--heldout", type=Path, default=Path("data/fastlift_rl_mh-heldout.hdf5"))
    ap.add_argument("--out", type=Path, default=Path("results/protocol_decisions.json"))
    args = ap.parse_args()
    from phirl.common.stats import compare
    from phirl.demos.hdf5 import read_dataset
    from phirl.reward_quality import progress_correlation, true_progress
    from phirl.tasks.fastlift import progress_from_state

    held = read_dataset(args.heldout)
    truth = true_progress(held, "fastlift")
    final = {d.name: float(progress_from_state(d.states[-1])) for d in held.demos}
    success = {n: p >= 90 for n, p in final.items()}
    returns = {d.name: float(np.sum(d.rewards)) for d in held.demos}
    arms: dict[str, dict] = {}
    for folder in sorted(p for p in args.root.iterdir() if (p / "experiment.json").exists()):
        runs = []
        for summary_file in sorted(folder.glob("*/*/seed*/summary.json")):
            run = summary_file.parent
            s = json.loads(summary_file.read_text())
            row = {
                "seed": s["seed"],
                "eval_return": s["eval_return"],
                "eval_success": s["eval_success"],
                "best_eval": s.get("best_eval"),
                **{f"heldout_{k}": v for k, v in progress_correlation(run, held, truth).items()},
                **completion_quality(run, held, success, returns),
            }
            runs.append(row)
        arms[folder.name] = {
            "runs": runs,
            "config": json.loads((folder / "experiment.json").read_text())["spec"],
        }
    table = {}
    for name, arm in arms.items():
        rs = arm["runs"]
        table[name] = {
            "seeds": len(rs),
            **{
                f"{k}_mean": float(np.mean([r[k] for r in rs if r[k] is not None]))
                for k in (
                    "eval_return",
                    "eval_success",
                    "heldout_pooled",
                    "heldout_dense_pooled",
                    "sum_g_auc_success",
                    "sum_g_spearman_return",
                )
            },
            "eval_return_std": float(np.std([r["eval_return"] for r in rs], ddof=1)) if len(rs) > 1 else None,
        }
    tests = []
    for question, a, b in COMPARISONS:
        if a in arms and b in arms:
            ret = compare(
                [r["eval_return"] for r in arms[a]["runs"]], [r["eval_return"] for r in arms[b]["runs"]]
            )
            suc = compare(
                [r["eval_success"] for r in arms[a]["runs"]], [r["eval_success"] for r in arms[b]["runs"]]
            )
            tests.append({"question": question, "arm": a, "reference": b, "return": ret, "success": suc})
    print(
        f"{'arm':26s} seeds  return (mean +- sd)  success  held-out rho(progress) rho(dense)  "
        "AUC(sum g)  rho(sum g, return)"
    )
    for name, t in table.items():
        print(
            f"{name:26s} {t['seeds']:5d}  {t['eval_return_mean']:7.2f} +- {t['eval_return_std'] or 0:6.2f}  "
            f"{t['eval_success_mean']:7.2f}  {t['heldout_pooled_mean']:22.3f} "
            f"{t['heldout_dense_pooled_mean']:10.3f}  "
            f"{t['sum_g_auc_success_mean']:10.3f}  {t['sum_g_spearman_return_mean']:18.3f}"
        )
    for t in tests:
        r = t["return"]
        print(
            f"{t['question']}: return diff {r['diff']:+.2f} [{r['ci_low']:+.2f}, {r['ci_high']:+.2f}], "
            f"g {r['hedges_g']:+.2f}, Welch p {r['p']:.3f}; "
            f"success diff {t['success']['diff']:+.3f} (p {t['success']['p']})"
        )
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(
        json.dumps(
            {
                "held_out": {
                    "file": str(args.heldout),
                    "demos": len(held.demos),
                    "succeed": sum(success.values()),
                },
                "arms": arms,
                "table": table,
                "tests": tests,
            },
            indent=1,
        )
    )
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
