"""Can the preference model fit its judge? Segment score "increment" vs "sum" (Christiano et al.).

    python bench/pref_consistency.py [--inits 5] [--steps 300]

Fast task, 36 scripted MH demos (reset seeds 0..35) and 300 random segment pairs judged by the
simulated annotator (more true progress change is preferred, 10% of answers flipped), split
240 / 60. For each score and each of ``--inits`` seeded initialisations the reward net is fit on
the 240 pairs (Pref's loss alone, no RL) and judged on the 60 held-out pairs (accuracy on strict
answers) and on 36 more demos from disjoint scenes (reset seeds 10000..): Spearman of ``g`` with true
progress over all their frames. Prints a table and writes ``bench/out/pref_consistency.json``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

OUT = Path(__file__).resolve().parent / "out"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--inits", type=int, default=5)
    ap.add_argument("--steps", type=int, default=300)
    args = ap.parse_args()
    import torch
    from scipy.stats import spearmanr

    from phirl.algos.preference import Pref, PrefConfig, PreferenceSet
    from phirl.demos.generate import generate_fastlift
    from phirl.labels.preferences import SimulatedPreferenceAnnotator, sample_pairs
    from phirl.rewards.net import RewardNet
    from phirl.tasks import make_env
    from phirl.tasks.fastlift import progress_from_state
    from phirl.train import demo_frames, obs_keys_for

    torch.set_num_threads(1)
    train_ds = generate_fastlift("mh", 36, seed=0)
    held_ds = generate_fastlift("mh", 36, seed=10_000)
    env = make_env("fastlift")
    keys = obs_keys_for(env, train_ds)
    env.close()
    frames = demo_frames(train_ds, keys)
    by_name = train_ds.by_name()
    rng = np.random.default_rng(0)
    judge = SimulatedPreferenceAnnotator(error_rate=0.1)
    pairs = sample_pairs(train_ds.demos, 300, rng)
    labels = [
        judge.judge(p, lambda seg, t: float(progress_from_state(by_name[seg.demo].states[t])), rng)
        for p in pairs
    ]
    fit, test = PreferenceSet.build(frames, labels[:240]), PreferenceSet.build(frames, labels[240:])
    held_obs = np.concatenate([d.flat_obs(keys) for d in held_ds.demos])
    held_truth = np.concatenate(
        [
            [progress_from_state(s) for s in d.states] + [progress_from_state(d.states[-1])]
            for d in held_ds.demos
        ]
    )
    results: dict[str, list[dict[str, float]]] = {}
    for score in ("sum", "increment"):
        results[score] = []
        for init in range(args.inits):
            torch.manual_seed(init)
            net = RewardNet(held_obs.shape[1], 0.99)
            net.fit_normalizer(np.concatenate(list(frames.values())))
            learner = Pref(
                net, fit, PrefConfig(pref_steps=args.steps, lr=1e-3, segment_score=score), seed=init
            )
            learner.steps.run()
            with torch.no_grad():
                g = net.g(torch.as_tensor(held_obs, dtype=torch.float32)).numpy()
            results[score].append(
                {
                    "fit_accuracy": fit.accuracy(net, score),
                    "heldout_pair_accuracy": test.accuracy(net, score),
                    "heldout_spearman": float(spearmanr(g, held_truth).statistic),
                }
            )
    print(
        f"{args.inits} inits x {args.steps} steps; 240 pairs fit, 60 held out; 36 demos from disjoint scenes"
    )
    for score, rows in results.items():
        parts = []
        for key in ("fit_accuracy", "heldout_pair_accuracy", "heldout_spearman"):
            vals = [r[key] for r in rows]
            parts.append(f"{key} {np.mean(vals):.3f} [{min(vals):.3f}, {max(vals):.3f}]")
        print(f"{score:9s} " + "   ".join(parts))
    OUT.mkdir(exist_ok=True)
    (OUT / "pref_consistency.json").write_text(json.dumps({"args": vars(args), "results": results}, indent=2))


if __name__ == "__main__":
    main()
