"""Active campaigns (issue 20): which demos join the queue next, from the labels given so far.

A campaign with ``selection="active"`` labels ``budget`` of its dataset's demos, chosen as
:func:`phirl.labels.active.choose_active` chooses them in a simulation: a seeded random start
(:func:`start_choices`, when the campaign is made), then rounds that each add the demos an
ensemble of progress models disagrees on most. A round is due once every demo chosen so far has
a label on each of its segments (:func:`round_due`); its ensemble is fitted on those labels, so
the service chooses what the simulation, given the same labels, chooses (excluded labels count as
given for the queue, as they do when it serves segments, and are left out of the fit). The
workers' ranker (``worker.ranker``) runs due rounds in the background: nothing of it is on a
request's path, and while a round is being chosen an annotator's queue answers "wait" (204 with
``Retry-After``) instead of "done". The queue serves the campaign's demos in the order they were
added (:attr:`CampaignDemo.position`), and every label records why its demo was chosen.

Demos are only ever added, never taken out of a queue: a segment on someone's screen stays
labellable. Where the dataset has clips, only demos whose segments all have clips are chosen.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from sqlalchemy import and_, func, select, update
from sqlalchemy.orm import Session

from backend.db.models import Campaign, CampaignDemo, Demo, ProgressLabel, Segment, Source
from backend.services.labels import training_labels
from phirl.demos.hdf5 import demo_sort_key, read_dataset
from phirl.labels.active import (
    MAX_FEATURE_DIM,
    ActiveSettings,
    Choice,
    active_round,
    choose_random,
    feature_frames,
    round_sizes,
)
from phirl.labels.progress import DemoProgress

#: The active ranker's settings (``phirl.labels.active``'s defaults, as the simulations use).
SETTINGS = ActiveSettings()


class FrameCache:
    """Each dataset file's feature frames, read once while the file stays the same.

    Only the low-dimensional observations are read (``phirl.labels.active.MAX_FEATURE_DIM``),
    never camera images.
    """

    def __init__(self) -> None:
        self._cache: dict[str, tuple[tuple[int, int], dict[str, np.ndarray]]] = {}

    def frames(self, path: str) -> dict[str, np.ndarray]:
        """Per demo of the file at ``path``, its feature frames (``phirl.labels.active.feature_frames``)."""
        st = os.stat(path)
        stamp = (st.st_mtime_ns, st.st_size)
        hit = self._cache.get(path)
        if hit is not None and hit[0] == stamp:
            return hit[1]
        frames = feature_frames(read_dataset(path, max_obs_dim=MAX_FEATURE_DIM))
        self._cache[path] = (stamp, frames)
        return frames


def campaign_budget(fraction: float, num_demos: int) -> int:
    """Demos an active campaign labels: ``round(fraction * n)``, at least one (as training's subset)."""
    return max(1, round(fraction * num_demos))


def _ordered(demos: list[Demo]) -> list[Demo]:
    return sorted(demos, key=lambda d: demo_sort_key(d.name))


def labellable(session: Session, dataset_id: int) -> list[Demo]:
    """The dataset's demos an annotator can label, in name order.

    All of them, or where the dataset has clips, those whose default segments all have one.
    """
    rows = session.execute(
        select(Demo, func.count(Segment.id), func.count(Segment.clip))
        .join(Segment, and_(Segment.demo_id == Demo.id, Segment.index.is_not(None)))
        .where(Demo.dataset_id == dataset_id)
        .group_by(Demo.id)
    ).all()
    if not any(clips for _d, _n, clips in rows):
        return _ordered([d for d, _n, _c in rows])
    return _ordered([d for d, n, clips in rows if n == clips])


def start_choices(session: Session, dataset_id: int, budget: int, seed: int) -> list[tuple[Demo, Choice]]:
    """The seeded random start: ``choose_random``'s first demos of the name-sorted candidates."""
    ordered = labellable(session, dataset_id)
    by_name = {d.name: d for d in ordered}
    start, _batch = round_sizes(budget, SETTINGS)
    return [
        (by_name[c.demo], c) for c in choose_random([d.name for d in ordered], min(start, len(ordered)), seed)
    ]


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
    """Put demos chosen at once ("random", "named", "all") into the queue in demo order.

    The campaign's ``budget`` becomes their number if it has none.
    """
    ordered = sorted(demos, key=lambda d: d.id)
    if campaign.budget is None:
        campaign.budget = len(ordered)
    return add_choices(session, campaign, [(d, Choice(d.name, criterion, None, 0)) for d in ordered])


@dataclass(frozen=True)
class QueueState:
    """Where an active campaign stands: its chosen demos and how far their labels are."""

    chosen: int
    #: Chosen demos with a default segment nobody has labelled (undone labels do not count;
    #: excluded ones do, as when the queue serves segments).
    untouched: int
    #: Ids of the chosen demos whose every default segment has a live label that is not excluded
    #: (what a round's ensemble is fitted on).
    complete: frozenset[int]
    #: The last round run (0: only the start).
    round: int
    #: Labellable demos of the dataset not chosen yet (:func:`labellable`).
    candidates_left: int


def queue_state(session: Session, campaign: Campaign) -> QueueState:
    """Counts of the campaign's chosen demos (three grouped queries)."""
    given = and_(
        ProgressLabel.segment_id == Segment.id,
        ProgressLabel.campaign_id == campaign.id,
        ProgressLabel.deleted_at.is_(None),
    )
    kept = func.count(ProgressLabel.id).filter(ProgressLabel.excluded_at.is_(None))
    per_segment = (
        select(Segment.demo_id, Segment.id, func.count(ProgressLabel.id).label("n"), kept.label("kept"))
        .join(
            CampaignDemo,
            and_(CampaignDemo.demo_id == Segment.demo_id, CampaignDemo.campaign_id == campaign.id),
        )
        .outerjoin(ProgressLabel, given)
        .where(Segment.index.is_not(None))
        .group_by(Segment.demo_id, Segment.id)
        .subquery()
    )
    per_demo = select(
        per_segment.c.demo_id, func.min(per_segment.c.n), func.min(per_segment.c.kept)
    ).group_by(per_segment.c.demo_id)
    least = {int(demo): (int(n), int(k)) for demo, n, k in session.execute(per_demo)}
    last = session.scalar(select(func.max(CampaignDemo.round)).where(CampaignDemo.campaign_id == campaign.id))
    chosen_ids = set(
        session.scalars(select(CampaignDemo.demo_id).where(CampaignDemo.campaign_id == campaign.id))
    )
    return QueueState(
        chosen=len(chosen_ids),
        untouched=sum(1 for n, _k in least.values() if n < 1),
        complete=frozenset(demo for demo, (_n, k) in least.items() if k >= 1),
        round=int(last or 0),
        candidates_left=sum(1 for d in labellable(session, campaign.dataset_id) if d.id not in chosen_ids),
    )


def round_due(campaign: Campaign, state: QueueState) -> bool:
    """Whether the next round should run.

    Demos are left to choose (under the budget, and labellable ones not chosen yet), and every
    chosen demo has a label on each of its segments (so the round is fitted on all of them, as
    ``choose_active``'s is), at least one of them kept.
    """
    if campaign.selection != "active" or campaign.budget is None:
        return False
    return (
        state.chosen < campaign.budget
        and state.candidates_left > 0
        and state.untouched == 0
        and len(state.complete) >= 1
    )


def waiting_for_round(session: Session, campaign: Campaign) -> bool:
    """Whether an active campaign's queue is empty only because its next round is being chosen."""
    return campaign.selection == "active" and round_due(campaign, queue_state(session, campaign))


def complete_labels(session: Session, campaign: Campaign, state: QueueState) -> dict[str, DemoProgress]:
    """The labels of ``state.complete``'s demos.

    Each segment's value is its mean over annotators, as training reads a campaign's labels.
    """
    labels, _ids = training_labels(session, campaign.id, list(Source))
    names = set(session.scalars(select(Demo.name).where(Demo.id.in_(sorted(state.complete)))))
    return {name: label for name, label in labels.items() if name in names}


@dataclass(frozen=True)
class RoundPlan:
    """A round chosen from a read of the campaign, to be added only if nothing changed since."""

    state: QueueState
    choices: list[tuple[Demo, Choice]]


def plan_round(session: Session, campaign: Campaign, frames: Mapping[str, np.ndarray]) -> RoundPlan | None:
    """The next round, if due: the ``batch`` unchosen demos the ensemble disagrees on most.

    ``frames``: every demo of the campaign's dataset, by name
    (:func:`phirl.labels.active.feature_frames`). Reads only; :func:`add_round` writes it.
    """
    state = queue_state(session, campaign)
    if not round_due(campaign, state):
        return None
    assert campaign.budget is not None
    chosen_ids = set(
        session.scalars(select(CampaignDemo.demo_id).where(CampaignDemo.campaign_id == campaign.id))
    )
    candidates = labellable(session, campaign.dataset_id)
    rest = [d.name for d in candidates if d.id not in chosen_ids]
    if not rest:
        return None
    demos = _ordered(list(session.scalars(select(Demo).where(Demo.dataset_id == campaign.dataset_id))))
    missing = [d.name for d in demos if d.name not in frames]
    if missing:
        raise ValueError(f"no frames for demos {missing[:5]} of dataset {campaign.dataset_id}")
    labelled = complete_labels(session, campaign, state)
    _start, batch = round_sizes(campaign.budget, SETTINGS)
    take = min(batch, campaign.budget - state.chosen, len(rest))
    universe = {d.name: frames[d.name] for d in demos}
    choices = active_round(universe, labelled, rest, take, state.round + 1, campaign.seed, SETTINGS)
    by_name = {d.name: d for d in demos}
    return RoundPlan(state, [(by_name[c.demo], c) for c in choices])


def add_round(session: Session, campaign: Campaign, plan: RoundPlan) -> list[CampaignDemo]:
    """Add a planned round if the campaign is as it was planned on (else nothing: plan again).

    The campaign's row is claimed first by an update that changes nothing: on SQLite that takes
    the write lock, on Postgres a row lock that label inserts (which only need a key-share lock
    on the campaign) do not wait for; a second ranker waits, then finds the round added.
    """
    session.execute(update(Campaign).where(Campaign.id == campaign.id).values(budget=Campaign.budget))
    session.expire(campaign)
    now = queue_state(session, campaign)
    before = plan.state
    if (now.chosen, now.round, now.complete) != (before.chosen, before.round, before.complete):
        return []
    return add_choices(session, campaign, plan.choices)


def run_round(session: Session, campaign: Campaign, frames: Mapping[str, np.ndarray]) -> list[CampaignDemo]:
    """Plan and add the next round in one transaction (rows added; none when not due)."""
    plan = plan_round(session, campaign, frames)
    return [] if plan is None else add_round(session, campaign, plan)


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
    """The campaign's demos in queue order with why each was chosen and its labelled segments.

    A segment counts as labelled once it has a live label (excluded ones too: the queue does not
    serve it again), as :func:`queue_state` counts.
    """
    mine = select(CampaignDemo.demo_id).where(CampaignDemo.campaign_id == campaign.id)
    labelled = (
        select(Segment.demo_id, func.count(func.distinct(ProgressLabel.segment_id)).label("n"))
        .join(
            ProgressLabel,
            and_(
                ProgressLabel.segment_id == Segment.id,
                ProgressLabel.campaign_id == campaign.id,
                ProgressLabel.deleted_at.is_(None),
            ),
        )
        .where(Segment.index.is_not(None), Segment.demo_id.in_(mine))
        .group_by(Segment.demo_id)
        .subquery()
    )
    segments = (
        select(Segment.demo_id, func.count(Segment.id).label("n"))
        .where(Segment.index.is_not(None), Segment.demo_id.in_(mine))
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
