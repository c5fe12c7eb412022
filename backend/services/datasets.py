"""Registering datasets: the file goes under the data dir (phirl's importer), rows into the DB.

Small files are registered inside the request (:func:`register_dataset`). A large one is ingested
in the background by a worker (:func:`ingest_dataset`, an ``import`` job): its dataset row is
reserved at once (``status`` ``importing``, the name taken), and its demos and segments go in
bounded transactions of :data:`ROWS_PER_TRANSACTION` demos, so SQLite's one writer is never held
for longer than a batch and labelling goes on meanwhile. A failed or cancelled import leaves
nothing: :func:`abandon_import` removes its rows and files, and the name is free again.
"""

from __future__ import annotations

import itertools
import os
from collections.abc import Callable, Iterable
from contextlib import AbstractContextManager, nullcontext
from pathlib import Path

from sqlalchemy import delete, insert, select
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session, sessionmaker

from backend.db.models import Dataset, DatasetStatus, Demo, Job, JobStatus, Segment
from backend.db.session import session_scope
from phirl.demos.hdf5 import MAX_DECLARED_BYTES, DemoEntry, read_demo_index
from phirl.demos.importer import datasets_dir, import_dataset
from phirl.labels.progress import equal_segments

#: Default segments per demo (the paper's 10).
SEGMENTS_PER_DEMO = 10

#: Demos (with their segments) written per transaction by a background import: tens of ms of
#: SQLite's write lock each, the longest a label write waits behind an import (500 held it for
#: hundreds of ms under load: docs/BENCHMARKS.md, "Label load").
ROWS_PER_TRANSACTION = 50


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
    entries = read_demo_index(path)
    dataset = Dataset(name=name, status=DatasetStatus.ready, **_described(path, summary, len(entries)))
    session.add(dataset)
    try:
        session.flush()
    except IntegrityError as exc:  # taken between the check and the insert (a reservation)
        raise DatasetExistsError(f"a dataset named {name!r} exists") from exc
    insert_demo_rows(session, dataset.id, entries)
    session.expire(dataset, ["demos"])  # loaded from the rows just written when next read
    return dataset


def _described(path: Path, summary: dict, num_demos: int) -> dict:
    return {
        "env_name": str(summary.get("env_name", "")),
        "env_type": int(summary.get("env_type") or 0),
        "path": str(path),
        "num_demos": num_demos,
        "summary": summary,
    }


def insert_demo_rows(session: Session, dataset_id: int, entries: Iterable[DemoEntry]) -> int:
    """The demos' rows and their equal segments, in two bulk inserts; returns how many demos."""
    entries = list(entries)
    if not entries:
        return 0
    ids = session.scalars(
        insert(Demo).returning(Demo.id, sort_by_parameter_order=True),
        [
            {"dataset_id": dataset_id, "name": e.name, "length": e.length, "operator": e.operator}
            for e in entries
        ],
    ).all()
    segments = [
        {"demo_id": demo_id, "index": i, "start_frame": int(a), "end_frame": int(b)}
        for demo_id, e in zip(ids, entries, strict=True)
        if e.length >= 2
        for i, (a, b) in enumerate(itertools.pairwise(equal_segments(e.length, SEGMENTS_PER_DEMO)))
    ]
    if segments:
        session.execute(insert(Segment), segments)
    return len(entries)


def reserve_dataset(session: Session, name: str) -> Dataset:
    """A dataset row that holds ``name`` while its file is imported in the background."""
    if session.scalar(select(Dataset).where(Dataset.name == name)) is not None:
        raise DatasetExistsError(f"a dataset named {name!r} exists")
    dataset = Dataset(
        name=name, status=DatasetStatus.importing, env_name="", env_type=0, path="", num_demos=0, summary={}
    )
    session.add(dataset)
    try:
        session.flush()
    except IntegrityError as exc:  # taken between the check and the insert
        raise DatasetExistsError(f"a dataset named {name!r} exists") from exc
    return dataset


def ingest_dataset(
    factory: sessionmaker[Session],
    dataset_id: int,
    source: str | os.PathLike[str],
    data_dir: Path,
    max_bytes: int = MAX_DECLARED_BYTES,
    on_progress: Callable[[int, int], None] | None = None,
    batch: int | None = None,
    atomic: Callable[[], AbstractContextManager[object]] = nullcontext,
) -> bool:
    """Import ``source`` into the reserved dataset ``dataset_id`` in bounded transactions.

    The file is checked and copied first (as :func:`register_dataset` does); then rows go in
    ``batch`` demos per transaction, ``on_progress(done, total)`` after each; the dataset becomes
    ``ready`` in the last. Each transaction runs inside ``atomic()`` (the worker's shield: a stop
    waits for a commit to end). Run again after an interruption, it starts over from no rows; on a
    dataset that is ready already (the job was lost after finishing) it does nothing and returns
    False.
    """
    batch = batch or ROWS_PER_TRANSACTION
    with session_scope(factory) as session:
        dataset = session.get(Dataset, dataset_id)
        if dataset is None:
            raise LookupError(f"dataset {dataset_id} not found")
        if dataset.status == DatasetStatus.ready:
            return False
        name = dataset.name
    result = import_dataset(source, data_dir, name=name, force=True, max_bytes=max_bytes)
    entries = read_demo_index(result.path)
    _delete_demo_rows(factory, dataset_id, batch, atomic)
    done = 0
    for start in range(0, len(entries), batch):
        chunk = entries[start : start + batch]
        with atomic(), session_scope(factory) as session:
            done += insert_demo_rows(session, dataset_id, chunk)
        if on_progress is not None:
            on_progress(done, len(entries))
    with atomic(), session_scope(factory) as session:
        dataset = session.get(Dataset, dataset_id)
        if dataset is None:
            raise LookupError(f"dataset {dataset_id} not found")
        for key, value in _described(result.path, result.summary, len(entries)).items():
            setattr(dataset, key, value)
        dataset.status = DatasetStatus.ready
    return True


def abandon_import(
    factory: sessionmaker[Session],
    data_dir: Path,
    dataset_id: int,
    spec: dict,
    atomic: Callable[[], AbstractContextManager[object]] = nullcontext,
) -> bool:
    """An import that will not finish leaves nothing: its rows, registry copy and owned upload.

    Only while the dataset is still ``importing`` (its row is what makes the files under its name
    its own); returns whether there was anything to remove. ``spec`` is the import job's.
    """
    with session_scope(factory) as session:
        dataset = session.get(Dataset, dataset_id)
        if dataset is None or dataset.status != DatasetStatus.importing:
            return False
        name = dataset.name
    for suffix in (".hdf5", ".json"):
        (datasets_dir(data_dir) / f"{name}{suffix}").unlink(missing_ok=True)
    if spec.get("delete_source") and spec.get("source"):
        Path(spec["source"]).unlink(missing_ok=True)
    _delete_demo_rows(factory, dataset_id, ROWS_PER_TRANSACTION, atomic)
    with atomic(), session_scope(factory) as session:
        session.execute(
            delete(Dataset).where(Dataset.id == dataset_id, Dataset.status == DatasetStatus.importing)
        )
    return True


def sweep_abandoned_imports(factory: sessionmaker[Session], data_dir: Path) -> list[int]:
    """:func:`abandon_import` for every importing dataset whose job has ended.

    A job cancelled while queued, cancelled during a worker's shutdown, or failed by the reaper
    after lost workers never reaches its own clean-up; the reapers run this every period.
    """
    with session_scope(factory) as session:
        rows = session.execute(
            select(Dataset.id, Job.spec)
            .join(Job, Job.id == Dataset.import_job_id)
            .where(
                Dataset.status == DatasetStatus.importing,
                Job.status.in_((JobStatus.cancelled, JobStatus.failed, JobStatus.succeeded)),
            )
        ).all()
    return [dataset_id for dataset_id, spec in rows if abandon_import(factory, data_dir, dataset_id, spec)]


def _delete_demo_rows(
    factory: sessionmaker[Session],
    dataset_id: int,
    batch: int,
    atomic: Callable[[], AbstractContextManager[object]] = nullcontext,
) -> None:
    while True:
        with atomic(), session_scope(factory) as session:
            ids = session.scalars(select(Demo.id).where(Demo.dataset_id == dataset_id).limit(batch)).all()
            if not ids:
                return
            session.execute(delete(Segment).where(Segment.demo_id.in_(ids)))
            session.execute(delete(Demo).where(Demo.id.in_(ids)))
