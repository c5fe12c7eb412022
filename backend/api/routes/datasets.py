"""Datasets, their demos and segments."""

from __future__ import annotations

import uuid
from pathlib import Path
from typing import Annotated

from fastapi import APIRouter, File, Form, HTTPException, Response, UploadFile, status
from sqlalchemy import select

from backend.api.deps import (
    CurrentAnnotator,
    PageDep,
    PathId,
    Researcher,
    SessionDep,
    SettingsDep,
    server_path,
)
from backend.api.schemas import DatasetCreate, DatasetOut, DemoOut, SegmentOut
from backend.db.models import Annotator, Dataset, DatasetStatus, Demo, JobKind, Segment
from backend.services.datasets import DatasetExistsError, register_dataset, reserve_dataset
from backend.services.jobs import QueueError, create_job, send_all
from phirl.demos.hdf5 import DatasetFormatError
from phirl.demos.importer import check_dataset_name

router = APIRouter(tags=["datasets"])


def get_or_404(session: SessionDep, model: type, item_id: int, what: str) -> object:
    """A row by primary key, or 404 naming what was not found."""
    row = session.get(model, item_id)
    if row is None:
        raise HTTPException(status.HTTP_404_NOT_FOUND, f"{what} {item_id} not found")
    return row


def ready_dataset(session: SessionDep, dataset_id: int) -> Dataset:
    """The dataset, or 404; 409 while a background import is still writing its demos."""
    dataset: Dataset = get_or_404(session, Dataset, dataset_id, "dataset")  # type: ignore[assignment]
    if dataset.status != DatasetStatus.ready:
        raise HTTPException(
            status.HTTP_409_CONFLICT,
            f"dataset {dataset_id} is still importing (job {dataset.import_job_id}); "
            "try again when it is ready",
        )
    return dataset


IMPORTING = {
    status.HTTP_202_ACCEPTED: {
        "model": DatasetOut,
        "description": "A file over PHIRL_IMPORT_INLINE_MB: the dataset is `importing` until its job "
        "(`import_job_id`) ends; it is then `ready`, or gone again if the file was refused.",
    }
}


def _register(
    session: SessionDep,
    settings: SettingsDep,
    who: Annotator,
    response: Response,
    source: Path,
    name: str,
    owned: bool,
) -> Dataset:
    """Register ``source`` now (small) or reserve it for a background import (large; 202).

    ``owned``: the file is an upload of ours, which the import job deletes when it is done.
    """
    max_bytes = settings.max_dataset_gb << 30
    size = source.stat().st_size if source.is_file() else 0  # a missing file: the importer's message
    if size <= settings.import_inline_mb * (1 << 20):
        return register_dataset(session, source, settings.data_dir, name=name, max_bytes=max_bytes)
    check_dataset_name(name)
    # The file's own checks (links, declared sizes, every demo) are the job's: on 70k demos they
    # take longer than a request should, and a refused file leaves nothing either way.
    dataset = reserve_dataset(session, name)
    spec = {"dataset_id": dataset.id, "source": str(source), "delete_source": owned}
    job = create_job(session, JobKind.import_, spec, who)
    dataset.import_job_id = job.id
    try:
        send_all(session, settings.resolved_broker_url, [job])
    except QueueError as exc:
        session.delete(dataset)  # nothing will import it: the name is free again
        session.commit()
        raise HTTPException(status.HTTP_503_SERVICE_UNAVAILABLE, job.error) from exc
    response.status_code = status.HTTP_202_ACCEPTED
    return dataset


@router.post("/datasets", response_model=DatasetOut, status_code=status.HTTP_201_CREATED, responses=IMPORTING)
def create_dataset(
    body: DatasetCreate, session: SessionDep, settings: SettingsDep, who: Researcher, response: Response
) -> Dataset:
    """Register a robomimic-layout HDF5 file that is on the server (checked, copied, segmented)."""
    source = Path(server_path(settings, body.path))
    try:
        return _register(session, settings, who, response, source, body.name or source.stem, owned=False)
    except DatasetExistsError as exc:
        raise HTTPException(status.HTTP_409_CONFLICT, str(exc)) from exc
    except (DatasetFormatError, OSError) as exc:
        raise HTTPException(status.HTTP_400_BAD_REQUEST, str(exc)) from exc


#: Bytes read per chunk while streaming an upload to disk.
CHUNK = 1 << 20


@router.post(
    "/datasets/upload", response_model=DatasetOut, status_code=status.HTTP_201_CREATED, responses=IMPORTING
)
def upload_dataset(
    file: Annotated[UploadFile, File(description="A robomimic-layout HDF5 file.")],
    session: SessionDep,
    settings: SettingsDep,
    who: Researcher,
    response: Response,
    name: Annotated[str | None, Form(max_length=100)] = None,
) -> Dataset:
    """Register an uploaded file (413 past ``PHIRL_MAX_UPLOAD_MB``; a corrupt file is 400, no rows).

    Files over ``PHIRL_IMPORT_INLINE_MB`` are imported by a worker: 202, the dataset ``importing``.
    """
    uploads = settings.data_dir / "uploads"
    uploads.mkdir(parents=True, exist_ok=True)
    tmp = uploads / f"{uuid.uuid4().hex}.hdf5"
    limit = settings.max_upload_mb * (1 << 20)
    stem = (file.filename or "upload").rsplit("/", 1)[-1].removesuffix(".hdf5").removesuffix(
        ".h5"
    ) or "upload"
    queued = False
    try:
        written = 0
        with tmp.open("wb") as out:
            while chunk := file.file.read(CHUNK):
                written += len(chunk)
                if written > limit:
                    raise HTTPException(413, f"upload exceeds {settings.max_upload_mb} MB")
                out.write(chunk)
        dataset = _register(session, settings, who, response, tmp, name or stem, owned=True)
        queued = dataset.status == DatasetStatus.importing
        return dataset
    except DatasetExistsError as exc:
        raise HTTPException(status.HTTP_409_CONFLICT, str(exc)) from exc
    except (DatasetFormatError, OSError) as exc:
        raise HTTPException(status.HTTP_400_BAD_REQUEST, f"{file.filename}: {exc}") from exc
    finally:
        if not queued:
            tmp.unlink(missing_ok=True)  # the registry keeps its own copy; a queued one is the job's


@router.get("/datasets", response_model=list[DatasetOut])
def list_datasets(session: SessionDep, _who: CurrentAnnotator, page: PageDep) -> list[Dataset]:
    """Every registered dataset, paged."""
    return page.rows(session, select(Dataset), Dataset.id)


@router.get("/datasets/{dataset_id}", response_model=DatasetOut)
def get_dataset(dataset_id: PathId, session: SessionDep, _who: CurrentAnnotator) -> object:
    """One dataset."""
    return get_or_404(session, Dataset, dataset_id, "dataset")


@router.get("/datasets/{dataset_id}/demos", response_model=list[DemoOut])
def list_demos(dataset_id: PathId, session: SessionDep, _who: CurrentAnnotator, page: PageDep) -> list[Demo]:
    """The dataset's demos, paged (409 while a background import is still writing them)."""
    ready_dataset(session, dataset_id)
    return page.rows(session, select(Demo).where(Demo.dataset_id == dataset_id), Demo.id)


def segment_out(segment: Segment) -> SegmentOut:
    """A segment's response body."""
    return SegmentOut(
        id=segment.id,
        demo_id=segment.demo_id,
        index=segment.index,
        start_frame=segment.start_frame,
        end_frame=segment.end_frame,
        has_clip=segment.clip is not None,
    )


@router.get("/demos/{demo_id}/segments", response_model=list[SegmentOut])
def list_segments(demo_id: PathId, session: SessionDep, _who: CurrentAnnotator) -> list[SegmentOut]:
    """A demo's segments in frame order."""
    demo = get_or_404(session, Demo, demo_id, "demo")
    return [segment_out(s) for s in demo.segments]  # type: ignore[attr-defined]
