"""Issue 17, 3: one bad Idempotency-Key never fails anyone else's request.

Was (Postgres): a 192-200 character key overflowed the stored column (``progress:`` + key in 200
characters), so the writer's whole batch failed with 503, other annotators' labels included; the
preference route answered 500.
"""

from __future__ import annotations

import asyncio
from pathlib import Path

import httpx
import pytest
from fastapi.testclient import TestClient

from backend.api.idempotency import MAX_KEY_LENGTH
from backend.db.models import IdempotencyRecord, ProgressLabel
from backend.services.label_writer import ProgressSubmission, ProgressWriter
from tests.backend.conftest import add_user
from tests.backend.test_label_writer import _count
from tests.security.conftest import run_async


def _campaign(client: TestClient, demo_file: Path, members: int) -> tuple[int, list[int], list[dict]]:
    ds = client.post("/api/datasets", json={"path": str(demo_file), "name": "k"}).json()
    users = [add_user(client, f"u{i}") for i in range(members)]
    camp = client.post(
        "/api/campaigns",
        json={
            "name": "k",
            "dataset_id": ds["id"],
            "fraction": 1.0,
            "seed": 0,
            "members": [i for i, _ in users],
        },
    ).json()
    segments = [
        s["id"]
        for d in client.get(f"/api/campaigns/{camp['id']}").json()["demo_ids"]
        for s in client.get(f"/api/demos/{d}/segments").json()
    ]
    return camp["id"], segments, [h for _, h in users]


@pytest.mark.parametrize("key", ["k" * 192, "k" * 200, "k" * (MAX_KEY_LENGTH + 1), "a b", "", "key;drop"])
def test_a_bad_key_is_refused_at_the_edge_on_both_routes(
    client: TestClient, demo_file: Path, db_url: str, key: str
) -> None:
    campaign, segments, (headers,) = _campaign(client, demo_file, 1)
    body = {"segment_id": segments[0], "campaign_id": campaign, "value": 10.0}
    r = client.post("/api/labels/progress", json=body, headers={**headers, "Idempotency-Key": key})
    assert r.status_code == 422, r.text
    assert r.json()["detail"][0]["loc"] == ["header", "idempotency-key"]
    r = client.post(
        "/api/labels/preference",
        json={"pair_id": 1, "choice": "left"},
        headers={**headers, "Idempotency-Key": key},
    )
    assert r.status_code == 422, r.text  # was 500 on Postgres
    assert [e["loc"] for e in r.json()["detail"]] == [["header", "idempotency-key"]]
    assert _count(db_url, ProgressLabel) == 0 and _count(db_url, IdempotencyRecord) == 0
    # the longest good key works, and a retry with it is a replay
    good = "K" * MAX_KEY_LENGTH
    first = client.post("/api/labels/progress", json=body, headers={**headers, "Idempotency-Key": good})
    again = client.post("/api/labels/progress", json=body, headers={**headers, "Idempotency-Key": good})
    assert first.status_code == again.status_code == 201 and first.json() == again.json()


def test_concurrent_bad_keys_do_not_fail_other_annotators_labels(
    client: TestClient, demo_file: Path, db_url: str
) -> None:
    campaign, segments, (bad, good) = _campaign(client, demo_file, 2)

    async def go() -> list[httpx.Response]:
        transport = httpx.ASGITransport(app=client.app)
        async with httpx.AsyncClient(transport=transport, base_url="http://t") as c:
            sends = []
            for i, seg in enumerate(segments[:8]):
                body = {"segment_id": seg, "campaign_id": campaign, "value": 50.0}
                if i % 2:
                    sends.append(
                        c.post(
                            "/api/labels/progress", json=body, headers={**good, "Idempotency-Key": f"ok-{i}"}
                        )
                    )
                else:
                    sends.append(
                        c.post(
                            "/api/labels/progress", json=body, headers={**bad, "Idempotency-Key": "x" * 195}
                        )
                    )
            return await asyncio.gather(*sends)

    codes = [r.status_code for r in run_async(go())]
    assert codes == [422, 201] * 4
    assert _count(db_url, ProgressLabel) == 4


def test_a_row_that_fails_in_the_database_fails_alone(
    client: TestClient, demo_file: Path, db_url: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    campaign, segments, headers = _campaign(client, demo_file, 2)
    tokens = [h["Authorization"].split()[1] for h in headers]
    poison = segments[3]
    writer = ProgressWriter.for_url(db_url)
    original = writer._write_batch
    calls: list[int] = []

    def failing(error: Exception):  # type: ignore[no-untyped-def]
        def write(conn, subs):  # type: ignore[no-untyped-def]
            calls.append(len(subs))
            out = original(conn, subs)  # written in the transaction ...
            if any(s.segment_id == poison for s in subs):
                raise error  # ... which then fails
            return out

        return write

    def one_batch(subs: list[ProgressSubmission]) -> list[int]:
        async def go() -> list[int]:  # the eight as one batch, as the writer thread takes them
            loop = asyncio.get_running_loop()
            items = [(sub, loop, loop.create_future()) for sub in subs]
            await asyncio.to_thread(writer._write, items)
            return [(await fut).status_code for _s, _l, fut in items]

        return run_async(go())

    def subs(tag: str) -> list[ProgressSubmission]:
        return [
            ProgressSubmission(tokens[i % 2], seg, campaign, 20.0, f"progress:{tag}{seg}")
            for i, seg in enumerate(segments[:8])
        ]

    from sqlalchemy.exc import DataError, OperationalError

    try:
        # the database is away: the whole batch fails at once (not 8 tries, each waiting for it)
        monkeypatch.setattr(
            writer, "_write_batch", failing(OperationalError("COMMIT", {}, Exception("gone")))
        )
        assert one_batch(subs("a")) == [503] * 8 and calls == [8]
        # one row the database refuses (a too-long value on Postgres): that row alone fails
        calls.clear()
        too_long = DataError("INSERT", {}, Exception("value too long for type character varying(200)"))
        monkeypatch.setattr(writer, "_write_batch", failing(too_long))
        assert one_batch(subs("b")) == [201, 201, 201, 503, 201, 201, 201, 201]
        assert calls == [8, 1, 1, 1, 1, 1, 1, 1, 1]
    finally:
        writer.close()
    assert _count(db_url, ProgressLabel) == 7 and _count(db_url, IdempotencyRecord) == 7
