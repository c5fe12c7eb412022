"""The batching label writer: a batch behaves like its submissions one after another; a failed
commit acknowledges nothing; concurrent clients through the real app lose nothing."""

from __future__ import annotations

import asyncio
import shutil
import sqlite3
import threading
import time
from pathlib import Path

import httpx
import pytest
from fastapi.testclient import TestClient
from sqlalchemy import create_engine, func, select
from sqlalchemy.exc import OperationalError

from backend.db.models import IdempotencyRecord, ProgressLabel, ProgressLabelEdit
from backend.services import label_writer
from backend.services.label_writer import ProgressSubmission, ProgressWriter
from tests.backend.conftest import ADMIN_TOKEN, add_user


def _setup(client: TestClient, demo_file: Path) -> dict:
    """A campaign over two demos with one member (``a``) and one outsider (``b``)."""
    ds = client.post("/api/datasets", json={"path": str(demo_file), "name": "w"}).json()
    (ia, ha), (_ib, hb) = add_user(client, "a"), add_user(client, "b")
    camp = client.post(
        "/api/campaigns",
        json={"name": "w", "dataset_id": ds["id"], "fraction": 2 / 12, "seed": 3, "members": [ia]},
    ).json()
    demos = client.get(f"/api/campaigns/{camp['id']}").json()["demo_ids"]
    inside = [s["id"] for d in demos for s in client.get(f"/api/demos/{d}/segments").json()]
    other = next(
        d["id"] for d in client.get(f"/api/datasets/{ds['id']}/demos").json() if d["id"] not in demos
    )
    outside = client.get(f"/api/demos/{other}/segments").json()[0]["id"]
    token = {k: h["Authorization"].split()[1] for k, h in (("a", ha), ("b", hb))}
    return {"campaign": camp["id"], "inside": inside, "outside": outside, "token": token, "a": ia}


def _count(url: str, model: type) -> int:
    engine = create_engine(url)
    with engine.connect() as conn:
        n = conn.scalar(select(func.count()).select_from(model))
    engine.dispose()
    return int(n or 0)


def test_a_batch_is_judged_as_if_sequential(client: TestClient, demo_file: Path, db_url: str) -> None:
    s = _setup(client, demo_file)
    a, b, cid = s["token"]["a"], s["token"]["b"], s["campaign"]
    seg, seg2 = s["inside"][0], s["inside"][1]

    def sub(token: str, segment: int, key: str | None = None, campaign: int = cid) -> ProgressSubmission:
        return ProgressSubmission(token, segment, campaign, 40.0, f"progress:{key}" if key else None)

    batch = [
        sub(a, seg, key="k1"),  # stored
        sub(a, seg, key="k1"),  # the same key again in the same batch: the first answer
        sub(a, seg),  # the same segment without a key: labelled already, by this batch
        sub("nope", seg),  # unknown token
        sub(b, seg2),  # not a member
        sub(a, 10**6),  # unknown segment
        sub(a, seg2, campaign=10**6),  # unknown campaign
        sub(a, s["outside"]),  # outside the campaign
        sub(a, seg2, key="k2"),  # stored
    ]
    writer = ProgressWriter.for_url(db_url)
    try:
        with writer.engine.begin() as conn:
            out = writer._write_batch(conn, batch)
        codes = [o.status_code for o in out]
        assert codes == [201, 201, 409, 401, 403, 404, 404, 403, 201]
        assert out[1].body == out[0].body
        assert out[2].body["detail"] == f"you labelled segment {seg} already (label {out[0].body['id']})"
        assert out[3].headers == {"WWW-Authenticate": "Bearer"}
        assert out[0].body["history"][0]["action"] == "created" and out[0].body["value"] == 40.0
        # a later batch replays the stored answer for the key and refuses the segment
        with writer.engine.begin() as conn:
            again = writer._write_batch(conn, [sub(a, seg, key="k1"), sub(a, seg2)])
        assert again[0].body == out[0].body and again[0].status_code == 201
        assert again[1].status_code == 409
    finally:
        writer.close()
    assert _count(db_url, ProgressLabel) == 2
    assert _count(db_url, ProgressLabelEdit) == 2
    assert _count(db_url, IdempotencyRecord) == 2
    # the stored answer is what GET returns for the label
    got = client.get(f"/api/labels/progress/{out[0].body['id']}").json()
    assert got["id"] == out[0].body["id"] and got["value"] == 40.0 and got["segment_id"] == seg


def test_a_failed_commit_acknowledges_nothing(
    client: TestClient, demo_file: Path, db_url: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    s = _setup(client, demo_file)
    writer = ProgressWriter.for_url(db_url)
    original = writer._write_batch

    def fail_after_writing(conn, subs):  # type: ignore[no-untyped-def]
        original(conn, subs)  # the rows are written in the transaction ...
        raise OperationalError("COMMIT", {}, Exception("disk I/O error"))  # ... which then fails

    monkeypatch.setattr(writer, "_write_batch", fail_after_writing)

    async def go() -> list:
        subs = [ProgressSubmission(s["token"]["a"], seg, s["campaign"], 10.0) for seg in s["inside"][:5]]
        return await asyncio.gather(*(writer.submit(x) for x in subs))

    try:
        outcomes = asyncio.run(go())
    finally:
        writer.close()
    assert {o.status_code for o in outcomes} == {503}
    assert "retry" in outcomes[0].body["detail"]
    assert _count(db_url, ProgressLabel) == 0 and _count(db_url, ProgressLabelEdit) == 0


def test_concurrent_clients_lose_nothing_and_share_commits(
    client: TestClient, demo_file: Path, db_url: str
) -> None:
    s = _setup(client, demo_file)
    app = client.app
    members = [add_user(client, f"m{i}") for i in range(8)]
    client.post(f"/api/campaigns/{s['campaign']}/members", json={"annotator_ids": [i for i, _ in members]})

    async def one_client(headers: dict[str, str]) -> list[int]:
        transport = httpx.ASGITransport(app=app)
        async with httpx.AsyncClient(transport=transport, base_url="http://t", headers=headers) as c:
            ids = []
            for n, seg in enumerate(s["inside"]):
                body = {"segment_id": seg, "campaign_id": s["campaign"], "value": float(n)}
                r = await c.post("/api/labels/progress", json=body, headers={"Idempotency-Key": f"x{seg}"})
                assert r.status_code == 201, r.text
                ids.append(r.json()["id"])
            return ids

    async def all_clients() -> list[list[int]]:
        return await asyncio.gather(*(one_client(h) for _, h in members))

    acked = [i for ids in asyncio.run(all_clients()) for i in ids]
    assert len(acked) == len(set(acked)) == 8 * len(s["inside"])
    engine = create_engine(db_url)
    with engine.connect() as conn:
        stored = set(conn.scalars(select(ProgressLabel.id)))
    engine.dispose()
    assert stored == set(acked)
    writer: ProgressWriter = app.state.progress_writer
    assert max(writer.batch_sizes) > 1  # concurrent submissions shared a transaction
    assert client.headers["Authorization"] == f"Bearer {ADMIN_TOKEN}"


def test_on_sqlite_the_writer_never_checkpoints_in_a_commit_and_its_thread_does(
    client: TestClient, demo_file: Path, db_url: str, tmp_path: Path
) -> None:
    # A checkpoint inside the writer's commit after a dataset import held every queued label for
    # about 1 s (bench/api_load.py --import-demos): the writer's connection does none; a thread
    # beside it copies the log back every CHECKPOINT_EVERY_S.
    if not db_url.startswith("sqlite"):
        pytest.skip("SQLite's write-ahead log")
    s = _setup(client, demo_file)
    writer: ProgressWriter = client.app.state.progress_writer
    with writer.engine.connect() as conn:
        assert conn.exec_driver_sql("PRAGMA wal_autocheckpoint").scalar() == 0
    headers = {"Authorization": f"Bearer {s['token']['a']}"}
    for n, seg in enumerate(s["inside"]):
        body = {"segment_id": seg, "campaign_id": s["campaign"], "value": float(n)}
        assert client.post("/api/labels/progress", json=body, headers=headers).status_code == 201

    # The database file alone (without its -wal log) holds the labels: they were copied back.
    def in_the_file_alone() -> int:
        alone = tmp_path / "alone.db"
        shutil.copyfile(db_url.removeprefix("sqlite:///"), alone)
        raw = sqlite3.connect(alone)
        try:
            return int(raw.execute("SELECT count(*) FROM progress_labels").fetchone()[0])
        except sqlite3.DatabaseError:  # copied in the middle of a checkpoint: look again
            return -1
        finally:
            raw.close()

    end = time.monotonic() + 20 * label_writer.CHECKPOINT_EVERY_S
    while in_the_file_alone() != len(s["inside"]) and time.monotonic() < end:
        time.sleep(0.2)
    assert in_the_file_alone() == len(s["inside"])
    assert writer._checkpointer is not None and writer._checkpointer.is_alive()


def test_on_sqlite_the_writer_asks_for_the_lock_itself_and_gets_it_once_free(
    client: TestClient, demo_file: Path, db_url: str
) -> None:
    # SQLite's busy handler sleeps in growing steps (up to 100 ms) while another writer holds the
    # lock, so labels behind an import's transaction woke long after it committed: the writer's
    # connection has no busy handler and asks for the lock itself every LOCK_POLL_S instead.
    if not db_url.startswith("sqlite"):
        pytest.skip("SQLite's single write lock")
    s = _setup(client, demo_file)
    writer: ProgressWriter = client.app.state.progress_writer
    with writer.engine.connect() as conn:
        assert conn.exec_driver_sql("PRAGMA busy_timeout").scalar() == 0
    other = sqlite3.connect(db_url.removeprefix("sqlite:///"), isolation_level=None, check_same_thread=False)
    other.execute("BEGIN IMMEDIATE")  # another writer (an import's transaction) holds the lock
    released = threading.Event()

    def release_later() -> None:
        time.sleep(0.5)
        other.execute("COMMIT")
        released.set()

    threading.Thread(target=release_later, daemon=True).start()
    headers = {"Authorization": f"Bearer {s['token']['a']}"}
    body = {"segment_id": s["inside"][0], "campaign_id": s["campaign"], "value": 25.0}
    r = client.post("/api/labels/progress", json=body, headers=headers)
    assert released.is_set()  # it waited for the other writer, and was stored after it, not a 503
    assert r.status_code == 201 and r.json()["value"] == 25.0
    other.close()
    assert _count(db_url, ProgressLabel) == 1


def test_on_sqlite_a_lock_never_freed_fails_that_batch_alone_and_the_writer_goes_on(
    client: TestClient, demo_file: Path, db_url: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    if not db_url.startswith("sqlite"):
        pytest.skip("SQLite's single write lock")
    s = _setup(client, demo_file)
    monkeypatch.setattr(label_writer, "LOCK_WAIT_S", 0.3)
    other = sqlite3.connect(db_url.removeprefix("sqlite:///"), isolation_level=None, check_same_thread=False)
    other.execute("BEGIN IMMEDIATE")  # held longer than the writer waits
    headers = {"Authorization": f"Bearer {s['token']['a']}"}
    body = {"segment_id": s["inside"][0], "campaign_id": s["campaign"], "value": 10.0}
    r = client.post("/api/labels/progress", json=body, headers={**headers, "Idempotency-Key": "k-1"})
    assert r.status_code == 503 and "Idempotency-Key" in r.json()["detail"]
    other.execute("COMMIT")
    other.close()
    again = client.post("/api/labels/progress", json=body, headers={**headers, "Idempotency-Key": "k-1"})
    assert again.status_code == 201  # the writer thread is alive, and the retry is stored once
    assert _count(db_url, ProgressLabel) == 1
