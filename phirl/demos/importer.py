"""Import a robomimic-layout file: check it, replay its states, register it under the data dir.

Registered datasets live in ``DATA_DIR/datasets/NAME.hdf5`` with ``NAME.json`` beside it (the
summary, the replay check and where it came from). Nothing is written unless every check passes:
a file that is not a robomimic dataset, or lacks ``states``, raises
:class:`~phirl.demos.hdf5.DatasetFormatError` naming what is missing.
"""

from __future__ import annotations

import json
import os
import re
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from phirl.common.files import atomic_path, atomic_write_text
from phirl.demos.hdf5 import (
    ENV_TYPE_ROBOSUITE,
    MAX_DECLARED_BYTES,
    DatasetFormatError,
    check_self_contained,
    read_dataset,
    write_dataset,
)
from phirl.demos.replay import ReplayReport, check_replay, env_for_dataset, replay_observations
from phirl.demos.summary import summarize

#: Largest stored-vs-replayed observation difference accepted without a warning in the record.
REPLAY_TOLERANCE = 1e-6
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,99}$")


@dataclass
class ImportResult:
    """What :func:`import_dataset` registered."""

    name: str
    path: Path
    summary: dict[str, Any]
    replay: ReplayReport | None
    filled_obs: bool


def datasets_dir(data_dir: str | os.PathLike[str]) -> Path:
    """Where registered datasets live."""
    return Path(data_dir) / "datasets"


def check_dataset_name(name: str) -> None:
    """Raise :class:`DatasetFormatError` unless ``name`` can name a registry file."""
    if not _NAME.match(name):
        raise DatasetFormatError(f"dataset name {name!r}: use letters, digits, '_', '-' or '.'")


def import_dataset(
    source: str | os.PathLike[str],
    data_dir: str | os.PathLike[str],
    name: str | None = None,
    check_demos: int = 5,
    force: bool = False,
    max_bytes: int = MAX_DECLARED_BYTES,
) -> ImportResult:
    """Validate ``source``, replay states of up to ``check_demos`` demos, copy it into the registry.

    Files stored without observations (robomimic's raw ``demo.hdf5``) get them recomputed by
    replaying states. Raises ``FileExistsError`` if the name is taken and ``force`` is off, and
    :class:`DatasetFormatError` before reading anything for a file that is not self-contained or
    declares more than ``max_bytes`` of data (:func:`phirl.demos.hdf5.check_self_contained`).
    """
    source = Path(source)
    name = name or source.stem
    check_dataset_name(name)
    dest = datasets_dir(data_dir) / f"{name}.hdf5"
    if dest.exists() and not force:
        raise FileExistsError(f"a dataset named {name!r} is already registered at {dest} (use --force)")
    check_self_contained(source, max_bytes)
    dataset = read_dataset(source)
    replay: ReplayReport | None = None
    filled = False
    if dataset.env_args.get("type") == ENV_TYPE_ROBOSUITE:
        env = env_for_dataset(dataset)
        try:
            with_obs = [d for d in dataset.demos if d.obs]
            if with_obs:
                replay = check_replay(env, with_obs[: max(0, check_demos)])
            missing = [d for d in dataset.demos if not d.obs]
            for demo in missing:
                demo.obs, demo.next_obs = replay_observations(env, demo)
            filled = bool(missing)
        finally:
            env.close()
    summary = summarize(dataset)
    if filled:
        write_dataset(dest, dataset)
    else:
        with atomic_path(dest) as tmp:
            shutil.copyfile(source, tmp)
    record = {
        "name": name,
        "source": str(source.resolve()),
        "summary": summary,
        "filled_obs": filled,
        "replay": None
        if replay is None
        else {
            "demos": replay.demos,
            "max_abs_diff": replay.max_abs_diff,
            "unmatched_keys": replay.unmatched_keys,
            "scenes": replay.scenes,
            "within_tolerance": replay.worst <= REPLAY_TOLERANCE,
        },
    }
    atomic_write_text(dest.with_suffix(".json"), json.dumps(record, indent=2))
    return ImportResult(name, dest, summary, replay, filled)
