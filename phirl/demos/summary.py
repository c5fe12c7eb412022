"""A dataset's summary: demos, lengths and (optionally) success, overall and per mask."""

from __future__ import annotations

from typing import Any

import numpy as np

from phirl.demos.hdf5 import ENV_TYPE_ROBOSUITE, Demo, DemoDataset

#: Masks reported as groups, in this order, when present.
GROUP_MASKS = ("better", "okay", "worse", "train", "valid")


def demo_success(dataset: DemoDataset) -> dict[str, bool]:
    """Per demo, whether it reached the task's success (replays states for robosuite files)."""
    if dataset.env_args.get("type") == ENV_TYPE_ROBOSUITE:
        from phirl.demos.generate import robosuite_demo_succeeded
        from phirl.demos.replay import env_for_dataset

        env = env_for_dataset(dataset)
        try:
            return {d.name: robosuite_demo_succeeded(env, d) for d in dataset.demos}
        finally:
            env.close()
    from phirl.demos.generate import demo_succeeded

    return {d.name: demo_succeeded(d) for d in dataset.demos}


def _group(demos: list[Demo], success: dict[str, bool] | None) -> dict[str, Any]:
    lengths = np.array([len(d) for d in demos])
    return {
        "demos": len(demos),
        "length_mean": float(lengths.mean()),
        "length_std": float(lengths.std()),
        "length_min": int(lengths.min()),
        "length_max": int(lengths.max()),
        "success": None if success is None else float(np.mean([success[d.name] for d in demos])),
    }


def summarize(dataset: DemoDataset, with_success: bool = False) -> dict[str, Any]:
    """Counts and length statistics, overall and for each skill / split mask (JSON-ready)."""
    success = demo_success(dataset) if with_success else None
    by_name = dataset.by_name()
    groups = {"all": _group(dataset.demos, success)}
    for mask in GROUP_MASKS:
        names = [n for n in dataset.masks.get(mask, []) if n in by_name]
        if names:
            groups[mask] = _group([by_name[n] for n in names], success)
    lengths = [len(d) for d in dataset.demos]
    return {
        "env_name": dataset.env_name,
        "env_type": dataset.env_args.get("type"),
        "demos": len(dataset.demos),
        "steps": int(sum(lengths)),
        "length_mean": float(np.mean(lengths)),
        "length_min": int(min(lengths)),
        "length_max": int(max(lengths)),
        "masks": {k: len(v) for k, v in sorted(dataset.masks.items())},
        "obs_keys": sorted(dataset.demos[0].obs),
        "groups": groups,
    }
