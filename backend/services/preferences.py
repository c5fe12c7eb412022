"""Preference answers as phirl's preference format (``phirl.labels.preferences``)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from sqlalchemy import func, select
from sqlalchemy.orm import Session, aliased

from backend.db.models import Annotator, Choice, Demo, PreferenceLabel, PreferencePair, Segment, Source


def count_answers(session: Session, campaign_id: int, sources: Sequence[Source] | None = None) -> int:
    """How many live answers other than skips :func:`preference_rows` would take (a count)."""
    query = (
        select(func.count(PreferenceLabel.id))
        .join(PreferencePair, PreferencePair.id == PreferenceLabel.pair_id)
        .where(
            PreferencePair.campaign_id == campaign_id,
            PreferenceLabel.deleted_at.is_(None),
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

    Rows are ``{"left", "right", "label", "annotator", "source"}`` (optionally only from ``sources``).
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
        .where(PreferencePair.campaign_id == campaign_id, PreferenceLabel.deleted_at.is_(None))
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
