"""Datasets, their demos and segments."""

from __future__ import annotations

import uuid
from typing import Annotated

from fastapi import APIRouter, File, Form, HTTPException, UploadFile, status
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
from backend.db.models import Dataset, Demo, Segment
from backend.services.datasets import DatasetExistsError, register_dataset
from phirl.demos.hdf5 import DatasetFormatError

router = APIRouter(tags=["datasets"])


def get_or_404(session: SessionDep, model: type, item_id: int, what: str) -> object:
    """A row by primary key, or 404 naming what was not found."""
    row = session.get(model, item_id)
    if row is None:
        raise HTTPException(status.HTTP_404_NOT_FOUND, f"{what} {item_id} not found")
    return row


@router.post("/datasets", response_model=DatasetOut, status_code=status.HTTP_201_CREATED)
def create_dataset(
    body: DatasetCreate, session: SessionDep, settings: SettingsDep, _who: Researcher
) -> Dataset:
    """Register a robomimic-layout HDF5 file that is on the server (checked, copied, segmented)."""
    try:
        return register_dataset(
            session,
            server_path(settings, body.path),
            settings.data_dir,
            name=body.name,
            max_bytes=settings.max_dataset_gb << 30,
        )
    except DatasetExistsError as exc:
        raise HTTPException(status.HTTP_409_CONFLICT, str(exc)) from exc
    except (DatasetFormatError, OSError) as exc:
        raise HTTPException(status.HTTP_400_BAD_REQUEST, str(exc)) from exc


#: Bytes read per chunk while streaming an upload to disk.
CHUNK = 1 << 20


@router.post("/datasets/upload", response_model=DatasetOut, status_code=status.HTTP_201_CREATED)
def upload_dataset(
    file: Annotated[UploadFile, File(description="A robomimic-layout HDF5 file.")],
    session: SessionDep,
    settings: SettingsDep,
    _who: Researcher,
    name: Annotated[str | None, Form(max_length=100)] = None,
) -> Dataset:
    """Register an uploaded file (413 past ``PHIRL_MAX_UPLOAD_MB``; a corrupt file is 400, no rows)."""
    uploads = settings.data_dir / "uploads"
    uploads.mkdir(parents=True, exist_ok=True)
    tmp = uploads / f"{uuid.uuid4().hex}.hdf5"
    limit = settings.max_upload_mb * (1 << 20)
    stem = (file.filename or "upload").rsplit("/", 1)[-1].removesuffix(".hdf5").removesuffix(
        ".h5"
    ) or "upload"
    try:
        written = 0
        with tmp.open("wb") as out:
            while chunk := file.file.read(CHUNK):
                written += len(chunk)
                if written > limit:
                    raise HTTPException(413, f"upload exceeds {settings.max_upload_mb} MB")
                out.write(chunk)
        return register_dataset(
            session, tmp, settings.data_dir, name=name or stem, max_bytes=settings.max_dataset_gb << 30
        )
    except DatasetExistsError as exc:
        raise HTTPException(status.HTTP_409_CONFLICT, str(exc)) from exc
    except (DatasetFormatError, OSError) as exc:
        raise HTTPException(status.HTTP_400_BAD_REQUEST, f"{file.filename}: {exc}") from exc
    finally:
        tmp.unlink(missing_ok=True)  # the registry keeps its own copy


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
    """The dataset's demos, paged."""
    get_or_404(session, Dataset, dataset_id, "dataset")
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
