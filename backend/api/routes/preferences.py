"""Preference labels: answer a pair (idempotent), undo, review and exclude, export in phirl's format."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, HTTPException, Query, status
from fastapi.encoders import jsonable_encoder
from fastapi.responses import JSONResponse
from sqlalchemy import select
from sqlalchemy.exc import IntegrityError

from backend.api.deps import CurrentAnnotator, PageDep, PathId, Researcher, SessionDep
from backend.api.idempotency import IdempotencyKey, created, replay, scoped_key
from backend.api.routes.campaigns import get_campaign, labelling_campaign
from backend.api.schemas import (
    INT_MAX,
    LabelExclusion,
    PreferenceCreate,
    PreferenceOut,
    PreferenceReviewed,
    PreferenceRow,
)
from backend.db.models import (
    Campaign,
    Choice,
    Mode,
    PreferenceLabel,
    PreferencePair,
    utcnow,
)
from backend.services.preferences import answer_table, exclude_preference, include_preference, preference_rows

router = APIRouter(tags=["preferences"])


@router.post("/labels/preference", response_model=PreferenceOut, status_code=status.HTTP_201_CREATED)
def submit_preference(
    body: PreferenceCreate,
    session: SessionDep,
    who: CurrentAnnotator,
    idempotency_key: IdempotencyKey = None,
) -> JSONResponse:
    """Answer a pair: left, right, equal or skip.

    A retry with the same ``Idempotency-Key`` returns the first result.
    """
    key = scoped_key("preference", idempotency_key)
    if (first := replay(session, who, key)) is not None:
        return first
    pair = session.get(PreferencePair, body.pair_id)
    if pair is None:
        raise HTTPException(status.HTTP_404_NOT_FOUND, f"pair {body.pair_id} not found")
    labelling_campaign(session, pair.campaign_id, who, Mode.preference)
    already = session.scalar(
        select(PreferenceLabel.id).where(
            PreferenceLabel.pair_id == pair.id,
            PreferenceLabel.annotator_id == who.id,
            PreferenceLabel.deleted_at.is_(None),
        )
    )
    if already is not None:
        raise HTTPException(
            status.HTTP_409_CONFLICT, f"you answered pair {pair.id} already (label {already})"
        )
    label = PreferenceLabel(pair_id=pair.id, annotator_id=who.id, choice=body.choice)
    try:
        with session.begin_nested():  # the unique index decides between concurrent submits
            session.add(label)
    except IntegrityError:
        if (first := replay(session, who, key)) is not None:
            return first  # a retry with the same key raced its original
        raise HTTPException(status.HTTP_409_CONFLICT, f"you answered pair {pair.id} already") from None
    return created(session, who, key, jsonable_encoder(PreferenceOut.model_validate(label)))


@router.get("/labels/preference", response_model=list[PreferenceOut])
def my_preferences(
    campaign_id: Annotated[int, Query(ge=1, le=INT_MAX)],
    session: SessionDep,
    who: CurrentAnnotator,
    page: PageDep,
) -> list[PreferenceLabel]:
    """The caller's live answers in a preference campaign, newest first (the app's undo), paged."""
    labelling_campaign(session, campaign_id, who, Mode.preference)
    query = (
        select(PreferenceLabel)
        .join(PreferencePair, PreferencePair.id == PreferenceLabel.pair_id)
        .where(
            PreferencePair.campaign_id == campaign_id,
            PreferenceLabel.annotator_id == who.id,
            PreferenceLabel.deleted_at.is_(None),
        )
    )
    return list(page.rows(session, query, PreferenceLabel.id, newest_first=True))


@router.delete("/labels/preference/{label_id}", response_model=PreferenceOut)
def undo_preference(label_id: PathId, session: SessionDep, who: CurrentAnnotator) -> PreferenceLabel:
    """Undo one's own answer (kept, no longer counted)."""
    label = session.get(PreferenceLabel, label_id)
    if label is None:
        raise HTTPException(status.HTTP_404_NOT_FOUND, f"label {label_id} not found")
    if label.annotator_id != who.id:
        raise HTTPException(status.HTTP_403_FORBIDDEN, f"label {label_id} is not yours")
    if label.deleted_at is None:
        label.deleted_at = utcnow()
        session.flush()
    return label


@router.get("/campaigns/{campaign_id}/preferences")
def export_preferences(campaign_id: PathId, session: SessionDep, who: Researcher) -> dict:
    """Every live answer in phirl's preference format (``phirl.labels.preferences``)."""
    campaign: Campaign = get_campaign(session, campaign_id, who)
    rows, _ids = preference_rows(session, campaign.id)
    return {"pairs": rows}


@router.get("/campaigns/{campaign_id}/preference-table", response_model=list[PreferenceRow])
def campaign_preference_table(
    campaign_id: PathId, session: SessionDep, who: Researcher, page: PageDep
) -> list[PreferenceRow]:
    """A campaign's live answers with both segments and the annotator (the dashboard's table), paged."""
    get_campaign(session, campaign_id, who)
    return [PreferenceRow(**row) for row in answer_table(session, campaign_id, page)]


def _answer(session: SessionDep, label_id: int, who: Researcher) -> PreferenceLabel:
    label = session.get(PreferenceLabel, label_id)
    if label is None:
        raise HTTPException(status.HTTP_404_NOT_FOUND, f"answer {label_id} not found")
    if label.deleted_at is not None:
        raise HTTPException(status.HTTP_409_CONFLICT, f"answer {label_id} was undone")
    return label


@router.post("/labels/preference/{label_id}/exclude", response_model=PreferenceReviewed)
def exclude_answer(
    label_id: PathId, body: LabelExclusion, session: SessionDep, who: Researcher
) -> PreferenceLabel:
    """Leave an answer out of training (and of the JSON export), with who did it and why.

    The reason is kept while the answer stays excluded (preference answers keep no history:
    :func:`include_answer` clears it).
    """
    label = _answer(session, label_id, who)
    if label.excluded_at is not None:
        raise HTTPException(status.HTTP_409_CONFLICT, f"answer {label_id} is excluded already")
    if label.choice == Choice.skip:
        raise HTTPException(status.HTTP_409_CONFLICT, f"answer {label_id} is a skip, which never trains")
    exclude_preference(label, body.reason, who)
    session.flush()
    return label


@router.post("/labels/preference/{label_id}/include", response_model=PreferenceReviewed)
def include_answer(label_id: PathId, session: SessionDep, who: Researcher) -> PreferenceLabel:
    """Take an excluded answer back into training."""
    label = _answer(session, label_id, who)
    if label.excluded_at is None:
        raise HTTPException(status.HTTP_409_CONFLICT, f"answer {label_id} is not excluded")
    include_preference(label)
    session.flush()
    return label
