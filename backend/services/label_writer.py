"""Progress-label submissions, batched: one writer thread commits many labels per transaction.

Annotators submit one label every few seconds each, but a lab of them, or a script replaying
labels, sends many at once. Handling each submission in its own thread-pool hop, ORM session and
commit made SQLite writers queue on its single write lock (p99 above a second at 32 concurrent
clients, docs/BENCHMARKS.md). Here the API's event loop hands each submission to one thread,
which takes everything queued (up to ``max_batch``), checks and writes it in one transaction with
SQLAlchemy Core statements, commits once, and only then answers every request in the batch. A
label is acknowledged only after its commit, so an acknowledged label is always stored; if the
commit fails, every submission in the batch gets a 503 and nothing of it is stored (retrying with
the same ``Idempotency-Key`` is safe).

The checks and answers are those of the rest of the API: 401 for a missing or revoked token,
404 for an unknown campaign or segment, 403 outside the campaign, 409 for a preference campaign
or a segment one has labelled already; a retried ``Idempotency-Key`` returns the first answer.
On SQLite each batch takes the write lock up front (``BEGIN IMMEDIATE``), so checks and writes
see one consistent database even with several API processes.
"""

from __future__ import annotations

import asyncio
import logging
import queue
import sqlite3
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from sqlalchemy import (
    Connection,
    Engine,
    bindparam,
    create_engine,
    delete,
    event,
    insert,
    make_url,
    select,
    tuple_,
)
from sqlalchemy.dialects.postgresql import insert as pg_insert
from sqlalchemy.dialects.sqlite import insert as sqlite_insert
from sqlalchemy.exc import DataError, IntegrityError, OperationalError, SQLAlchemyError

from backend.core.security import hash_token
from backend.db.models import (
    Annotator,
    Campaign,
    CampaignDemo,
    CampaignMember,
    IdempotencyRecord,
    Mode,
    ProgressLabel,
    ProgressLabelEdit,
    Segment,
    Source,
    Token,
    utcnow,
)
from backend.db.session import make_engine

log = logging.getLogger(__name__)

_tokens = Token.__table__
_annotators = Annotator.__table__
_campaigns = Campaign.__table__
_members = CampaignMember.__table__
_campaign_demos = CampaignDemo.__table__
_segments = Segment.__table__
_labels = ProgressLabel.__table__
_edits = ProgressLabelEdit.__table__
_idem = IdempotencyRecord.__table__


@dataclass(frozen=True)
class ProgressSubmission:
    """One ``POST /api/labels/progress`` as the route received it."""

    token: str
    segment_id: int
    campaign_id: int
    value: float
    #: The route-scoped key (``progress:<header>``), or None without the header.
    idempotency_key: str | None = None


@dataclass(frozen=True)
class Outcome:
    """What to answer: a status code and a JSON body (``{"detail": ...}`` for errors)."""

    status_code: int
    body: dict[str, Any]
    headers: dict[str, str] = field(default_factory=dict)


_UNAUTHORIZED = {"WWW-Authenticate": "Bearer"}

# The statements, built once, each for a whole batch: building and cache-keying a Core statement
# per label cost more than executing it, and one statement for N labels costs little more than one.
# Four reads per batch: callers with their replayable answers, campaigns with membership,
# segments with their campaign, the callers' existing labels of those segments.
_CALLERS = (
    select(_tokens.c.token_hash, _annotators.c.id, _idem.c.key, _idem.c.status_code, _idem.c.response)
    .join(_tokens, _tokens.c.annotator_id == _annotators.c.id)
    .outerjoin(
        _idem,
        (_idem.c.annotator_id == _annotators.c.id) & _idem.c.key.in_(bindparam("keys", expanding=True)),
    )
    .where(
        _tokens.c.token_hash.in_(bindparam("hashes", expanding=True)),
        _tokens.c.revoked_at.is_(None),
        _tokens.c.expires_at.is_(None) | (_tokens.c.expires_at > bindparam("now")),
        _annotators.c.active.is_(True),
    )
)
_CAMPAIGNS = (
    select(_campaigns.c.id, _campaigns.c.mode, _campaigns.c.created_by, _members.c.annotator_id)
    .outerjoin(
        _members,
        (_members.c.campaign_id == _campaigns.c.id)
        & _members.c.annotator_id.in_(bindparam("who", expanding=True)),
    )
    .where(_campaigns.c.id.in_(bindparam("campaigns", expanding=True)))
)
_SEGMENTS = (
    select(
        _segments.c.id,
        _campaign_demos.c.campaign_id,
        _campaign_demos.c.criterion,
        _campaign_demos.c.score,
        _campaign_demos.c.round,
    )
    .outerjoin(
        _campaign_demos,
        (_campaign_demos.c.demo_id == _segments.c.demo_id)
        & _campaign_demos.c.campaign_id.in_(bindparam("campaigns", expanding=True)),
    )
    .where(_segments.c.id.in_(bindparam("segments", expanding=True)))
)
# By (segment, annotator) pairs, so the planner walks the segment index whatever its statistics
# say (a join here went through every label of the campaign on a freshly filled table).
_MINE = select(_labels.c.id, _labels.c.annotator_id, _labels.c.campaign_id, _labels.c.segment_id).where(
    tuple_(_labels.c.segment_id, _labels.c.annotator_id).in_(bindparam("pairs", expanding=True)),
    _labels.c.deleted_at.is_(None),
)
_REPLAYS = select(_idem.c.annotator_id, _idem.c.key, _idem.c.status_code, _idem.c.response).where(
    _idem.c.annotator_id.in_(bindparam("who", expanding=True)),
    _idem.c.key.in_(bindparam("keys", expanding=True)),
)
_INSERT_LABELS = insert(_labels).returning(_labels.c.id, sort_by_parameter_order=True)
_INSERT_EDITS = insert(_edits)
_DELETE_LABELS = delete(_labels).where(_labels.c.id.in_(bindparam("ids", expanding=True)))


def writer_engine(url: str, synchronous: str = "FULL") -> Engine:
    """An engine for the writer thread; on SQLite its transactions start with ``BEGIN IMMEDIATE``.

    No pre-ping (a round trip per batch): a dropped connection fails its batch with a 503 and the
    pool reconnects for the next. On Postgres no server-side prepared statements: the batch
    statements' ``IN`` lists change length with every batch, so psycopg would keep preparing.
    """
    parsed = make_url(url)
    if parsed.get_backend_name() != "sqlite":
        args = {"prepare_threshold": None} if parsed.get_driver_name() == "psycopg" else {}
        return create_engine(url, pool_size=1, max_overflow=0, connect_args=args)
    engine = make_engine(url, synchronous)

    # pysqlite opens transactions itself (and never as IMMEDIATE); take that over. No automatic
    # checkpoint in this connection's commits: one that comes after a large write (a dataset
    # import) copies the whole log back, and every label queued behind that commit waited for it
    # (about 1 s measured); the writer's checkpointer thread does it beside the writes instead.
    # No busy handler either: SQLite's sleeps in growing steps (up to 100 ms) while another writer
    # (an import's transaction) holds the lock, so a batch woke long after the lock was free; the
    # writer asks for the lock itself every millisecond instead (``_begin_immediate``).
    @event.listens_for(engine, "connect")
    def _no_implicit_begin(dbapi_conn: Any, _record: Any) -> None:
        dbapi_conn.isolation_level = None
        dbapi_conn.execute("PRAGMA wal_autocheckpoint=0")
        dbapi_conn.execute("PRAGMA busy_timeout=0")

    @event.listens_for(engine, "begin")
    def _begin_immediate(conn: Connection) -> None:
        raw = conn.connection.driver_connection
        deadline = time.monotonic() + LOCK_WAIT_S
        while True:
            try:
                raw.execute("BEGIN IMMEDIATE")
                return
            except sqlite3.OperationalError as exc:
                busy = "locked" in str(exc) or "busy" in str(exc)
                if not busy or time.monotonic() > deadline:
                    # As SQLAlchemy's own errors are: the writer fails this batch (503) and goes on.
                    raise OperationalError("BEGIN IMMEDIATE", None, exc) from exc
            time.sleep(LOCK_POLL_S)

    return engine


#: How long the label writer waits for SQLite's write lock before its batch fails (a 503), and how
#: often it asks for the lock meanwhile.
LOCK_WAIT_S = 30.0
LOCK_POLL_S = 0.001


#: Seconds between the label writer's WAL checkpoints on SQLite (see ``ProgressWriter._checkpoint``).
CHECKPOINT_EVERY_S = 1.0


#: Turns a stored label's fields into the response body (the API passes its schema's serialiser;
#: the body is also what a retried ``Idempotency-Key`` gets back).
Render = Callable[[dict[str, Any]], dict[str, Any]]


def _plain(fields: dict[str, Any]) -> dict[str, Any]:
    out = {k: v.isoformat() if hasattr(v, "isoformat") else v for k, v in fields.items() if k != "history"}
    out["source"] = fields["source"].value
    out["history"] = [
        {k: v.isoformat() if hasattr(v, "isoformat") else v for k, v in h.items()} for h in fields["history"]
    ]
    return out


class ProgressWriter:
    """The writer thread and its queue; :meth:`submit` is what the route awaits."""

    def __init__(self, engine: Engine, render: Render = _plain, max_batch: int = 256) -> None:
        self.engine = engine
        self.render = render
        self.max_batch = max_batch
        self._queue: queue.SimpleQueue[Any] = queue.SimpleQueue()
        self._thread: threading.Thread | None = None
        self._lock = threading.Lock()
        dialect_insert = pg_insert if engine.dialect.name == "postgresql" else sqlite_insert
        self._remember = (
            dialect_insert(_idem).on_conflict_do_nothing().returning(_idem.c.annotator_id, _idem.c.key)
        )
        #: Sizes of the batches committed so far (kept short; for tests and diagnostics).
        self.batch_sizes: deque[int] = deque(maxlen=1000)
        self._checkpointer: threading.Thread | None = None
        self._closing = threading.Event()

    @classmethod
    def for_url(
        cls, url: str, render: Render = _plain, max_batch: int = 256, synchronous: str = "FULL"
    ) -> ProgressWriter:
        """A writer on its own engine for ``url`` (``synchronous``: SQLite's, see ``make_engine``)."""
        return cls(writer_engine(url, synchronous), render=render, max_batch=max_batch)

    # -- the event-loop side ----------------------------------------------------------------------
    async def submit(self, sub: ProgressSubmission) -> Outcome:
        """Queue one submission and wait until its batch is committed (or refused)."""
        self._ensure_started()
        loop = asyncio.get_running_loop()
        future: asyncio.Future[Outcome] = loop.create_future()
        self._queue.put((sub, loop, future))
        return await future

    def _ensure_started(self) -> None:
        if self._thread is not None and self._thread.is_alive():
            return
        with self._lock:
            if self._thread is None or not self._thread.is_alive():
                self._thread = threading.Thread(target=self._run, name="phirl-label-writer", daemon=True)
                self._thread.start()
            alive = self._checkpointer is not None and self._checkpointer.is_alive()
            if self.engine.dialect.name == "sqlite" and not alive:
                self._closing.clear()
                self._checkpointer = threading.Thread(
                    target=self._checkpoint, name="phirl-wal-checkpoint", daemon=True
                )
                self._checkpointer.start()

    def close(self) -> None:
        """Stop the thread after what is queued is written; dispose of the engine."""
        if self._thread is not None and self._thread.is_alive():
            self._queue.put(None)
            self._thread.join(timeout=30)
        self._thread = None
        self._closing.set()
        if self._checkpointer is not None:
            self._checkpointer.join(timeout=30)
            self._checkpointer = None
        self.engine.dispose()

    def _checkpoint(self, every_s: float = CHECKPOINT_EVERY_S) -> None:
        """SQLite: copy the write-ahead log back into the database every ``every_s``, beside the writes.

        PASSIVE: it never waits for or blocks a writer (what readers still need stays in the log).
        """
        conn: Any = None
        try:
            while not self._closing.wait(every_s):
                try:
                    if conn is None:  # autocommit (see writer_engine): no BEGIN, no lock taken
                        conn = self.engine.raw_connection()
                    conn.cursor().execute("PRAGMA wal_checkpoint(PASSIVE)")
                except Exception:  # a busy moment or a lost connection: the next period tries again
                    if conn is not None:
                        conn.invalidate()
                    conn = None
        finally:
            if conn is not None:
                conn.close()

    # -- the writer thread --------------------------------------------------------------------
    def _run(self) -> None:
        while True:
            first = self._queue.get()
            if first is None:
                return
            batch = [first]
            stop = False
            while len(batch) < self.max_batch:
                try:
                    item = self._queue.get_nowait()
                except queue.Empty:
                    break
                if item is None:
                    stop = True
                    break
                batch.append(item)
            self._write(batch)
            if stop:
                return

    def _write(self, batch: list[Any]) -> None:
        outcomes: list[Outcome]
        try:
            with self.engine.begin() as conn:
                outcomes = self._write_batch(conn, [sub for sub, _loop, _fut in batch])
        except SQLAlchemyError as exc:
            if len(batch) > 1 and isinstance(exc, IntegrityError | DataError):
                # One bad submission must not fail the others: each is tried again on its own, in
                # order (the batch rolled back as a whole, so nothing of it was stored). Not when
                # the database itself is away: then every one would wait for it in turn.
                log.warning("a batch of %d progress labels failed; writing them one by one", len(batch))
                for item in batch:
                    self._write([item])
                return
            log.exception("%d progress label(s) could not be stored", len(batch))
            failed = Outcome(
                503, {"detail": "the label could not be stored; retry with the same Idempotency-Key"}
            )
            outcomes = [failed] * len(batch)
        self.batch_sizes.append(len(batch))
        for (_sub, loop, future), outcome in zip(batch, outcomes, strict=True):
            loop.call_soon_threadsafe(_resolve, future, outcome)

    def _write_batch(self, conn: Connection, subs: list[ProgressSubmission]) -> list[Outcome]:
        """Check and store a batch as if its submissions came one after another, in order."""
        hashes = [hash_token(s.token) for s in subs]
        state = _BatchState.read(conn, subs, hashes)
        callers = [state.who_of.get(h) for h in hashes]

        outcomes: list[Outcome | None] = [None] * len(subs)
        #: Per submission to store: (index, who); and what this batch itself already claimed.
        to_store: list[tuple[int, int]] = []
        first_of_key: dict[tuple[int, str], int] = {}
        first_of_item: dict[tuple[int, int, int], int] = {}
        # Repeats of an earlier submission in this batch -> that one's index: the same key (gets
        # the same answer), or the same segment without one (labelled already, by this batch).
        same_key: dict[int, int] = {}
        same_item: dict[int, int] = {}
        for i, (sub, who) in enumerate(zip(subs, callers, strict=True)):
            if who is None:
                outcomes[i] = _refusal(401, "invalid or revoked token", _UNAUTHORIZED)
                continue
            key = sub.idempotency_key
            if key is not None:
                if (who, key) in state.replays:
                    outcomes[i] = state.replays[(who, key)]
                    continue
                if (who, key) in first_of_key:
                    same_key[i] = first_of_key[(who, key)]
                    continue
            refused = state.check(sub, who)
            item = (who, sub.campaign_id, sub.segment_id)
            if refused is None and item in first_of_item:
                same_item[i] = first_of_item[item]
                continue
            if refused is not None:
                outcomes[i] = refused
                continue
            to_store.append((i, who))
            first_of_item[item] = i
            if key is not None:
                first_of_key[(who, key)] = i

        stored = self._store(conn, subs, to_store, state)
        for i, outcome in stored.items():
            outcomes[i] = outcome
        for i, j in same_key.items():
            outcomes[i] = outcomes[j]
        for i, j in same_item.items():
            first = outcomes[j]
            label = first.body.get("id") if first is not None and first.status_code == 201 else None
            if label is None:  # the earlier one was a replay of another answer: this gets the same
                outcomes[i] = first
            else:
                outcomes[i] = _refusal(
                    409, f"you labelled segment {subs[i].segment_id} already (label {label})"
                )
        return [o if o is not None else _refusal(500, "internal error") for o in outcomes]

    def _store(
        self,
        conn: Connection,
        subs: list[ProgressSubmission],
        items: list[tuple[int, int]],
        state: _BatchState,
    ) -> dict[int, Outcome]:
        """Insert the labels, then their keys' records with the answers; returns each outcome."""
        out: dict[int, Outcome] = {}
        if not items:
            return out
        now = utcnow()
        rows = [
            {
                "segment_id": subs[i].segment_id,
                "annotator_id": who,
                "campaign_id": subs[i].campaign_id,
                "value": subs[i].value,
                "start_value": None,
                "source": Source.human,
                "created_at": now,
                "updated_at": now,
                "deleted_at": None,
                "choice": state.in_campaign.get((subs[i].campaign_id, subs[i].segment_id)),
            }
            for i, who in items
        ]
        ids = list(conn.execute(_INSERT_LABELS, rows).scalars())
        edits = [
            {
                "label_id": label_id,
                "action": "created",
                "old_value": None,
                "new_value": row["value"],
                "at": now,
            }
            for label_id, row in zip(ids, rows, strict=True)
        ]
        conn.execute(_INSERT_EDITS, edits)
        records = []
        label_of_key: dict[tuple[int, str], int] = {}
        for (i, who), label_id, row, edit in zip(items, ids, rows, edits, strict=True):
            body = self.render(
                {
                    "id": label_id,
                    **{
                        k: row[k]
                        for k in ("segment_id", "annotator_id", "campaign_id", "value", "start_value")
                    },
                    "source": Source.human,
                    "created_at": now,
                    "updated_at": now,
                    "deleted": False,
                    "choice": row["choice"],
                    "history": [{k: v for k, v in edit.items() if k != "label_id"}],
                }
            )
            out[i] = Outcome(201, body)
            if (key := subs[i].idempotency_key) is not None:
                label_of_key[(who, key)] = label_id
                records.append(
                    {"annotator_id": who, "key": key, "status_code": 201, "response": body, "created_at": now}
                )
        if records:
            # A request with the same key in another API process may have stored it since we
            # read: then its answer stands (Postgres waits for its commit) and our label goes.
            kept = {(int(r.annotator_id), r.key) for r in conn.execute(self._remember, records)}
            lost = [wk for wk in label_of_key if wk not in kept]
            if lost:
                conn.execute(_DELETE_LABELS, {"ids": [label_of_key[wk] for wk in lost]})
                params = {"who": sorted({w for w, _ in lost}), "keys": sorted({k for _, k in lost})}
                firsts = {
                    (int(r.annotator_id), r.key): Outcome(int(r.status_code), r.response)
                    for r in conn.execute(_REPLAYS, params)
                }
                for i, who in items:
                    key = subs[i].idempotency_key
                    if key is not None and (who, key) in firsts:
                        out[i] = firsts[(who, key)]
        return out


def _refusal(status_code: int, detail: str, headers: dict[str, str] | None = None) -> Outcome:
    return Outcome(status_code, {"detail": detail}, headers or {})


@dataclass
class _BatchState:
    """What the database says about a batch's callers, campaigns and segments (four reads)."""

    who_of: dict[str, int]
    replays: dict[tuple[int, str], Outcome]
    campaigns: dict[int, tuple[Mode, int | None]]
    members: set[tuple[int, int]]
    segments: set[int]
    #: (campaign, segment) -> why the segment's demo is in the campaign's queue (label's ``choice``).
    in_campaign: dict[tuple[int, int], dict[str, Any] | None]
    mine: dict[tuple[int, int, int], int]

    @classmethod
    def read(cls, conn: Connection, subs: list[ProgressSubmission], hashes: list[str]) -> _BatchState:
        keys = sorted({s.idempotency_key for s in subs if s.idempotency_key is not None})
        who_of: dict[str, int] = {}
        replays: dict[tuple[int, str], Outcome] = {}
        for r in conn.execute(_CALLERS, {"hashes": sorted(set(hashes)), "keys": keys, "now": utcnow()}):
            who_of[r.token_hash] = int(r.id)
            if r.key is not None:
                replays[(int(r.id), r.key)] = Outcome(int(r.status_code), r.response)
        state = cls(who_of, replays, {}, set(), set(), {}, {})
        who = sorted(set(who_of.values()))
        if not who:
            return state
        campaign_ids = sorted({s.campaign_id for s in subs})
        for r in conn.execute(_CAMPAIGNS, {"campaigns": campaign_ids, "who": who}):
            state.campaigns[int(r.id)] = (Mode(r.mode), r.created_by)
            if r.annotator_id is not None:
                state.members.add((int(r.id), int(r.annotator_id)))
        params = {"segments": sorted({s.segment_id for s in subs}), "campaigns": campaign_ids}
        for r in conn.execute(_SEGMENTS, params):
            state.segments.add(int(r.id))
            if r.campaign_id is not None:
                choice = None
                if r.criterion is not None:
                    score = None if r.score is None else float(r.score)
                    choice = {"criterion": r.criterion, "score": score, "round": r.round}
                state.in_campaign[(int(r.campaign_id), int(r.id))] = choice
        pairs = sorted({(s.segment_id, who_of[h]) for s, h in zip(subs, hashes, strict=True) if h in who_of})
        for r in conn.execute(_MINE, {"pairs": pairs}):
            if r.campaign_id is not None:
                state.mine[(int(r.annotator_id), int(r.campaign_id), int(r.segment_id))] = int(r.id)
        return state

    def check(self, sub: ProgressSubmission, who: int) -> Outcome | None:
        """Campaign, then segment: 404 unknown, 403 outside, 409 wrong mode or labelled already.

        Membership (or being the campaign's creator) decides, whatever the caller's role.
        """
        cid, sid = sub.campaign_id, sub.segment_id
        campaign = self.campaigns.get(cid)
        if campaign is None:
            return _refusal(404, f"campaign {cid} not found")
        mode, created_by = campaign
        if (cid, who) not in self.members and created_by != who:
            return _refusal(403, f"you are not a member of campaign {cid}")
        if mode != Mode.progress:
            return _refusal(409, f"campaign {cid} collects preferences")
        if sid not in self.segments:
            return _refusal(404, f"segment {sid} not found")
        if (cid, sid) not in self.in_campaign:
            return _refusal(403, f"segment {sid} is not part of campaign {cid}")
        if (label := self.mine.get((who, cid, sid))) is not None:
            return _refusal(409, f"you labelled segment {sid} already (label {label})")
        return None


def _resolve(future: asyncio.Future[Outcome], outcome: Outcome) -> None:
    if not future.done():  # the client may have gone away meanwhile
        future.set_result(outcome)
