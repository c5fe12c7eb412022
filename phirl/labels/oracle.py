"""The privileged progress oracle of a dataset's task, for simulated annotators."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager

import numpy as np

from phirl.demos.hdf5 import ENV_TYPE_ROBOSUITE, Demo, DemoDataset

#: ``oracle(demo)`` gives that demo's ``state -> progress (0-100)`` function.
DemoOracle = Callable[[Demo], Callable[[np.ndarray], float]]


@contextmanager
def dataset_oracle(dataset: DemoDataset, task: str = "fastlift") -> Iterator[DemoOracle]:
    """Yield a per-demo progress oracle.

    robosuite datasets replay each demo's scene in an env built from ``env_args`` (closed on
    exit); other datasets use the ``task``'s state-vector oracle. Raises ``ValueError`` when the
    task has none.
    """
    if dataset.env_args.get("type") == ENV_TYPE_ROBOSUITE:
        from phirl.demos.replay import env_for_dataset, progress_oracle

        env = env_for_dataset(dataset)
        try:
            yield lambda demo: progress_oracle(env, demo)
        finally:
            env.close()
        return
    from phirl.tasks import resolve_task

    oracle = resolve_task(task).progress_from_state
    if oracle is None:
        raise ValueError(f"task {task!r} has no progress oracle")
    yield lambda _demo: oracle
