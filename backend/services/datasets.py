"""Registering datasets: the file goes under the data dir (phirl's importer), rows into the DB."""

from __future__ import annotations

import itertools
import os
from pathlib import Path

from sqlalchemy import select
from sqlalchemy.orm import Session

from backend.db.models import Dataset, Demo, Segment
from phirl.demos.hdf5 import MAX_DECLARED_BYTES, read_dataset
from phirl.demos.importer import import_dataset
from phirl.labels.progress import equal_segments

#: Default segments per demo (the paper's 10).
SEGMENTS_PER_DEMO = 10


class DatasetExistsError(ValueError):
    """A dataset of that name is registered already."""


def register_dataset(
    session: Session,
    source: str | os.PathLike[str],
    data_dir: Path,
    name: str | None = None,
    max_bytes: int = MAX_DECLARED_BYTES,
) -> Dataset:
    """Check and copy ``source`` into the registry, then add the dataset, its demos and segments.

    Raises :class:`phirl.demos.hdf5.DatasetFormatError` for a bad file (nothing written; also a
    file with external links or storage, or declaring more than ``max_bytes`` of data) and
    :class:`DatasetExistsError` for a taken name.
    """
    name = name or Path(source).stem
    if session.scalar(select(Dataset).where(Dataset.name == name)) is not None:
        raise DatasetExistsError(f"a dataset named {name!r} exists")
    result = import_dataset(source, data_dir, name=name, force=True, max_bytes=max_bytes)
    return add_dataset_rows(session, result.path, name, result.summary)


def add_dataset_rows(session: Session, path: Path, name: str, summary: dict) -> Dataset:
    """Rows for a file already in the registry: the dataset, its demos, their equal segments."""
    if session.scalar(select(Dataset).where(Dataset.name == name)) is not None:
        raise DatasetExistsError(f"a dataset named {name!r} exists")
    ds = read_dataset(path, load_obs=False)
    dataset = Dataset(
        name=name,
        env_name=ds.env_name,
        env_type=int(ds.env_args.get("type", 0)),
        path=str(path),
        num_demos=len(ds.demos),
        summary=summary,
    )
    for d in ds.demos:
        demo = Demo(name=d.name, length=len(d), operator=d.operator)
        if len(d) >= 2:
            bounds = equal_segments(len(d), SEGMENTS_PER_DEMO)
            demo.segments = [
                Segment(index=i, start_frame=int(a), end_frame=int(b))
                for i, (a, b) in enumerate(itertools.pairwise(bounds))
            ]
        dataset.demos.append(demo)
    session.add(dataset)
    session.flush()
    return dataset
