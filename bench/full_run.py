"""One full-length PHIRL training run, timed end to end as a user runs it (issue 15).

    MUJOCO_GL=egl python bench/full_run.py [--task lift] [--steps 1280000] [--out FILE.json]

Runs ``phirl train`` (the CLI, library defaults: PPO, 8 envs, the default rollout collector, an
in-training evaluation of 20 episodes every 10 rounds and the final 100) on
``bench/lift_throughput.py``'s small data set (10 scripted MH demos, half labelled by the simulated
annotator), and measures in the same run:

- the wall time from starting the command to its ``summary.json``;
- the physics limit: raw ``substeps x mj_step`` of one core (``bench/env_speed.py``'s
  measurement), just before and just after the run, times the cores; the run's steps/s over it;
- each round's own rate (``metrics.jsonl``), the medians of rounds with and without an
  evaluation;
- the peak of the process tree's summed resident memory (VmRSS, which counts pages shared
  copy-on-write between processes once per process) and of its summed PSS (shared pages divided
  among their processes: the tree's own footprint), sampled every second.

Meant for a quiet machine: anything else running shares the two cores and shows in the numbers.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))  # lift_throughput, a sibling script

from lift_throughput import _rss_mib, make_data, physics_steps_per_s, process_tree


def _pss_mib(pid: int) -> float:
    """A process's proportional set size: its private pages plus its share of shared ones."""
    try:
        for line in Path(f"/proc/{pid}/smaps_rollup").read_text().splitlines():
            if line.startswith("Pss:"):
                return int(line.split()[1]) / 1024
    except OSError:
        pass
    return 0.0


class TreeMemory:
    """The largest summed VmRSS and summed PSS of a process and its descendants, every second.

    The RSS sum counts a page shared by several processes (copy-on-write after a fork) once per
    process; the PSS sum divides it among them, so it is the tree's own footprint.
    """

    def __init__(self, pid: int) -> None:
        self.pid, self.peak, self.peak_pss = pid, 0.0, 0.0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._sample, daemon=True)

    def _sample(self) -> None:
        while not self._stop.is_set():
            tree = process_tree(self.pid)
            self.peak = max(self.peak, sum(_rss_mib(p) for p in tree))
            self.peak_pss = max(self.peak_pss, sum(_pss_mib(p) for p in tree))
            self._stop.wait(1.0)

    def __enter__(self) -> TreeMemory:
        self._thread.start()
        return self

    def __exit__(self, *exc: Any) -> None:
        self._stop.set()
        self._thread.join()


def _cpu_model() -> str:
    for line in Path("/proc/cpuinfo").read_text().splitlines():
        if line.startswith("model name"):
            return line.split(":", 1)[1].strip()
    return platform.processor()


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--task", default="lift", choices=["lift", "can"])
    ap.add_argument("--steps", type=int, default=1_280_000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=Path(__file__).resolve().parent / "out" / "full_run.json")
    ap.add_argument("--physics-steps", type=int, default=2000)
    args = ap.parse_args()
    from phirl.common.vec_env import available_cores
    from phirl.train import code_version

    demos, labels = make_data(args.task, 10)
    cores = available_cores()
    before, substeps = physics_steps_per_s(args.task, args.physics_steps)
    print(f"physics before: {before:.1f} steps/s on one core ({substeps} x mj_step)", flush=True)
    run_dir = Path(tempfile.mkdtemp(prefix="phirl-full-run-"))
    command = [
        sys.executable,
        "-m",
        "phirl.cli",
        "train",
        "--task",
        args.task,
        "--demos",
        str(demos),
        "--labels",
        str(labels),
        "--annotated-fraction",
        "0.5",
        "--steps",
        str(args.steps),
        "--seed",
        str(args.seed),
        "--out",
        str(run_dir / "out"),
    ]
    t0 = time.perf_counter()
    proc = subprocess.Popen(command, env={**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")})
    with TreeMemory(proc.pid) as memory:
        rc = proc.wait()
    wall = time.perf_counter() - t0
    if rc != 0:
        raise SystemExit(f"phirl train exited {rc}")
    after, _ = physics_steps_per_s(args.task, args.physics_steps)
    print(f"physics after: {after:.1f} steps/s on one core", flush=True)
    summary = json.loads((run_dir / "out" / "summary.json").read_text())
    config = json.loads((run_dir / "out" / "config.json").read_text())
    rounds = [json.loads(line) for line in (run_dir / "out" / "metrics.jsonl").read_text().splitlines()]
    every = int(config.get("eval_every") or 0)
    with_eval = [r["fps"] for r in rounds if every and r["round"] % every == 0]
    without = [r["fps"] for r in rounds if not (every and r["round"] % every == 0)]
    physics = (before + after) / 2
    limit = cores * physics
    result = {
        "what": f"one {args.steps:,}-step PHIRL {args.task} run with the default in-training evaluations "
        "and the final 100 episodes, timed end to end (issue 15)",
        "command": "MUJOCO_GL=egl python bench/full_run.py " + " ".join(sys.argv[1:]),
        "train_command": " ".join(command[2:]),
        "machine": f"{platform.node()}: {cores} cores, {_cpu_model()}",
        "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
        "code_version": code_version(),
        "wall_s": round(wall, 1),
        "wall_min": round(wall / 60, 2),
        "train_time_s": summary["train_time_s"],
        "trainer_steps_per_s": summary["steps_per_s"],
        "collector": summary.get("collector"),
        "rounds": len(rounds),
        "round_fps_median_without_evaluation": round(statistics.median(without), 1) if without else None,
        "round_fps_median_with_evaluation": round(statistics.median(with_eval), 1) if with_eval else None,
        "peak_rss_sum_mib": round(memory.peak),
        "peak_pss_sum_mib": round(memory.peak_pss),
        "physics_one_core_steps_per_s_before": round(before, 1),
        "physics_one_core_steps_per_s_after": round(after, 1),
        "physics_limit_steps_per_s": round(limit, 1),
        "training_over_limit_whole_run": round(args.steps / wall / limit, 3),
        "training_over_limit_median_round": round(statistics.median(without) / limit, 3) if without else None,
        "final_eval": {
            "return": summary["eval_return"],
            "success": summary["eval_success"],
            "episodes": summary["eval_episodes"],
        },
        "final_eval_note": "10 scripted MH demos, half labelled by the simulated annotator: a timing run, "
        "not a study result",
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=1) + "\n")
    print(json.dumps(result, indent=1))
    print(
        f"{args.steps:,} steps in {wall / 60:.1f} min wall; training / physics limit over the whole run: "
        f"{result['training_over_limit_whole_run']:.3f}"
    )


if __name__ == "__main__":
    main()
