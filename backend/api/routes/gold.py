"""Gold items (researchers): set them and the rate, list them, and score the annotators on them."""

from __future__ import annotations

from fastapi import APIRouter, HTTPException, status
from sqlalchemy import func, select

from backend.api.deps import PathId, Researcher, SessionDep
from backend.api.routes.campaigns import get_campaign
from backend.api.schemas import GoldItemOut, GoldSet
from backend.db.models import Campaign, Demo, GoldItem, Mode, Segment
from backend.services.gold import (
    GoldError,
    gold_report,
    reference_from_file,
    reference_from_labels,
    segment_problems,
    set_gold,
)
from phirl.labels.reference_json import LabelFormatError, parse_each

router = APIRouter(tags=["gold"])


def _progress_campaign(session: SessionDep, campaign_id: int, who: Researcher) -> Campaign:
    campaign = get_campaign(session, campaign_id, who)
    if campaign.mode != Mode.progress:
        raise HTTPException(
            status.HTTP_409_CONFLICT, f"campaign {campaign_id} collects preferences: gold items are progress"
        )
    return campaign


def body_items(body: GoldSet) -> list[tuple[int, float]]:
    """The request's own ``items``, as (segment id, value)."""
    return [(i.segment_id, i.value) for i in body.items]


def _count(session: SessionDep, campaign_id: int) -> int:
    return int(session.scalar(select(func.count()).where(GoldItem.campaign_id == campaign_id)) or 0)


@router.post("/campaigns/{campaign_id}/gold")
def put_gold(
    campaign_id: PathId, body: GoldSet, session: SessionDep, who: Researcher
) -> dict[str, float | int]:
    """Mark segments of the campaign's demos with a reference progress, and/or set the gold rate.

    ``from_annotator`` takes that account's live labels in the campaign as the reference (a
    researcher labels a few segments in the annotation app, then makes them gold); ``reference``
    takes reference-format labels (``{demo: [segments]}``: each segment's end progress). Where
    several give a segment, ``items`` win over ``reference``, and both over ``from_annotator``.
    All or nothing: a segment outside the campaign's demos, or a reference segment that is not
    one of the campaign's, refuses the whole request (422, every problem listed).
    """
    campaign = _progress_campaign(session, campaign_id, who)
    if not campaign.blind:
        raise HTTPException(
            status.HTTP_409_CONFLICT,
            f"campaign {campaign_id} is not blind: its annotators see others' labels, which would show "
            "them the gold items' reference values; gold needs a blind campaign",
        )
    taken: list[tuple[int, float]] = []
    if body.from_annotator is not None:
        taken = reference_from_labels(session, campaign, body.from_annotator)
        if not taken:
            raise HTTPException(
                status.HTTP_422_UNPROCESSABLE_CONTENT,
                f"annotator {body.from_annotator} has no live labels in campaign {campaign.id} "
                "to take as gold",
            )
    imported: list[tuple[int, float]] = []
    problems: list[str] = []
    if body.reference is not None:
        # every problem at once: each demo's format, then how the well-formed ones fit the campaign
        parsed, problems = parse_each(body.reference, "reference")
        try:
            imported = reference_from_file(session, campaign, parsed)
        except GoldError as exc:
            problems += exc.problems
        if not problems and not imported:
            problems.append("the reference holds no segments")
    problems += segment_problems(session, campaign, [segment_id for segment_id, _ in body_items(body)])
    if problems:
        raise HTTPException(status.HTTP_422_UNPROCESSABLE_CONTENT, str(LabelFormatError(problems)))
    given = imported + body_items(body)
    items = taken + given  # a segment given twice takes its last value: 'items', then 'reference'
    source: dict[int, int] = {}
    if body.from_annotator is not None:
        source = {segment_id: body.from_annotator for segment_id, _ in taken}
    for segment_id, _ in given:  # a value not from the account's labels has no source
        source.pop(segment_id, None)
    try:
        count = set_gold(session, campaign, items, who, source) if items else _count(session, campaign.id)
    except GoldError as exc:
        raise HTTPException(status.HTTP_422_UNPROCESSABLE_CONTENT, str(exc)) from exc
    if body.rate is not None:
        campaign.gold_rate = body.rate
    session.flush()
    return {"campaign_id": campaign.id, "items": count, "gold_rate": campaign.gold_rate}


@router.get("/campaigns/{campaign_id}/gold", response_model=list[GoldItemOut])
def list_gold(campaign_id: PathId, session: SessionDep, who: Researcher) -> list[GoldItemOut]:
    """The campaign's gold items (researchers only: annotators are not told which items are gold)."""
    campaign = _progress_campaign(session, campaign_id, who)
    rows = session.execute(
        select(GoldItem.segment_id, Demo.name, Segment.index, GoldItem.value)
        .join(Segment, Segment.id == GoldItem.segment_id)
        .join(Demo, Demo.id == Segment.demo_id)
        .where(GoldItem.campaign_id == campaign.id)
        .order_by(GoldItem.id)
    )
    return [GoldItemOut(segment_id=s, demo=d, index=i, value=v) for s, d, i, v in rows]


@router.get("/campaigns/{campaign_id}/gold-report")
def report(campaign_id: PathId, session: SessionDep, who: Researcher) -> dict:
    """Each annotator scored on the gold items.

    Mean (absolute) error, offset and scale of ``label ~ scale * gold + offset``, and the error in
    blocks of 10 labels over time (drift); the worst first.
    """
    return gold_report(session, _progress_campaign(session, campaign_id, who))


@router.delete("/campaigns/{campaign_id}/gold/{segment_id}")
def delete_gold(
    campaign_id: PathId, segment_id: PathId, session: SessionDep, who: Researcher
) -> dict[str, int]:
    """Stop using a segment as gold (its labels stay, as labels; they are no longer scored)."""
    campaign = _progress_campaign(session, campaign_id, who)
    item = session.scalars(
        select(GoldItem).where(GoldItem.campaign_id == campaign.id, GoldItem.segment_id == segment_id)
    ).first()
    if item is None:
        raise HTTPException(
            status.HTTP_404_NOT_FOUND, f"segment {segment_id} is not a gold item of campaign {campaign_id}"
        )
    session.delete(item)
    session.flush()
    return {"campaign_id": campaign.id, "items": _count(session, campaign.id)}
