"""Keep a study's small per-run summaries in the repository, and rebuild its report from them.

    python bench/study_results.py export data/experiments/fastlift-grid results/fastlift-grid
    python bench/study_results.py report results/fastlift-grid [--figure docs/img/fastlift_grid.png]

``export`` copies, for every finished run of an experiment folder, one JSON file
``<dataset>/<variant>/seed<k>.json`` with the run's config, its summary (final evaluation,
seeds, label hash, code version) and its evaluation curve (the metrics lines that evaluated), and
the experiment's spec as ``experiment.json``: a few kB a run, never checkpoints, policies or
datasets. Run it as runs land; it only adds and refreshes files. ``report`` aggregates those files
with ``phirl.experiment.aggregate`` (the same table ``phirl experiment report`` makes from the
run folders) into ``report.json`` and ``report.md`` beside them, and the paper-style figure to
``--figure``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def export(exp: Path, dest: Path) -> int:
    """Copy every finished run's summary, config and evaluation curve; returns how many."""
    manifest = json.loads((exp / "experiment.json").read_text())
    dest.mkdir(parents=True, exist_ok=True)
    (dest / "experiment.json").write_text(json.dumps(manifest, indent=1))
    n = 0
    for entry in manifest["runs"]:
        run = exp / entry["path"]
        if not (run / "summary.json").exists():
            continue
        lines = [json.loads(x) for x in (run / "metrics.jsonl").read_text().splitlines() if x.strip()]
        keep = ("round", "steps", "eval_return", "eval_success", "train_env_return", "disc_acc", "align_loss")
        curve = [{k: ln[k] for k in keep if k in ln} for ln in lines if "eval_return" in ln]
        record = {
            "path": entry["path"],
            "variant": entry["variant"],
            "config": json.loads((run / "config.json").read_text()),
            "summary": json.loads((run / "summary.json").read_text()),
            "curve": curve,
        }
        target = dest / f"{entry['path']}.json"
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_text(json.dumps(record, indent=1))
        n += 1
    return n


def report(dest: Path, figure: Path | None = None) -> dict:
    """The experiment's report from the kept summaries (runs not kept count as missing)."""
    from phirl.experiment import report as experiment_report

    def kept(root: Path, path: str) -> dict | None:
        record = root / f"{path}.json"
        return json.loads(record.read_text())["summary"] if record.exists() else None

    return experiment_report(dest, plot=figure is not None, summary_of=kept, figure=figure)


def main() -> int:
    ap = argparse.ArgumentParser()
    sub = ap.add_subparsers(dest="cmd", required=True)
    e = sub.add_parser("export")
    e.add_argument("experiment", type=Path)
    e.add_argument("dest", type=Path)
    r = sub.add_parser("report")
    r.add_argument("dest", type=Path)
    r.add_argument("--figure", type=Path, default=None)
    args = ap.parse_args()
    if args.cmd == "export":
        print(f"kept {export(args.experiment, args.dest)} runs in {args.dest}")
    else:
        result = report(args.dest, args.figure)
        print((args.dest / "report.md").read_text())
        print(f"{result['missing_runs']} runs not kept yet")
    return 0


if __name__ == "__main__":
    sys.exit(main())
