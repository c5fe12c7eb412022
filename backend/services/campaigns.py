"""Campaigns: which demos, who labels, and what to show each annotator next."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from sqlalchemy import and_, func, select
from sqlalchemy.orm import Session

from backend.db.models import (
    Annotator,
    Campaign,
    CampaignDemo,
    CampaignMember,
    Choice,
    Demo,
    PreferenceLabel,
    PreferencePair,
    ProgressLabel,
    Segment,
)
from backend.services.gold import count_gold_left, gold_turn, next_gold
from phirl.demos.hdf5 import demo_sort_key


def choose_demos(demos: list[Demo], fraction: float, seed: int) -> list[Demo]:
    """A seeded random ``fraction`` of ``demos`` (at least one), in name order.

    The same rule as the training loop's annotated subset: ``round(fraction * n)`` demos drawn
    without replacement by ``numpy.random.default_rng(seed)`` from the name-sorted list.
    """
    ordered = sorted(demos, key=lambda d: demo_sort_key(d.name))
    k = max(1, round(fraction * len(ordered)))
    picked = np.random.default_rng(seed).choice(len(ordered), size=k, replace=False)
    return [ordered[i] for i in sorted(int(i) for i in picked)]


def is_member(campaign: Campaign, annotator: Annotator) -> bool:
    """Whether ``annotator`` may label in ``campaign`` (a member, or its creator)."""
    if campaign.created_by == annotator.id:
        return True
    session = Session.object_session(campaign)
    if session is None:
        return any(m.id == annotator.id for m in campaign.members)
    # One indexed lookup instead of loading every member.
    found = session.scalar(
        select(CampaignMember.annotator_id).where(
            CampaignMember.campaign_id == campaign.id, CampaignMember.annotator_id == annotator.id
        )
    )
    return found is not None


def next_segment(
    session: Session, campaign: Campaign, annotator: Annotator, exclude: Sequence[int] = ()
) -> tuple[Segment | None, int]:
    """The caller's next segment and how many remain for them.

    A segment is due while it has fewer than ``k`` live labels in the campaign and none of them is
    the caller's; segments come in queue order (the order demos joined the campaign: demo order
    for a random share, the rounds' order for an active campaign), then time order. Undone labels
    do not count. ``exclude`` (segments the caller skipped, or the one on screen when the app
    looks ahead) is passed over when picking, but still counts as remaining. An active campaign's
    remaining count includes the demos still to be chosen, at its chosen demos' mean segments.

    Gold items (:mod:`backend.services.gold`): at a gold turn (a seeded draw on the caller's
    count of labels given, so nothing the caller sends moves it) the first gold item they have not
    labelled comes instead of the regular one, unless it is in ``exclude`` (a skip); gold items
    left when the regular ones are done come last. ``remaining`` counts the caller's gold items
    not labelled yet, so a gold item counts down like any other.
    """
    live = and_(ProgressLabel.campaign_id == campaign.id, ProgressLabel.deleted_at.is_(None))
    counts = (
        select(ProgressLabel.segment_id, func.count().label("n"))
        .where(live)
        .group_by(ProgressLabel.segment_id)
        .subquery()
    )
    mine = select(ProgressLabel.segment_id).where(live, ProgressLabel.annotator_id == annotator.id)
    due = (
        select(Segment.id)
        .join(
            CampaignDemo,
            and_(CampaignDemo.demo_id == Segment.demo_id, CampaignDemo.campaign_id == campaign.id),
        )
        .outerjoin(counts, counts.c.segment_id == Segment.id)
        .where(Segment.index.is_not(None), func.coalesce(counts.c.n, 0) < campaign.k, Segment.id.not_in(mine))
    )
    query = (
        select(Segment)
        .join(Demo, Demo.id == Segment.demo_id)
        .join(CampaignDemo, and_(CampaignDemo.demo_id == Demo.id, CampaignDemo.campaign_id == campaign.id))
        .where(Segment.id.in_(due))
        .order_by(func.coalesce(CampaignDemo.position, 0), Demo.id, Segment.index)
    )
    remaining = int(session.scalar(select(func.count()).select_from(due.subquery())) or 0)
    if campaign.selection == "active" and campaign.budget is not None:
        remaining += segments_to_choose(session, campaign)
    gold_left = 0
    if campaign.gold_rate > 0:
        gold_left, extra = count_gold_left(session, campaign, annotator, due)
        remaining += extra
    if exclude:
        query = query.where(Segment.id.not_in(list(exclude)))
    regular = session.scalars(query.limit(1)).first()
    if gold_left:
        done = session.scalar(
            select(func.count()).where(
                ProgressLabel.campaign_id == campaign.id,
                ProgressLabel.annotator_id == annotator.id,
                ProgressLabel.deleted_at.is_(None),
            )
        )
        if regular is None or gold_turn(campaign, annotator.id, int(done or 0)):
            gold = next_gold(session, campaign, annotator, () if regular is not None else exclude)
            if gold is not None and gold.id not in exclude:
                return gold, remaining
    return regular, remaining


def segments_to_choose(session: Session, campaign: Campaign) -> int:
    """About how many segments the demos an active campaign has yet to choose will bring."""
    chosen, segments = session.execute(
        select(func.count(func.distinct(CampaignDemo.demo_id)), func.count(Segment.id))
        .select_from(CampaignDemo)
        .outerjoin(Segment, and_(Segment.demo_id == CampaignDemo.demo_id, Segment.index.is_not(None)))
        .where(CampaignDemo.campaign_id == campaign.id)
    ).one()
    from backend.services.active import labellable

    left = max(0, int(campaign.budget or 0) - int(chosen))
    if left:  # no more than the labellable demos not chosen yet
        chosen_ids = set(
            session.scalars(select(CampaignDemo.demo_id).where(CampaignDemo.campaign_id == campaign.id))
        )
        left = min(left, sum(1 for d in labellable(session, campaign.dataset_id) if d.id not in chosen_ids))
    return round(left * int(segments) / int(chosen)) if chosen else 0


def make_pairs(session: Session, campaign: Campaign, num_pairs: int) -> int:
    """Draw ``num_pairs`` pairs of distinct default segments of the campaign's demos (seeded)."""
    segments = [s for d in campaign.demos for s in d.segments if s.index is not None]
    if len(segments) < 2:
        raise ValueError("a preference campaign needs at least two segments")
    rng = np.random.default_rng(campaign.seed)
    for _ in range(num_pairs):
        i, j = rng.choice(len(segments), size=2, replace=False)
        session.add(
            PreferencePair(
                campaign_id=campaign.id,
                left_segment_id=segments[int(i)].id,
                right_segment_id=segments[int(j)].id,
            )
        )
    session.flush()
    return num_pairs


def next_pair(
    session: Session, campaign: Campaign, annotator: Annotator
) -> tuple[PreferencePair | None, int]:
    """The caller's next pair (fewer than ``k`` live answers, none the caller's) and how many remain.

    A skip is the caller's (the pair is not offered to them again) but does not count toward
    ``k``: a pair someone skipped goes to someone else.
    """
    live = PreferenceLabel.deleted_at.is_(None)
    answered = and_(live, PreferenceLabel.choice != Choice.skip)
    counts = (
        select(PreferenceLabel.pair_id, func.count().label("n"))
        .where(answered)
        .group_by(PreferenceLabel.pair_id)
    ).subquery()
    mine = select(PreferenceLabel.pair_id).where(live, PreferenceLabel.annotator_id == annotator.id)
    query = (
        select(PreferencePair)
        .outerjoin(counts, counts.c.pair_id == PreferencePair.id)
        .where(
            PreferencePair.campaign_id == campaign.id,
            func.coalesce(counts.c.n, 0) < campaign.k,
            PreferencePair.id.not_in(mine),
        )
        .order_by(PreferencePair.id)
    )
    remaining = session.scalar(select(func.count()).select_from(query.subquery())) or 0
    return session.scalars(query.limit(1)).first(), int(remaining)


def member_progress(session: Session) -> list[dict[str, int | bool]]:
    """Each person's work per campaign: members, and anyone else with labels in it.

    ``labelled``: their live labels (progress campaigns) or answers other than skips (preference
    campaigns); ``total``: the campaign's segments (the dataset's own ten per chosen demo, and
    about as many per demo an active campaign has yet to choose) or pairs, the most one person
    can give.
    """
    membership = select(CampaignMember.campaign_id, CampaignMember.annotator_id)
    members = set(session.execute(membership).all())
    done: dict[tuple[int, int], int] = {}
    progress = (
        select(ProgressLabel.campaign_id, ProgressLabel.annotator_id, func.count())
        .join(Segment, Segment.id == ProgressLabel.segment_id)
        .where(
            ProgressLabel.campaign_id.is_not(None),
            ProgressLabel.deleted_at.is_(None),
            Segment.index.is_not(None),  # the segments ``total`` counts
        )
        .group_by(ProgressLabel.campaign_id, ProgressLabel.annotator_id)
    )
    answers = (
        select(PreferencePair.campaign_id, PreferenceLabel.annotator_id, func.count())
        .join(PreferencePair, PreferencePair.id == PreferenceLabel.pair_id)
        .where(PreferenceLabel.deleted_at.is_(None), PreferenceLabel.choice != Choice.skip)
        .group_by(PreferencePair.campaign_id, PreferenceLabel.annotator_id)
    )
    for query in (progress, answers):
        for campaign_id, annotator_id, count in session.execute(query).all():
            done[(int(campaign_id), int(annotator_id))] = int(count)
    segments = (
        select(CampaignDemo.campaign_id, func.count(Segment.id))
        .join(Segment, Segment.demo_id == CampaignDemo.demo_id)
        .where(Segment.index.is_not(None))
        .group_by(CampaignDemo.campaign_id)
    )
    pairs = select(PreferencePair.campaign_id, func.count()).group_by(PreferencePair.campaign_id)
    modes = dict(session.execute(select(Campaign.id, Campaign.mode)).all())
    totals = {
        "progress": dict(session.execute(segments).all()),
        "preference": dict(session.execute(pairs).all()),
    }
    for active in session.scalars(select(Campaign).where(Campaign.selection == "active")):
        # the demos an active campaign has yet to choose count toward what one person can give
        totals["progress"][active.id] = totals["progress"].get(active.id, 0) + segments_to_choose(
            session, active
        )
    rows = []
    for campaign_id, annotator_id in sorted(members | set(done)):
        if campaign_id not in modes:
            continue
        rows.append(
            {
                "campaign_id": campaign_id,
                "annotator_id": annotator_id,
                "member": (campaign_id, annotator_id) in members,
                "labelled": done.get((campaign_id, annotator_id), 0),
                "total": int(totals[modes[campaign_id].value].get(campaign_id, 0)),
            }
        )
    return rows


def preference_coverage(session: Session, campaign: Campaign) -> dict[str, float | int]:
    """Answers up to ``k`` per pair (skips do not count), over pairs x ``k``."""
    per_pair = (
        select(PreferencePair.id, func.count(PreferenceLabel.id))
        .outerjoin(
            PreferenceLabel,
            and_(
                PreferenceLabel.pair_id == PreferencePair.id,
                PreferenceLabel.deleted_at.is_(None),
                PreferenceLabel.choice != Choice.skip,
            ),
        )
        .where(PreferencePair.campaign_id == campaign.id)
        .group_by(PreferencePair.id)
    )
    counts = [int(n) for _pair, n in session.execute(per_pair).all()]
    labelled = sum(min(campaign.k, n) for n in counts)
    wanted = len(counts) * campaign.k
    return {"labelled": labelled, "wanted": wanted, "fraction": labelled / wanted if wanted else 0.0}
