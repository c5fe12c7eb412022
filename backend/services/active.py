"""Active campaigns (issue 20): which demos join the queue next, from the labels given so far.

A campaign with ``selection="active"`` labels ``budget`` of its dataset's demos, chosen as
:func:`phirl.labels.active.choose_active` chooses them in a simulation: a seeded random start
(:func:`start_choices`, when the campaign is made), then rounds that each add the demos an
ensemble of progress models, fitted on the demos labelled so far, disagrees on most
(:func:`run_round`). A round is due when the queue runs low: fewer than a round's demos still wait
for labels. The workers' ranker (``worker.ranker``) runs due rounds in the background, so nothing
of it is on a request's path; an annotator's queue serves the campaign's demos in the order they
were added (:attr:`CampaignDemo.position`), and every label records why its demo was chosen.

Demos are only ever added, never taken out of a queue: a segment on someone's screen stays
labellable.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from sqlalchemy import and_, func, select
from sqlalchemy.orm import Session

from backend.db.models import Campaign, CampaignDemo, Demo, ProgressLabel, Segment, Source
from backend.services.labels import training_labels
from phirl.demos.hdf5 import demo_sort_key
from phirl.labels.active import ActiveSettings, Choice, active_round, choose_random, round_sizes
from phirl.labels.progress import DemoProgress

#: The active ranker's settings (``phirl.labels.active``'s defaults, as the simulations use).
SETTINGS = ActiveSettings()


def campaign_budget(fraction: float, num_demos: int) -> int:
    """Demos an active campaign labels: ``round(fraction * n)``, at least one (as training's subset)."""
    return max(1, round(fraction * num_demos))


def _ordered(demos: list[Demo]) -> list[Demo]:
    return sorted(demos, key=lambda d: demo_sort_key(d.name))


def start_choices(demos: list[Demo], budget: int, seed: int) -> list[tuple[Demo, Choice]]:
    """The seeded random start: ``choose_random``'s first demos of the name-sorted dataset."""
    ordered = _ordered(demos)
    by_name = {d.name: d for d in ordered}
    start, _batch = round_sizes(budget, SETTINGS)
    return [(by_name[c.demo], c) for c in choose_random([d.name for d in ordered], start, seed)]


def add_choices(
    session: Session, campaign: Campaign, choices: list[tuple[Demo, Choice]]
) -> list[CampaignDemo]:
    """Put demos into the campaign's queue after those already there, each with why it was chosen."""
    last = session.scalar(
        select(func.max(CampaignDemo.position)).where(CampaignDemo.campaign_id == campaign.id)
    )
    first = 0 if last is None else int(last) + 1
    rows = [
        CampaignDemo(
            campaign_id=campaign.id,
            demo_id=demo.id,
            position=first + i,
            criterion=choice.criterion,
            score=choice.score,
            round=choice.round,
        )
        for i, (demo, choice) in enumerate(choices)
    ]
    session.add_all(rows)
    session.flush()
    return rows


def place_demos(
    session: Session, campaign: Campaign, demos: list[Demo], criterion: str
) -> list[CampaignDemo]:
    """Put demos chosen at once (criterion "random" or "named") into the queue in demo order."""
    ordered = sorted(demos, key=lambda d: d.id)
    return add_choices(session, campaign, [(d, Choice(d.name, criterion, None, 0)) for d in ordered])


@dataclass(frozen=True)
class QueueState:
    """Where an active campaign stands: chosen demos, and how many still wait for labels."""

    chosen: int
    #: Chosen demos with a default segment that has fewer than ``k`` live labels.
    open: int
    #: Ids of the chosen demos whose every default segment has at least one live label.
    complete: frozenset[int]
    #: The last round run (0: only the start).
    round: int


def queue_state(session: Session, campaign: Campaign) -> QueueState:
    """Counts of the campaign's chosen demos (three grouped queries)."""
    live = and_(
        ProgressLabel.campaign_id == campaign.id,
        ProgressLabel.deleted_at.is_(None),
        ProgressLabel.excluded_at.is_(None),
    )
    per_segment = (
        select(Segment.demo_id, Segment.id, func.count(ProgressLabel.id).label("n"))
        .join(
            CampaignDemo,
            and_(CampaignDemo.demo_id == Segment.demo_id, CampaignDemo.campaign_id == campaign.id),
        )
        .outerjoin(ProgressLabel, and_(ProgressLabel.segment_id == Segment.id, live))
        .where(Segment.index.is_not(None))
        .group_by(Segment.demo_id, Segment.id)
        .subquery()
    )
    per_demo = select(
        per_segment.c.demo_id,
        func.min(per_segment.c.n).label("least"),
    ).group_by(per_segment.c.demo_id)
    least = {int(demo): int(n) for demo, n in session.execute(per_demo)}
    chosen = int(session.scalar(select(func.count()).where(CampaignDemo.campaign_id == campaign.id)) or 0)
    last = session.scalar(select(func.max(CampaignDemo.round)).where(CampaignDemo.campaign_id == campaign.id))
    return QueueState(
        chosen=chosen,
        open=sum(1 for n in least.values() if n < campaign.k),
        complete=frozenset(demo for demo, n in least.items() if n >= 1),
        round=int(last or 0),
    )


def round_due(campaign: Campaign, state: QueueState) -> bool:
    """Whether the next round should run.

    Demos are left to choose, fewer than a round's demos still wait for labels, and at least one
    demo is labelled to fit the ensemble on.
    """
    if campaign.selection != "active" or campaign.budget is None:
        return False
    _start, batch = round_sizes(campaign.budget, SETTINGS)
    return state.chosen < campaign.budget and state.open < batch and len(state.complete) >= 1


def complete_labels(session: Session, campaign: Campaign, state: QueueState) -> dict[str, DemoProgress]:
    """The labels of ``state.complete``'s demos.

    Each segment's value is its mean over annotators, as training reads a campaign's labels.
    """
    labels, _ids = training_labels(session, campaign.id, list(Source))
    names = set(session.scalars(select(Demo.name).where(Demo.id.in_(sorted(state.complete)))))
    return {name: label for name, label in labels.items() if name in names}


def run_round(session: Session, campaign: Campaign, frames: Mapping[str, np.ndarray]) -> list[CampaignDemo]:
    """The next round, if due: the ``batch`` unchosen demos the ensemble disagrees on most.

    ``frames``: every demo of the campaign's dataset, by name
    (:func:`phirl.labels.active.feature_frames`). Returns the rows added (none when not due).
    """
    state = queue_state(session, campaign)
    if not round_due(campaign, state):
        return []
    assert campaign.budget is not None
    _start, batch = round_sizes(campaign.budget, SETTINGS)
    labelled = complete_labels(session, campaign, state)
    if not labelled:
        return []
    chosen_ids = set(
        session.scalars(select(CampaignDemo.demo_id).where(CampaignDemo.campaign_id == campaign.id))
    )
    demos = _ordered(list(session.scalars(select(Demo).where(Demo.dataset_id == campaign.dataset_id))))
    missing = [d.name for d in demos if d.name not in frames]
    if missing:
        raise ValueError(f"no frames for demos {missing[:5]} of dataset {campaign.dataset_id}")
    rest = [d.name for d in demos if d.id not in chosen_ids]
    if not rest:
        return []
    take = min(batch, campaign.budget - state.chosen, len(rest))
    universe = {d.name: frames[d.name] for d in demos}
    choices = active_round(universe, labelled, rest, take, state.round + 1, campaign.seed, SETTINGS)
    by_name = {d.name: d for d in demos}
    return add_choices(session, campaign, [(by_name[c.demo], c) for c in choices])


def active_campaign_ids(session: Session) -> list[int]:
    """Active campaigns that still have demos to choose (the ranker's to-do list)."""
    chosen = (
        select(CampaignDemo.campaign_id, func.count().label("n"))
        .group_by(CampaignDemo.campaign_id)
        .subquery()
    )
    query = (
        select(Campaign.id)
        .outerjoin(chosen, chosen.c.campaign_id == Campaign.id)
        .where(Campaign.selection == "active", func.coalesce(chosen.c.n, 0) < Campaign.budget)
        .order_by(Campaign.id)
    )
    return [int(i) for i in session.scalars(query)]


def campaign_choices(session: Session, campaign: Campaign) -> list[dict[str, object]]:
    """The campaign's demos in queue order with why each was chosen and its labelled segments."""
    live = and_(
        ProgressLabel.campaign_id == campaign.id,
        ProgressLabel.deleted_at.is_(None),
        ProgressLabel.segment_id == Segment.id,
    )
    labelled = (
        select(Segment.demo_id, func.count(func.distinct(ProgressLabel.segment_id)).label("n"))
        .join(ProgressLabel, live)
        .where(Segment.index.is_not(None))
        .group_by(Segment.demo_id)
        .subquery()
    )
    segments = (
        select(Segment.demo_id, func.count(Segment.id).label("n"))
        .where(Segment.index.is_not(None))
        .group_by(Segment.demo_id)
        .subquery()
    )
    query = (
        select(CampaignDemo, Demo.name, func.coalesce(labelled.c.n, 0), func.coalesce(segments.c.n, 0))
        .join(Demo, Demo.id == CampaignDemo.demo_id)
        .outerjoin(labelled, labelled.c.demo_id == CampaignDemo.demo_id)
        .outerjoin(segments, segments.c.demo_id == CampaignDemo.demo_id)
        .where(CampaignDemo.campaign_id == campaign.id)
        .order_by(func.coalesce(CampaignDemo.position, 0), Demo.id)
    )
    return [
        {
            "demo_id": row.demo_id,
            "demo": name,
            "position": row.position,
            "criterion": row.criterion,
            "score": row.score,
            "round": row.round,
            "labelled_segments": int(done),
            "segments": int(total),
        }
        for row, name, done, total in session.execute(query)
    ]
