"""Preference answers: phirl's preference format (``phirl.labels.preferences``), review, exclusion."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from sqlalchemy import func, select
from sqlalchemy.orm import Session, aliased

from backend.db.models import (
    Annotator,
    Choice,
    Demo,
    PreferenceLabel,
    PreferencePair,
    Segment,
    Source,
    utcnow,
)


def count_answers(session: Session, campaign_id: int, sources: Sequence[Source] | None = None) -> int:
    """How many live, not excluded answers other than skips :func:`preference_rows` would take."""
    query = (
        select(func.count(PreferenceLabel.id))
        .join(PreferencePair, PreferencePair.id == PreferenceLabel.pair_id)
        .where(
            PreferencePair.campaign_id == campaign_id,
            PreferenceLabel.deleted_at.is_(None),
            PreferenceLabel.excluded_at.is_(None),
            PreferenceLabel.choice != Choice.skip,
        )
    )
    if sources is not None:
        query = query.where(PreferenceLabel.source.in_(list(sources)))
    return int(session.scalar(query) or 0)


def preference_rows(
    session: Session, campaign_id: int, sources: Sequence[Source] | None = None
) -> tuple[list[dict[str, Any]], list[int]]:
    """A campaign's live answers as preference rows, and their label ids, in answer order.

    Rows are ``{"left", "right", "label", "annotator", "source"}`` (optionally only from ``sources``);
    answers a researcher excluded are left out (training and the JSON export take these rows).
    """
    left_seg, right_seg = aliased(Segment), aliased(Segment)
    left_demo, right_demo = aliased(Demo), aliased(Demo)
    query = (
        select(PreferenceLabel, Annotator.name, left_seg, left_demo.name, right_seg, right_demo.name)
        .join(PreferencePair, PreferencePair.id == PreferenceLabel.pair_id)
        .join(Annotator, Annotator.id == PreferenceLabel.annotator_id)
        .join(left_seg, left_seg.id == PreferencePair.left_segment_id)
        .join(left_demo, left_demo.id == left_seg.demo_id)
        .join(right_seg, right_seg.id == PreferencePair.right_segment_id)
        .join(right_demo, right_demo.id == right_seg.demo_id)
        .where(
            PreferencePair.campaign_id == campaign_id,
            PreferenceLabel.deleted_at.is_(None),
            PreferenceLabel.excluded_at.is_(None),
        )
        .order_by(PreferenceLabel.id)
    )
    if sources is not None:
        query = query.where(PreferenceLabel.source.in_(list(sources)))
    rows, ids = [], []
    for label, annotator, lseg, lname, rseg, rname in session.execute(query):
        rows.append(
            {
                "left": {"demo": lname, "start_step": lseg.start_frame, "end_step": lseg.end_frame},
                "right": {"demo": rname, "start_step": rseg.start_frame, "end_step": rseg.end_frame},
                "label": label.choice.value,
                "annotator": annotator,
                "source": label.source.value,
            }
        )
        ids.append(int(label.id))
    return rows, ids


def exclude_preference(label: PreferenceLabel, reason: str, by: Annotator) -> None:
    """Leave an answer out of training and the JSON export, recording who and why."""
    label.excluded_at = utcnow()
    label.excluded_reason = reason
    label.excluded_by_id = by.id


def include_preference(label: PreferenceLabel) -> None:
    """Undo :func:`exclude_preference` (answers keep no history: the reason is cleared).

    An excluded answer still counts as given for the pair queue's ``k``, coverage and member
    progress, as an excluded progress label does: exclusion is a researcher's decision about
    training, not a request for another answer.
    """
    label.excluded_at = None
    label.excluded_reason = None
    label.excluded_by_id = None


def answer_table(session: Session, campaign_id: int, page: Any) -> list[dict[str, Any]]:
    """A campaign's live answers (skips and exclusions included) with both sides, in ``page``."""
    query = (
        select(PreferenceLabel)
        .join(PreferencePair, PreferencePair.id == PreferenceLabel.pair_id)
        .where(PreferencePair.campaign_id == campaign_id, PreferenceLabel.deleted_at.is_(None))
    )
    labels = page.rows(session, query, PreferenceLabel.id)
    pairs = {
        p.id: p
        for p in session.scalars(
            select(PreferencePair).where(PreferencePair.id.in_({x.pair_id for x in labels}))
        )
    }
    segment_ids = {s for p in pairs.values() for s in (p.left_segment_id, p.right_segment_id)}
    segments = {s.id: s for s in session.scalars(select(Segment).where(Segment.id.in_(segment_ids)))}
    demos = dict(
        session.execute(
            select(Demo.id, Demo.name).where(Demo.id.in_({s.demo_id for s in segments.values()}))
        ).all()
    )
    who = {x.annotator_id for x in labels}
    names = dict(session.execute(select(Annotator.id, Annotator.name).where(Annotator.id.in_(who))).all())

    def side(segment_id: int) -> dict[str, Any]:
        seg = segments[segment_id]
        return {
            "segment_id": seg.id,
            "demo": demos[seg.demo_id],
            "segment_index": seg.index,
            "start_frame": seg.start_frame,
            "end_frame": seg.end_frame,
        }

    return [
        {
            "id": x.id,
            "pair_id": x.pair_id,
            "left": side(pairs[x.pair_id].left_segment_id),
            "right": side(pairs[x.pair_id].right_segment_id),
            "annotator_id": x.annotator_id,
            "annotator": names[x.annotator_id],
            "choice": x.choice,
            "source": x.source,
            "created_at": x.created_at,
            "excluded": x.excluded_at is not None,
            "excluded_reason": x.excluded_reason,
        }
        for x in labels
    ]
