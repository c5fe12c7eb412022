"""PHIRL against AIRL paired by seed, from a study's kept run summaries: statistics and a figure.

    python bench/study_paired.py results/study/lift_mh_sac/mh200 [--figure docs/img/study_lift_mh_sac.png]

Reads ``ROOT/{airl,phirl}/seed*.json`` (``bench/study_results.py export``'s records), pairs the
runs by seed and, for the primary metric (the final policy's return and success over its
evaluation episodes), gives each method's mean and sample sd (ddof 1), the paired difference
PHIRL - AIRL with its 95% t interval, the paired t and p, d_z (mean difference over the sd of the
differences), Welch's t and p and Hedges' g as if the arms were independent, how many pairs a
paired t-test would need for 80% power at two-sided alpha 0.05 if the true effect were the
observed d_z (post hoc: an optimistic guide), and the count of pairs each way. Writes
``ROOT/paired.json``; with ``--figure``, a PNG: the in-training evaluations (mean +- sd over
seeds) beside each seed's final return, AIRL to PHIRL.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
from scipy import stats

METHODS = ("airl", "phirl")


def load(root: Path, method: str) -> dict[int, dict[str, Any]]:
    """Seed -> the kept record (config, summary, curve) of each finished run of ``method``."""
    out = {}
    for path in sorted((root / method).glob("seed*.json")):
        record = json.loads(path.read_text())
        out[int(record["summary"]["seed"])] = record
    return out


def pairs_for_power(dz: float, power: float = 0.8, alpha: float = 0.05, most: int = 10_000) -> int | None:
    """The fewest pairs at which a two-sided paired t-test detects ``dz`` with ``power``."""
    if not math.isfinite(dz) or dz == 0:
        return None
    for n in range(2, most):
        df = n - 1
        crit = stats.t.ppf(1 - alpha / 2, df)
        nc = abs(dz) * math.sqrt(n)
        if stats.nct.sf(crit, df, nc) + stats.nct.cdf(-crit, df, nc) >= power:
            return n
    return None


def paired(x: np.ndarray, y: np.ndarray) -> dict[str, Any]:
    """``y - x`` paired by position, and the independent-arms view of the same numbers."""
    d = y - x
    n = len(d)
    mean, sd = float(d.mean()), float(d.std(ddof=1))
    se = sd / math.sqrt(n)
    half = float(stats.t.ppf(0.975, n - 1)) * se
    t = mean / se if se > 0 else math.nan
    p = float(2 * stats.t.sf(abs(t), n - 1)) if se > 0 else math.nan
    dz = mean / sd if sd > 0 else math.nan
    welch = stats.ttest_ind(y, x, equal_var=False)
    pooled = math.sqrt((x.var(ddof=1) + y.var(ddof=1)) / 2)
    g = (y.mean() - x.mean()) / pooled * (1 - 3 / (4 * (2 * n - 2) - 1)) if pooled > 0 else math.nan
    return {
        "pairs": n,
        "airl_mean": float(x.mean()),
        "airl_sd": float(x.std(ddof=1)),
        "phirl_mean": float(y.mean()),
        "phirl_sd": float(y.std(ddof=1)),
        "diff_mean": mean,
        "diff_sd": sd,
        "diff_ci95": [mean - half, mean + half],
        "paired_t": t,
        "paired_df": n - 1,
        "paired_p": p,
        "d_z": dz,
        "welch_t": float(welch.statistic),
        "welch_p": float(welch.pvalue),
        "hedges_g": float(g),
        "pairs_for_80pct_power": pairs_for_power(dz),
        "phirl_ahead": int((d > 0).sum()),
        "phirl_behind": int((d < 0).sum()),
        "level": int((d == 0).sum()),
    }


def figure(runs: dict[str, dict[int, dict[str, Any]]], seeds: list[int], path: Path) -> None:
    """In-training evaluations (mean +- sd over seeds) and each seed's final return, AIRL to PHIRL."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    colours = {"airl": "#c52457", "phirl": "#2457c5"}
    fig, (left, right) = plt.subplots(1, 2, figsize=(10, 4), gridspec_kw={"width_ratios": [3, 2]})
    for method in METHODS:
        curves = [runs[method][s]["curve"] for s in seeds]
        steps = sorted({c["steps"] for curve in curves for c in curve})
        table = np.array(
            [
                [next((c["eval_return"] for c in curve if c["steps"] == x), np.nan) for x in steps]
                for curve in curves
            ]
        )
        mean, sd = np.nanmean(table, axis=0), np.nanstd(table, axis=0, ddof=1)
        xs = np.array(steps) / 1000
        label = f"{method.upper()} (mean of {len(seeds)})"
        left.plot(xs, mean, marker="o", color=colours[method], label=label)
        left.fill_between(xs, mean - sd, mean + sd, color=colours[method], alpha=0.15)
    left.set_xlabel("env steps (thousands)")
    left.set_ylabel("in-training return (20 selection episodes)")
    left.set_title("Learning curves (band: sd over seeds)")
    left.legend(loc="lower right")
    finals = {m: np.array([runs[m][s]["summary"]["eval_return"] for s in seeds]) for m in METHODS}
    for i, s in enumerate(seeds):
        a, p = finals["airl"][i], finals["phirl"][i]
        right.plot([0, 1], [a, p], color="#2457c5" if p > a else "#c52457", alpha=0.6)
        right.annotate(str(s), (1.03, p), fontsize=7, va="center")
    for j, m in enumerate(METHODS):
        right.scatter(np.full(len(seeds), j), finals[m], color=colours[m], zorder=3, s=18)
        right.errorbar(
            j + (-0.12 if j == 0 else 0.12),
            finals[m].mean(),
            yerr=finals[m].std(ddof=1),
            fmt="D",
            color="black",
            capsize=4,
        )
    right.set_xticks([0, 1], ["AIRL", "PHIRL"])
    right.set_xlim(-0.4, 1.3)
    right.set_ylabel("final return (100 evaluation episodes)")
    right.set_title("Final policy per seed (line: a pair)")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("root", type=Path, help="a dataset folder of a study's kept runs (airl/, phirl/)")
    ap.add_argument("--figure", type=Path, default=None)
    args = ap.parse_args()
    runs = {m: load(args.root, m) for m in METHODS}
    seeds = sorted(set(runs["airl"]) & set(runs["phirl"]))
    if len(seeds) < 2:
        raise SystemExit(f"{args.root}: {len(seeds)} paired seeds; at least 2 are needed")
    result: dict[str, Any] = {"seeds": seeds}
    for key, name in (("eval_return", "return"), ("eval_success", "success")):
        x = np.array([runs["airl"][s]["summary"][key] for s in seeds], dtype=float)
        y = np.array([runs["phirl"][s]["summary"][key] for s in seeds], dtype=float)
        result[name] = paired(x, y)
        result[name]["per_seed"] = {str(s): {"airl": x[i], "phirl": y[i]} for i, s in enumerate(seeds)}
        r = result[name]
        print(
            f"{name}: AIRL {r['airl_mean']:.4g} +- {r['airl_sd']:.4g}, PHIRL {r['phirl_mean']:.4g} +- "
            f"{r['phirl_sd']:.4g}; PHIRL - AIRL {r['diff_mean']:+.4g} (95% CI {r['diff_ci95'][0]:+.4g} to "
            f"{r['diff_ci95'][1]:+.4g}), paired t {r['paired_t']:.3f} ({r['paired_df']} df), p "
            f"{r['paired_p']:.3g}, d_z {r['d_z']:.3f}; Welch t {r['welch_t']:.3f}, p {r['welch_p']:.3g}, "
            f"Hedges' g {r['hedges_g']:.3f}; pairs for 80% power at that d_z: {r['pairs_for_80pct_power']}; "
            f"PHIRL ahead in {r['phirl_ahead']}, behind in {r['phirl_behind']}, level in {r['level']}"
        )
    (args.root / "paired.json").write_text(json.dumps(result, indent=1))
    if args.figure is not None:
        figure(runs, seeds, args.figure)
        print(f"figure: {args.figure}")


if __name__ == "__main__":
    main()
