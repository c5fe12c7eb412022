"""Clips and posters of segments, by id, with HTTP range requests and cache headers."""

from __future__ import annotations

from pathlib import Path

from fastapi import APIRouter, HTTPException, status
from fastapi.responses import FileResponse
from pydantic import BaseModel
from sqlalchemy import select

from backend.api.deps import CurrentAnnotator, PathId, Researcher, SessionDep, SettingsDep, server_path
from backend.api.routes.datasets import get_or_404, ready_dataset
from backend.api.schemas import ServerPath
from backend.db.models import CampaignDemo, CampaignMember, Demo, Role, Segment
from backend.services.clips import ClipsError, link_clips

router = APIRouter(tags=["media"])

#: Clips never change once rendered (a re-render gets new ETags), so browsers may keep them.
CACHE = "private, max-age=86400"


class ClipsLink(BaseModel):
    """A folder written by ``phirl demos render`` on the server."""

    dir: ServerPath


@router.post("/datasets/{dataset_id}/clips")
def attach_clips(
    dataset_id: PathId, body: ClipsLink, session: SessionDep, settings: SettingsDep, _who: Researcher
) -> dict[str, int]:
    """Link a rendered clips folder to the dataset's segments (all of them, or none)."""
    dataset = ready_dataset(session, dataset_id)
    try:
        return {"linked": link_clips(session, dataset, Path(server_path(settings, body.dir)))}
    except (ClipsError, OSError) as exc:
        raise HTTPException(status.HTTP_400_BAD_REQUEST, str(exc)) from exc


def _file(session: SessionDep, segment_id: int, kind: str) -> Path:
    segment = session.get(Segment, segment_id)
    if segment is None:
        raise HTTPException(status.HTTP_404_NOT_FOUND, f"segment {segment_id} not found")
    rel = segment.clip if kind == "clip" else segment.poster
    root = segment.demo.dataset.clips_dir
    if rel is None or root is None:
        raise HTTPException(
            status.HTTP_404_NOT_FOUND, f"segment {segment_id} has no {kind} yet (not rendered)"
        )
    path = (Path(root) / rel).resolve()
    if not path.is_relative_to(Path(root).resolve()) or not path.is_file():
        raise HTTPException(
            status.HTTP_404_NOT_FOUND, f"the {kind} of segment {segment_id} is missing on disk"
        )
    return path


@router.get("/segments/{segment_id}/clip", response_class=FileResponse)
def segment_clip(segment_id: PathId, session: SessionDep, _who: CurrentAnnotator) -> FileResponse:
    """The segment's H.264 MP4 (supports ``Range``: 206 partial content)."""
    return FileResponse(
        _file(session, segment_id, "clip"), media_type="video/mp4", headers={"Cache-Control": CACHE}
    )


@router.get("/segments/{segment_id}/poster", response_class=FileResponse)
def segment_poster(segment_id: PathId, session: SessionDep, _who: CurrentAnnotator) -> FileResponse:
    """The JPEG of the segment's end frame."""
    return FileResponse(
        _file(session, segment_id, "poster"), media_type="image/jpeg", headers={"Cache-Control": CACHE}
    )


@router.get("/demos/{demo_id}/clip", response_class=FileResponse)
def demo_clip(demo_id: PathId, session: SessionDep, who: CurrentAnnotator) -> FileResponse:
    """The whole demo's MP4 (``full.mp4`` of the render).

    Researchers' demo view, and the annotator's lead-in playback for members of a campaign over
    the demo (403 for other annotators).
    """
    demo: Demo = get_or_404(session, Demo, demo_id, "demo")  # type: ignore[assignment]
    if who.role == Role.annotator:
        member = session.scalar(
            select(CampaignDemo.campaign_id)
            .join(CampaignMember, CampaignMember.campaign_id == CampaignDemo.campaign_id)
            .where(CampaignDemo.demo_id == demo.id, CampaignMember.annotator_id == who.id)
            .limit(1)
        )
        if member is None:
            raise HTTPException(status.HTTP_403_FORBIDDEN, f"demo {demo_id} is in none of your campaigns")
    root = demo.dataset.clips_dir
    if root is None:
        raise HTTPException(status.HTTP_404_NOT_FOUND, f"demo {demo_id} has no clip yet (not rendered)")
    path = (Path(root) / demo.name / "full.mp4").resolve()
    if not path.is_relative_to(Path(root).resolve()) or not path.is_file():
        raise HTTPException(status.HTTP_404_NOT_FOUND, f"the clip of demo {demo_id} is missing on disk")
    return FileResponse(path, media_type="video/mp4", headers={"Cache-Control": CACHE})
