"""The ranker: active campaigns' rounds, run in the background as their labels arrive (issue 20).

Every worker runs one thread of it (``worker.tasks``, beside the reaper). Every ``every_s`` it
looks for active campaigns whose next round is due (:func:`backend.services.active.round_due`:
the queue runs low) and runs it: the ensemble is fitted on the labels so far and the round's demos
join the queue, each with its criterion, score and round. Nothing of it runs on a request's path,
so the annotator's queue keeps its latency while the ranker works. Several workers may look at one
campaign at once: the campaign's row is locked for the round (Postgres), SQLite lets one writer
through, and a demo cannot join a campaign twice (its primary key), so a round is added once.
"""

from __future__ import annotations

import logging
import os
import threading
from collections.abc import Callable

import numpy as np
from sqlalchemy import select
from sqlalchemy.orm import Session, sessionmaker

from backend.core.config import Settings
from backend.db.models import Campaign, Dataset
from backend.db.session import make_engine, make_session_factory, session_scope
from backend.services.active import active_campaign_ids, queue_state, round_due, run_round
from phirl.demos.hdf5 import read_dataset
from phirl.labels.active import feature_frames

log = logging.getLogger(__name__)

#: How often the ranker looks for due rounds (seconds).
EVERY_S = 2.0


class FrameCache:
    """Each dataset file's feature frames, read once while the file stays the same."""

    def __init__(self) -> None:
        self._cache: dict[str, tuple[tuple[int, int], dict[str, np.ndarray]]] = {}

    def frames(self, path: str) -> dict[str, np.ndarray]:
        """Per demo of the file at ``path``, its feature frames (``phirl.labels.active.feature_frames``)."""
        st = os.stat(path)
        stamp = (st.st_mtime_ns, st.st_size)
        hit = self._cache.get(path)
        if hit is not None and hit[0] == stamp:
            return hit[1]
        frames = feature_frames(read_dataset(path))
        self._cache[path] = (stamp, frames)
        return frames


def rank_once(
    factory: sessionmaker[Session], cache: FrameCache, on_round: Callable[[int, int], None] | None = None
) -> dict[int, int]:
    """Run every due round once; returns demos added per campaign id (only campaigns that grew)."""
    with session_scope(factory) as session:
        ids = active_campaign_ids(session)
    added: dict[int, int] = {}
    for campaign_id in ids:
        try:
            with session_scope(factory) as session:
                campaign = session.scalars(
                    select(Campaign).where(Campaign.id == campaign_id).with_for_update()
                ).first()
                if campaign is None or not round_due(campaign, queue_state(session, campaign)):
                    continue
                dataset = session.get(Dataset, campaign.dataset_id)
                if dataset is None:
                    continue
                rows = run_round(session, campaign, cache.frames(dataset.path))
            if rows:
                added[campaign_id] = len(rows)
                if on_round is not None:
                    on_round(campaign_id, len(rows))
        except Exception:  # one campaign's trouble (a file gone, another ranker first) stops no other
            log.exception("active campaign %s: round not run", campaign_id)
    return added


def ranker_loop(settings: Settings, stop: threading.Event, every_s: float = EVERY_S) -> None:
    """Until ``stop``: run active campaigns' due rounds (a worker's background thread)."""
    factory = make_session_factory(make_engine(settings.resolved_database_url, settings.sqlite_synchronous))
    cache = FrameCache()
    while not stop.wait(every_s):
        try:
            rank_once(factory, cache)
        except Exception:  # the database is away for a moment: try again next period
            log.exception("ranker pass failed")
