"""Data for the fast-task studies (bench/specs/fastlift_*.yaml): RL-expert MH demos, labels, pairs.

    python bench/fastlift_grid_data.py [--demos 60] [--heldout 30] [--pairs 300] [--out data] [--reuse]

``--reuse`` keeps the two demo files if they exist (the experts' training is the slow part) and
writes the labels and pairs again; the same arguments give the same files either way.

Writes, under ``--out``:

* ``fastlift_rl_mh.hdf5``: MH-style demos from three PPO experts of graded training (as
  ``bench/airl_vs_phirl.py --source rl`` makes them), reset seeds 1000.. (recorded per demo);
* ``fastlift_rl_mh-heldout.hdf5``: ``--heldout`` demos of the same experts from disjoint scenes
  (reset seeds 5000..) and with their own names (``heldout_i``), never trained on: the
  reward-quality yardstick;
* ``fastlift_rl_mh-labels/``: progress labels of one simulated annotator (true progress, noise 3,
  rounded to 5), and ``fastlift_rl_mh-labels-panel/`` from a heterogeneous simulated panel
  (``phirl.labels.simulated.SimulatedPanel``: four annotators with their own scale, offset, noise
  and rounding, demo i labelled by annotator i mod 4; ``fastlift_rl_mh-labels-panel.json`` lists them);
* ``fastlift_rl_mh-prefs.json``: segment pairs judged from true progress change (10% of answers
  flipped), and ``fastlift_rl_mh-heldout-prefs.json``, pairs of held-out demos judged the same way.

Final evaluation (seeds from 2,000,000,000) and in-training selection (from 1,000,000,000) never
start in these scenes.
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import asdict
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from airl_vs_phirl import rl_mh


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--demos", type=int, default=60)
    ap.add_argument("--heldout", type=int, default=30)
    ap.add_argument("--pairs", type=int, default=300)
    ap.add_argument("--out", type=Path, default=Path("data"))
    ap.add_argument("--reuse", action="store_true", help="keep existing demo files, relabel only")
    args = ap.parse_args()
    from phirl.demos.hdf5 import read_dataset, write_dataset
    from phirl.labels.preferences import SimulatedPreferenceAnnotator, sample_pairs, write_preferences
    from phirl.labels.reference_json import write_labels
    from phirl.labels.simulated import SimulatedAnnotator, SimulatedPanel
    from phirl.tasks.fastlift import progress_from_state

    args.out.mkdir(parents=True, exist_ok=True)
    files = args.out / "fastlift_rl_mh.hdf5", args.out / "fastlift_rl_mh-heldout.hdf5"
    if args.reuse and all(f.exists() for f in files):
        ds, held = read_dataset(files[0]), read_dataset(files[1])
    else:
        ds, held = rl_mh(args.demos, heldout=args.heldout)
        write_dataset(files[0], ds)
    # held out in names as well as scenes: no label or pair keyed by name can mix the two sets
    for i, d in enumerate(held.demos):
        d.name = f"heldout_{i}"
    held.masks = {k: [f"heldout_{n.split('_')[-1]}" for n in v] for k, v in held.masks.items()}
    write_dataset(files[1], held)
    rng = np.random.default_rng(0)
    ann = SimulatedAnnotator(noise=3.0, rounding=5.0)
    write_labels(
        args.out / "fastlift_rl_mh-labels", [ann.annotate(d, progress_from_state, rng) for d in ds.demos]
    )
    panel = SimulatedPanel(size=4, seed=0)
    labels_dir = args.out / "fastlift_rl_mh-labels-panel"
    write_labels(
        labels_dir, panel.annotate_all(ds.demos, lambda d: progress_from_state, np.random.default_rng(1))
    )
    (args.out / "fastlift_rl_mh-labels-panel.json").write_text(
        json.dumps({"panel": asdict(panel), "members": [asdict(a) for a in panel.annotators()]}, indent=2)
    )
    judge = SimulatedPreferenceAnnotator(error_rate=0.1)
    for data, name, num in ((ds, "prefs", args.pairs), (held, "heldout-prefs", args.pairs // 2)):
        by_name = data.by_name()
        pairs = sample_pairs(data.demos, num, rng)
        judged = [
            judge.judge(p, lambda seg, t, b=by_name: float(progress_from_state(b[seg.demo].states[t])), rng)
            for p in pairs
        ]
        write_preferences(args.out / f"fastlift_rl_mh-{name}.json", judged)
    print(
        f"wrote {len(ds.demos)} demos (+{len(held.demos)} held out), "
        f"their labels and judged pairs to {args.out}"
    )


if __name__ == "__main__":
    main()
