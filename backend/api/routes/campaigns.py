"""Campaigns (researchers) and the annotator's queue."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, HTTPException, Query, Response, status
from pydantic import Field
from sqlalchemy import func, select
from sqlalchemy.orm import Session, object_session

from backend.api.deps import CurrentAnnotator, PathId, Researcher, SessionDep
from backend.api.routes.datasets import ready_dataset, segment_out
from backend.api.schemas import (
    INT_MAX,
    CampaignChoiceOut,
    CampaignCreate,
    CampaignMembers,
    CampaignOut,
    DemoOut,
    ExampleFrame,
    PairItem,
    QueueItem,
)
from backend.db.models import (
    Annotator,
    Campaign,
    CampaignDemo,
    Demo,
    Mode,
    PreferenceLabel,
    PreferencePair,
    ProgressLabel,
    Role,
    Segment,
)
from backend.services.active import (
    add_choices,
    campaign_budget,
    campaign_choices,
    labellable,
    start_choices,
    waiting_for_round,
)
from backend.services.agreement import campaign_agreement
from backend.services.campaigns import (
    choose_demos,
    is_member,
    make_pairs,
    next_pair,
    next_segment,
    preference_coverage,
)
from phirl.labels.active import Choice as DemoChoice

router = APIRouter(tags=["campaigns"])

#: Seconds an annotator's app waits before asking again while an active campaign's next round is
#: chosen (the workers' ranker looks every 2 s).
WAIT_S = 3


def clipless_segments(session: Session, campaign_ids: list[int]) -> dict[int, int]:
    """Per campaign: its demos' default segments that have no clip (one grouped query)."""
    if not campaign_ids:
        return {}
    rows = session.execute(
        select(CampaignDemo.campaign_id, func.count(Segment.id))
        .join(Segment, Segment.demo_id == CampaignDemo.demo_id)
        .where(
            CampaignDemo.campaign_id.in_(campaign_ids),
            Segment.index.is_not(None),
            Segment.clip.is_(None),
        )
        .group_by(CampaignDemo.campaign_id)
    )
    return {int(cid): int(n) for cid, n in rows}


def default_segments(session: Session, demo_id: int) -> int:
    """How many default (equal) segments a demo has: the app's "segment 3 of 10"."""
    count = select(func.count()).where(Segment.demo_id == demo_id, Segment.index.is_not(None))
    return int(session.scalar(count) or 0)


def campaign_out(c: Campaign, clipless: int | None = None, reviewer: bool = True) -> CampaignOut:
    """A campaign's response body (``clipless``: its segments without a clip, if known).

    ``reviewer=False`` (an annotator reading it): without the gold rate.
    """
    if clipless is None:
        session = object_session(c)
        clipless = clipless_segments(session, [c.id]).get(c.id, 0) if session is not None else 0
    warnings = []
    if clipless:
        warnings.append(
            f"{clipless} segment(s) of this campaign's demos have no clip yet: annotators cannot "
            "label them until clips are rendered or linked to the dataset."
        )
    return CampaignOut(
        id=c.id,
        name=c.name,
        dataset_id=c.dataset_id,
        mode=c.mode,
        fraction=c.fraction,
        seed=c.seed,
        k=c.k,
        blind=c.blind,
        min_dwell_ms=c.min_dwell_ms,
        slider_start=c.slider_start,
        instructions=c.instructions,
        example_0_segment_id=c.example_0_segment_id,
        example_100_segment_id=c.example_100_segment_id,
        selection=c.selection,
        gold_rate=c.gold_rate if reviewer else None,
        budget=c.budget if c.budget is not None else len(c.demos),
        demo_ids=[d.id for d in c.demos],
        member_ids=[m.id for m in c.members],
        segments_without_clip=clipless,
        warnings=warnings,
    )


def _example_segment(demos: list[Demo], frame: ExampleFrame, field: str) -> int:
    """The id of the dataset segment an instructions example names (422 if it has none)."""
    demo = next((d for d in demos if d.name == frame.demo), None)
    if demo is None:
        raise HTTPException(422, f"{field}: the dataset has no demo {frame.demo!r}")
    segment = next((s for s in demo.segments if s.index == frame.segment - 1), None)
    if segment is None:
        count = sum(1 for s in demo.segments if s.index is not None)
        raise HTTPException(422, f"{field}: demo {frame.demo!r} has {count} segments, not {frame.segment}")
    return segment.id


def _members(session: SessionDep, ids: list[int]) -> list[Annotator]:
    found = {a.id: a for a in session.scalars(select(Annotator).where(Annotator.id.in_(ids)))}
    missing = sorted(set(ids) - set(found))
    if missing:
        raise HTTPException(status.HTTP_404_NOT_FOUND, f"annotators not found: {missing}")
    return [found[i] for i in dict.fromkeys(ids)]


@router.post("/campaigns", response_model=CampaignOut, status_code=status.HTTP_201_CREATED)
def create_campaign(body: CampaignCreate, session: SessionDep, who: Researcher) -> CampaignOut:
    """A campaign over a seeded random fraction of a dataset's demos, or an explicit list."""
    dataset = ready_dataset(session, body.dataset_id)
    demos = list(dataset.demos)
    if body.demo_names is not None:
        by_name = {d.name: d for d in demos}
        unknown = [n for n in body.demo_names if n not in by_name]
        if unknown:
            raise HTTPException(
                status.HTTP_404_NOT_FOUND, f"demos not in dataset {dataset.name!r}: {unknown}"
            )
        named = [by_name[n] for n in dict.fromkeys(body.demo_names)]
        chosen = [(d, DemoChoice(d.name, "named", None, 0)) for d in sorted(named, key=lambda d: d.id)]
        budget = len(chosen)
    elif body.selection == "active":
        # a share of the demos annotators can label (where the dataset has clips, those with them)
        budget = campaign_budget(float(body.fraction or 0.0), len(labellable(session, dataset.id)))
        chosen = start_choices(session, dataset.id, budget, body.seed)
    else:
        picked = choose_demos(demos, float(body.fraction or 0.0), body.seed)
        criterion = "all" if len(picked) == len(demos) else "random"
        chosen = [(d, DemoChoice(d.name, criterion, None, 0)) for d in sorted(picked, key=lambda d: d.id)]
        budget = len(chosen)
    examples = {
        name: _example_segment(demos, frame, name)
        for name, frame in (("example_0", body.example_0), ("example_100", body.example_100))
        if frame is not None
    }
    campaign = Campaign(
        name=body.name,
        dataset_id=dataset.id,
        mode=body.mode,
        fraction=body.fraction,
        seed=body.seed,
        k=body.k,
        blind=body.blind,
        min_dwell_ms=body.min_dwell_ms,
        slider_start=body.slider_start,
        instructions=body.instructions,
        example_0_segment_id=examples.get("example_0"),
        example_100_segment_id=examples.get("example_100"),
        selection=body.selection,
        budget=budget,
        gold_rate=body.gold_rate,
        created_by=who.id,
    )
    campaign.members = _members(session, body.members)
    session.add(campaign)
    session.flush()
    add_choices(session, campaign, chosen)
    session.expire(campaign, ["demos"])
    if campaign.mode == Mode.preference:
        try:
            make_pairs(session, campaign, body.pairs)
        except ValueError as exc:
            raise HTTPException(422, str(exc)) from exc
    return campaign_out(campaign)


@router.get("/campaigns", response_model=list[CampaignOut])
def list_campaigns(session: SessionDep, who: CurrentAnnotator) -> list[CampaignOut]:
    """Researchers see every campaign; annotators the ones they belong to."""
    rows = session.scalars(select(Campaign).order_by(Campaign.id))
    shown = [c for c in rows if who.role != Role.annotator or is_member(c, who)]
    clipless = clipless_segments(session, [c.id for c in shown])
    return [campaign_out(c, clipless.get(c.id, 0), who.role != Role.annotator) for c in shown]


def get_campaign(session: SessionDep, campaign_id: int, who: Annotator) -> Campaign:
    """A campaign the caller may see: 404 if unknown, 403 for an annotator outside it."""
    campaign = session.get(Campaign, campaign_id)
    if campaign is None:
        raise HTTPException(status.HTTP_404_NOT_FOUND, f"campaign {campaign_id} not found")
    if who.role == Role.annotator and not is_member(campaign, who):
        raise HTTPException(status.HTTP_403_FORBIDDEN, f"you are not a member of campaign {campaign_id}")
    return campaign


def labelling_campaign(session: SessionDep, campaign_id: int, who: Annotator, mode: Mode) -> Campaign:
    """A campaign the caller labels in: 404 unknown, 403 not a member, 409 the other mode."""
    campaign = get_campaign(session, campaign_id, who)
    if not is_member(campaign, who):
        raise HTTPException(status.HTTP_403_FORBIDDEN, f"you are not a member of campaign {campaign_id}")
    if campaign.mode != mode:
        other = "preferences" if campaign.mode == Mode.preference else "progress labels"
        raise HTTPException(status.HTTP_409_CONFLICT, f"campaign {campaign_id} collects {other}")
    return campaign


@router.get("/campaigns/{campaign_id}", response_model=CampaignOut)
def read_campaign(campaign_id: PathId, session: SessionDep, who: CurrentAnnotator) -> CampaignOut:
    """One campaign."""
    return campaign_out(get_campaign(session, campaign_id, who), reviewer=who.role != Role.annotator)


@router.post("/campaigns/{campaign_id}/members", response_model=CampaignOut)
def add_members(
    campaign_id: PathId, body: CampaignMembers, session: SessionDep, who: Researcher
) -> CampaignOut:
    """Let more annotators label in a campaign."""
    campaign = get_campaign(session, campaign_id, who)
    current = {m.id for m in campaign.members}
    campaign.members.extend(a for a in _members(session, body.annotator_ids) if a.id not in current)
    session.flush()
    return campaign_out(campaign)


@router.delete("/campaigns/{campaign_id}/members/{annotator_id}", response_model=CampaignOut)
def remove_member(
    campaign_id: PathId, annotator_id: PathId, session: SessionDep, who: Researcher
) -> CampaignOut:
    """Stop an annotator labelling in a campaign (their labels stay); 404 if not a member."""
    campaign = get_campaign(session, campaign_id, who)
    kept = [m for m in campaign.members if m.id != annotator_id]
    if len(kept) == len(campaign.members):
        raise HTTPException(
            status.HTTP_404_NOT_FOUND, f"annotator {annotator_id} is not a member of campaign {campaign_id}"
        )
    campaign.members = kept
    session.flush()
    return campaign_out(campaign)


@router.get("/campaigns/{campaign_id}/coverage")
def coverage(campaign_id: PathId, session: SessionDep, who: Researcher) -> dict[str, float | int]:
    """How far a campaign is, labels up to k per item over items x k.

    Items are segments (progress) or pairs (preference, where skips are no answer).
    """
    campaign = get_campaign(session, campaign_id, who)
    if campaign.mode == Mode.preference:
        return preference_coverage(session, campaign)
    return campaign_agreement(session, campaign)["coverage"]


@router.get("/campaigns/{campaign_id}/choices", response_model=list[CampaignChoiceOut])
def choices(campaign_id: PathId, session: SessionDep, who: Researcher) -> list[CampaignChoiceOut]:
    """The campaign's demos in queue order, each with why it was chosen and its labelled segments.

    For an active campaign, the rounds so far: a seeded random start, then the demos a
    progress-model ensemble disagreed on most (added by the workers as labels arrive).
    """
    campaign = get_campaign(session, campaign_id, who)
    return [CampaignChoiceOut(**row) for row in campaign_choices(session, campaign)]


@router.get("/campaigns/{campaign_id}/agreement")
def agreement(campaign_id: PathId, session: SessionDep, who: Researcher) -> dict:
    """Krippendorff's alpha (interval), each annotator's offset and scale, coverage.

    Offset and scale fit each annotator's values to the mean of the others'; coverage counts
    labels up to k per segment, over segments x k.
    """
    return campaign_agreement(session, get_campaign(session, campaign_id, who))


@router.get(
    "/queue/next",
    response_model=QueueItem,
    responses={
        204: {
            "description": "Nothing left for you; with Retry-After, an active campaign's next demos are "
            "being chosen: ask again then",
            "headers": {"Retry-After": {"description": "seconds", "schema": {"type": "integer"}}},
        }
    },
)
def queue_next(
    campaign_id: Annotated[int, Query(ge=1, le=INT_MAX)],
    session: SessionDep,
    who: CurrentAnnotator,
    exclude: Annotated[list[Annotated[int, Field(ge=1, le=INT_MAX)]], Query(max_length=1000)] = [],  # noqa: B006
) -> QueueItem | Response:
    """The caller's next segment in a progress campaign (204 when nothing is left for them).

    ``exclude`` segment ids are passed over (skipped ones; the app looks one ahead with it). A 204
    with ``Retry-After`` means "wait": an active campaign's next demos are being chosen.
    """
    campaign = labelling_campaign(session, campaign_id, who, Mode.progress)
    segment, remaining = next_segment(session, campaign, who, exclude)
    if segment is None:
        if waiting_for_round(session, campaign):
            # an active campaign choosing its next round (the workers' ranker): ask again soon
            return Response(status_code=status.HTTP_204_NO_CONTENT, headers={"Retry-After": str(WAIT_S)})
        return Response(status_code=status.HTTP_204_NO_CONTENT)
    others = None
    if not campaign.blind:
        others = list(
            session.scalars(
                select(ProgressLabel.value).where(
                    ProgressLabel.segment_id == segment.id,
                    ProgressLabel.campaign_id == campaign.id,
                    ProgressLabel.deleted_at.is_(None),
                )
            )
        )
    demo = session.get(Demo, segment.demo_id)
    previous = None
    if segment.index:
        previous = session.scalar(
            select(ProgressLabel.value)
            .join(Segment, Segment.id == ProgressLabel.segment_id)
            .where(
                Segment.demo_id == segment.demo_id,
                Segment.index == segment.index - 1,
                ProgressLabel.campaign_id == campaign.id,
                ProgressLabel.annotator_id == who.id,
                ProgressLabel.deleted_at.is_(None),
            )
        )
    return QueueItem(
        campaign_id=campaign.id,
        segment=segment_out(segment),
        demo=DemoOut.model_validate(demo),
        others=others,
        remaining=remaining,
        done=session.scalar(
            select(func.count()).where(
                ProgressLabel.campaign_id == campaign.id,
                ProgressLabel.annotator_id == who.id,
                ProgressLabel.deleted_at.is_(None),
            )
        )
        or 0,
        segments_in_demo=default_segments(session, segment.demo_id),
        previous_value=previous,
    )


@router.get(
    "/queue/next-pair", response_model=PairItem, responses={204: {"description": "Nothing left for you"}}
)
def queue_next_pair(
    campaign_id: Annotated[int, Query(ge=1, le=INT_MAX)], session: SessionDep, who: CurrentAnnotator
) -> PairItem | Response:
    """The caller's next pair in a preference campaign (204 when nothing is left for them)."""
    campaign = labelling_campaign(session, campaign_id, who, Mode.preference)
    pair, remaining = next_pair(session, campaign, who)
    if pair is None:
        return Response(status_code=status.HTTP_204_NO_CONTENT)
    left, right = session.get(Segment, pair.left_segment_id), session.get(Segment, pair.right_segment_id)

    return PairItem(
        campaign_id=campaign.id,
        pair_id=pair.id,
        left=segment_out(left),
        right=segment_out(right),
        left_demo=DemoOut.model_validate(session.get(Demo, left.demo_id)),
        right_demo=DemoOut.model_validate(session.get(Demo, right.demo_id)),
        left_of=default_segments(session, left.demo_id),
        right_of=default_segments(session, right.demo_id),
        remaining=remaining,
        done=session.scalar(
            select(func.count())
            .select_from(PreferenceLabel)
            .join(PreferencePair, PreferencePair.id == PreferenceLabel.pair_id)
            .where(
                PreferencePair.campaign_id == campaign.id,
                PreferenceLabel.annotator_id == who.id,
                PreferenceLabel.deleted_at.is_(None),
            )
        )
        or 0,
    )
