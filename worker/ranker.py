"""The ranker: active campaigns' rounds, run in the background as their labels arrive (issue 20).

Every worker runs one thread of it (``worker.tasks``, beside the reaper). Every ``every_s`` it
looks for active campaigns whose next round is due (:func:`backend.services.active.round_due`:
every chosen demo has its labels) and runs it: the dataset's features are read (once per file),
the ensemble is fitted on the labels so far and the round's demos chosen, all without holding a
lock; then the campaign's row is claimed and the round added only if the campaign is still as it
was read (:func:`backend.services.active.add_round`), so label submissions never wait for a fit
and two rankers never add one round twice. Nothing of it runs on a request's path. A campaign
whose round fails (its dataset file gone, no features stored) is logged once per distinct error
and tried again after a back-off, without stopping the others.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable

from sqlalchemy.orm import Session, sessionmaker

from backend.core.config import Settings
from backend.db.models import Campaign, Dataset
from backend.db.session import make_engine, make_session_factory, session_scope
from backend.services.active import FrameCache, active_campaign_ids, add_round, plan_round

log = logging.getLogger(__name__)

#: How often the ranker looks for due rounds (seconds).
EVERY_S = 2.0
#: A failing campaign is tried again after this long (seconds), doubling up to ``MAX_BACKOFF_S``.
BACKOFF_S = 10.0
MAX_BACKOFF_S = 300.0


class Ranker:
    """One worker's ranker: the frame cache and each failing campaign's back-off."""

    def __init__(self, factory: sessionmaker[Session], clock: Callable[[], float] = time.monotonic) -> None:
        self.factory, self.clock = factory, clock
        self.cache = FrameCache()
        #: campaign id -> (last error, its back-off, when to try again)
        self.failing: dict[int, tuple[str, float, float]] = {}

    def rank_once(self, on_round: Callable[[int, int], None] | None = None) -> dict[int, int]:
        """Run every due round once; returns demos added per campaign id (only campaigns that grew)."""
        with session_scope(self.factory) as session:
            ids = active_campaign_ids(session)
        added: dict[int, int] = {}
        now = self.clock()
        for campaign_id in ids:
            failing = self.failing.get(campaign_id)
            if failing is not None and now < failing[2]:
                continue
            try:
                rows = self._round(campaign_id)
            except Exception as exc:  # one campaign's trouble stops no other
                message = f"{type(exc).__name__}: {exc}"
                backoff = min(MAX_BACKOFF_S, 2 * failing[1]) if failing is not None else BACKOFF_S
                if failing is None or failing[0] != message:
                    log.warning(
                        "active campaign %s: round not run (%s); trying again later", campaign_id, message
                    )
                self.failing[campaign_id] = (message, backoff, now + backoff)
                continue
            self.failing.pop(campaign_id, None)
            if rows:
                added[campaign_id] = rows
                if on_round is not None:
                    on_round(campaign_id, rows)
        return added

    def _round(self, campaign_id: int) -> int:
        with session_scope(self.factory) as session:
            campaign = session.get(Campaign, campaign_id)
            dataset = session.get(Dataset, campaign.dataset_id) if campaign is not None else None
            path = dataset.path if dataset is not None else None
        if path is None:
            return 0
        frames = self.cache.frames(path)  # outside any transaction: the file read takes long
        with session_scope(self.factory) as session:
            campaign = session.get(Campaign, campaign_id)
            plan = plan_round(session, campaign, frames) if campaign is not None else None
        if plan is None:
            return 0
        with session_scope(self.factory) as session:
            campaign = session.get(Campaign, campaign_id)
            return len(add_round(session, campaign, plan)) if campaign is not None else 0


def rank_once(factory: sessionmaker[Session], cache: FrameCache | None = None) -> dict[int, int]:
    """One pass of a fresh :class:`Ranker` (``cache``: reuse a frame cache)."""
    ranker = Ranker(factory)
    if cache is not None:
        ranker.cache = cache
    return ranker.rank_once()


def ranker_loop(settings: Settings, stop: threading.Event, every_s: float = EVERY_S) -> None:
    """Until ``stop``: run active campaigns' due rounds (a worker's background thread)."""
    ranker = Ranker(
        make_session_factory(make_engine(settings.resolved_database_url, settings.sqlite_synchronous))
    )
    while not stop.wait(every_s):
        try:
            ranker.rank_once()
        except Exception as exc:  # the database is away for a moment: try again next period
            log.warning("ranker pass failed (%s: %s)", type(exc).__name__, exc)
