"""Gold items (issue 20): segments with a reference progress, mixed into queues, each label scored.

A researcher marks segments of a campaign's demos with the progress they should get
(:func:`set_gold`), and only in blind campaigns (others' labels would show the reference). The
queue then gives each annotator a gold item at the campaign's ``gold_rate`` (:func:`gold_turn`:
a seeded draw on how many labels the annotator has given, which nothing they send can move, so a
reload serves what it served before, and an annotator can see at most the one gold item due next
without labelling it), unmarked: the item, the counts and the campaign an annotator reads look
as for any other item. An attentive annotator can still notice a segment served out of its
demo's order. :func:`gold_report` scores every annotator's
labels of gold items: the error, the offset and scale of ``label ~ scale * gold + offset`` (the
agreement panel's fit, against the reference instead of the others' mean), and the error over
time in blocks, to see drift.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from datetime import datetime
from typing import Any

import numpy as np
from sqlalchemy import Select, and_, func, select
from sqlalchemy.orm import Session, selectinload

from backend.db.models import (
    Annotator,
    Campaign,
    CampaignDemo,
    Demo,
    GoldItem,
    ProgressLabel,
    Segment,
    utcnow,
)
from phirl.labels.progress import DemoProgress

#: The stream of gold turns (``numpy.random.default_rng([seed, GOLD, annotator, position])``).
GOLD = 0x474F4C44
#: Demos whose misfitting reference segments a refusal spells out (the rest are counted).
SHOWN_DEMOS = 20
#: Gold labels per block of the drift view.
DRIFT_BLOCK = 10


class GoldError(ValueError):
    """Gold items that cannot be: ``problems`` says which and why."""

    def __init__(self, problems: list[str]) -> None:
        super().__init__("; ".join(problems))
        self.problems = problems


def segment_problems(session: Session, campaign: Campaign, ids: Sequence[int]) -> list[str]:
    """Why segments ``ids`` cannot be the campaign's gold items (not its demos' default segments)."""
    wanted = sorted(set(ids))
    if not wanted:
        return []
    allowed = set(
        session.scalars(
            select(Segment.id)
            .join(
                CampaignDemo,
                and_(CampaignDemo.demo_id == Segment.demo_id, CampaignDemo.campaign_id == campaign.id),
            )
            .where(Segment.id.in_(wanted), Segment.index.is_not(None))
        )
    )
    bad = [i for i in wanted if i not in allowed]
    if not bad:
        return []
    shown = ", ".join(map(str, bad[:20])) + (f" and {len(bad) - 20} more" if len(bad) > 20 else "")
    return [f"segments {shown} are not segments of campaign {campaign.id}'s demos"]


def set_gold(
    session: Session,
    campaign: Campaign,
    items: Sequence[tuple[int, float]],
    who: Annotator,
    source: dict[int, int] | None = None,
) -> int:
    """Mark segments of the campaign's demos with a reference progress (a value again: replaced).

    ``source``: segment id -> the account whose label gave the value (their own labels of it are
    then not scored). All or nothing: :class:`GoldError` lists every segment that is not one of
    the campaign's demos' default segments (:func:`segment_problems`). Returns how many items the
    campaign has afterwards.
    """
    source = source or {}
    problems = segment_problems(session, campaign, [segment_id for segment_id, _ in items])
    if problems:
        raise GoldError(problems)
    existing = {
        g.segment_id: g for g in session.scalars(select(GoldItem).where(GoldItem.campaign_id == campaign.id))
    }
    for segment_id, value in items:
        if segment_id not in existing:
            existing[segment_id] = GoldItem(campaign_id=campaign.id, segment_id=segment_id, created_by=who.id)
            session.add(existing[segment_id])
        existing[segment_id].value = float(value)
        existing[segment_id].source_annotator_id = source.get(segment_id)
    session.flush()
    return len(existing)


def reference_from_labels(session: Session, campaign: Campaign, annotator_id: int) -> list[tuple[int, float]]:
    """One account's live labels in the campaign, as ``(segment id, value)`` gold items."""
    rows = session.execute(
        select(ProgressLabel.segment_id, ProgressLabel.value)
        .where(
            ProgressLabel.campaign_id == campaign.id,
            ProgressLabel.annotator_id == annotator_id,
            ProgressLabel.deleted_at.is_(None),
        )
        .order_by(ProgressLabel.segment_id)
    )
    return [(int(s), float(v)) for s, v in rows]


def reference_from_file(
    session: Session, campaign: Campaign, labels: Mapping[str, DemoProgress]
) -> list[tuple[int, float]]:
    """Reference-format labels (``{demo: [segments]}``) as gold items: each segment's end progress.

    Every segment must be one of the campaign's own (a campaign demo's default ten, matched by
    their first and last frames), so that a gold value means what an annotator's label of the
    same item means. :class:`GoldError` lists every problem: demos not in the campaign, segments
    with other boundaries.
    """
    demos = {
        d.name: d
        for d in session.scalars(
            select(Demo)
            .join(CampaignDemo, CampaignDemo.demo_id == Demo.id)
            .where(CampaignDemo.campaign_id == campaign.id, Demo.name.in_(list(labels)))
            .options(selectinload(Demo.segments))  # one query for every demo's segments
        )
    }
    problems: list[str] = []
    outside = sorted(set(labels) - set(demos))
    if outside:
        shown = ", ".join(outside[:5]) + (f" and {len(outside) - 5} more" if len(outside) > 5 else "")
        problems.append(f"{len(outside)} demos are not in campaign {campaign.id}: {shown}")
    items: list[tuple[int, float]] = []
    misfits: list[str] = []
    for name, progress in labels.items():
        demo = demos.get(name)
        if demo is None:
            continue
        own = {(s.start_frame, s.end_frame): s for s in demo.segments if s.index is not None}
        wrong: list[str] = []
        for i, seg in enumerate(progress.segments):
            segment = own.get((seg.start_step, seg.end_step))
            if segment is None:
                wrong.append(f"{i} (frames {seg.start_step}-{seg.end_step})")
            else:
                items.append((segment.id, float(seg.end_progress)))
        if wrong:
            frames = ", ".join(f"{a}-{b}" for a, b in sorted(own))
            many = len(wrong) > 1
            misfits.append(
                f"{name}: segment{'s' if many else ''} {', '.join(wrong)} {'are' if many else 'is'} "
                f"not one of the campaign's segments of this demo ({frames})"
            )
    if misfits:
        more = len(misfits) - SHOWN_DEMOS
        problems += misfits[:SHOWN_DEMOS] + (
            [f"and {more} more demos whose segments do not fit"] if more > 0 else []
        )
    if problems:
        raise GoldError(problems)
    return items


def gold_turn(campaign: Campaign, annotator_id: int, position: int) -> bool:
    """Whether the annotator's queue item at ``position`` (labels given so far) is a gold item."""
    if campaign.gold_rate <= 0:
        return False
    draw = np.random.default_rng([int(campaign.seed), GOLD, int(annotator_id), int(position)]).random()
    return bool(draw < campaign.gold_rate)


def count_gold_left(
    session: Session, campaign: Campaign, annotator: Annotator, due: Select[Any]
) -> tuple[int, int]:
    """The caller's gold items not labelled yet, and how many of them are outside their queue.

    Those outside the regular queue (``due``) are extra to what it counts.
    """
    mine = select(ProgressLabel.segment_id).where(
        ProgressLabel.campaign_id == campaign.id,
        ProgressLabel.annotator_id == annotator.id,
        ProgressLabel.deleted_at.is_(None),
    )
    outside = GoldItem.segment_id.not_in(due)
    left, extra = session.execute(
        select(func.count(GoldItem.id), func.count(GoldItem.id).filter(outside)).where(
            GoldItem.campaign_id == campaign.id, GoldItem.segment_id.not_in(mine)
        )
    ).one()
    return int(left or 0), int(extra or 0)


def next_gold(
    session: Session, campaign: Campaign, annotator: Annotator, exclude: Sequence[int]
) -> Segment | None:
    """The first gold segment (by id) the caller has no live label of, outside ``exclude``."""
    mine = select(ProgressLabel.segment_id).where(
        ProgressLabel.campaign_id == campaign.id,
        ProgressLabel.annotator_id == annotator.id,
        ProgressLabel.deleted_at.is_(None),
    )
    query = (
        select(Segment)
        .join(GoldItem, GoldItem.segment_id == Segment.id)
        .where(GoldItem.campaign_id == campaign.id, Segment.id.not_in(mine))
        .order_by(GoldItem.id)
    )
    if exclude:
        query = query.where(Segment.id.not_in(list(exclude)))
    return session.scalars(query.limit(1)).first()


@dataclass(frozen=True)
class GoldLabel:
    """One annotator's label of a gold item."""

    annotator_id: int
    value: float
    gold: float
    at: datetime


def _fit(values: np.ndarray, gold: np.ndarray) -> tuple[float | None, float | None]:
    """``value ~ scale * gold + offset`` by least squares (None where the gold values do not vary)."""
    if len(values) < 2 or np.ptp(gold) == 0:
        return None, None
    scale, offset = np.polyfit(gold, values, 1)
    return float(offset), float(scale)


def score_annotator(labels: Sequence[GoldLabel], block: int = DRIFT_BLOCK) -> dict[str, object]:
    """Error, offset, scale and drift of one annotator's gold labels (in the order given)."""
    values = np.array([lab.value for lab in labels], dtype=float)
    gold = np.array([lab.gold for lab in labels], dtype=float)
    errors = values - gold
    offset, scale = _fit(values, gold)
    drift = []
    for start in range(0, len(labels), block):
        part = errors[start : start + block]
        drift.append(
            {
                "first": start + 1,
                "labels": len(part),
                "mean_abs_error": float(np.mean(np.abs(part))),
                "mean_error": float(np.mean(part)),
                "until": labels[start + len(part) - 1].at,
            }
        )
    return {
        "labels": len(labels),
        "mean_abs_error": float(np.mean(np.abs(errors))) if len(errors) else None,
        "mean_error": float(np.mean(errors)) if len(errors) else None,
        "offset": offset,
        "scale": scale,
        "drift": drift,
    }


def gold_labels(session: Session, campaign: Campaign) -> list[GoldLabel]:
    """Every live label of the campaign's gold items, oldest first.

    Excluded labels, and the labels a reference was taken from, are not scored.
    """
    rows = session.execute(
        select(ProgressLabel.annotator_id, ProgressLabel.value, GoldItem.value, ProgressLabel.created_at)
        .join(
            GoldItem,
            and_(GoldItem.segment_id == ProgressLabel.segment_id, GoldItem.campaign_id == campaign.id),
        )
        .where(
            ProgressLabel.campaign_id == campaign.id,
            ProgressLabel.deleted_at.is_(None),
            ProgressLabel.excluded_at.is_(None),  # a researcher left it out: not scored either
            # the reference's own author is not scored against it
            GoldItem.source_annotator_id.is_(None)
            | (GoldItem.source_annotator_id != ProgressLabel.annotator_id),
        )
        .order_by(ProgressLabel.created_at, ProgressLabel.id)
    )
    return [GoldLabel(int(a), float(v), float(g), at or utcnow()) for a, v, g, at in rows]


def gold_report(session: Session, campaign: Campaign, block: int = DRIFT_BLOCK) -> dict[str, object]:
    """Per annotator with gold labels: their score (:func:`score_annotator`), worst error first."""
    labels = gold_labels(session, campaign)
    items = session.scalars(select(GoldItem).where(GoldItem.campaign_id == campaign.id)).all()
    by_annotator: dict[int, list[GoldLabel]] = {}
    for lab in labels:
        by_annotator.setdefault(lab.annotator_id, []).append(lab)
    names = dict(
        session.execute(
            select(Annotator.id, Annotator.name).where(Annotator.id.in_(list(by_annotator)))
        ).all()
    )
    rows = [
        {"annotator_id": a, "name": names.get(a, ""), **score_annotator(labs, block)}
        for a, labs in by_annotator.items()
    ]
    rows.sort(key=lambda r: (-(r["mean_abs_error"] or 0.0), r["annotator_id"]))  # type: ignore[operator]
    return {
        "campaign_id": campaign.id,
        "gold_rate": campaign.gold_rate,
        "items": len(items),
        "annotators": rows,
    }


def annotators_above(session: Session, campaign: Campaign, max_error: float) -> list[int]:
    """Annotators whose mean absolute error on the campaign's gold items exceeds ``max_error``."""
    by_annotator: dict[int, list[float]] = {}
    for lab in gold_labels(session, campaign):
        by_annotator.setdefault(lab.annotator_id, []).append(abs(lab.value - lab.gold))
    return sorted(a for a, errors in by_annotator.items() if float(np.mean(errors)) > max_error)
