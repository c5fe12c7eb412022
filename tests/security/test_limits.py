"""Issue 17, 1-2: size and identity are checked before a body is read; 413 at the limit.

Over a socket to a real uvicorn: a request declares a large body and sends none of it; the
answer must come back anyway (the server decided from the headers alone), at once.
"""

from __future__ import annotations

import contextlib
import json
import time
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from tests.backend.conftest import ADMIN_TOKEN, add_user
from tests.security.conftest import Served, run_async


def exchange(served: Served, head: str, body: bytes = b"", timeout: float = 5.0) -> tuple[int, dict, float]:
    """Send ``head`` (and ``body``); returns (status, JSON detail, seconds to the answer)."""
    with served.connect(timeout) as sock:
        t0 = time.monotonic()
        sock.sendall(head.encode() + body)
        data = b""
        while b"\r\n\r\n" not in data or len(data) < _expected(data):
            chunk = sock.recv(65536)
            if not chunk:
                break
            data += chunk
        took = time.monotonic() - t0
    status = int(data.split(b" ", 2)[1])
    payload = data.split(b"\r\n\r\n", 1)[1]
    return status, json.loads(payload) if payload else {}, took


def _expected(data: bytes) -> int:
    head, _, _ = data.partition(b"\r\n\r\n")
    for line in head.split(b"\r\n"):
        if line.lower().startswith(b"content-length:"):
            return len(head) + 4 + int(line.split(b":")[1])
    return len(data)


def post_head(path: str, length: int, token: str | None, ctype: str = "application/json") -> str:
    auth = f"Authorization: Bearer {token}\r\n" if token else ""
    return (
        f"POST {path} HTTP/1.1\r\nHost: t\r\n{auth}Content-Type: {ctype}\r\nContent-Length: {length}\r\n\r\n"
    )


def test_an_unauthenticated_64_mib_label_body_is_refused_from_its_headers(served: Served) -> None:
    # was: parsed for 55 s on the event loop (every request waited), +3.8 GB, then a 401
    status, body, took = exchange(served, post_head("/api/labels/progress", 64 << 20, None))
    assert status == 413 and "16 KiB" in body["detail"] and took < 1.0
    # within the label limit but without a token: 401 before the body is read (none is sent)
    status, body, took = exchange(served, post_head("/api/labels/progress", 8000, None))
    assert status == 401 and body["detail"] == "missing bearer token" and took < 1.0
    status, body, _ = exchange(served, post_head("/api/labels/progress", 8000, "phirl_not-a-token"))
    assert status == 401 and body["detail"] == "invalid or revoked token"


@pytest.mark.parametrize("chunked", ["chunked", "Chunked", "CHUNKED"])
def test_json_routes_have_a_limit_from_the_declared_length_and_while_streaming(
    served: Served, client: TestClient, chunked: str
) -> None:
    status, body, took = exchange(served, post_head("/api/jobs", 2 << 20, ADMIN_TOKEN))
    assert status == 413 and "PHIRL_MAX_BODY_KB" in body["detail"] and took < 1.0
    # a chunked body (no declared length) is cut off at the limit: 413 before the client is done
    head = (
        f"POST /api/jobs HTTP/1.1\r\nHost: t\r\nAuthorization: Bearer {ADMIN_TOKEN}\r\n"
        f"Content-Type: application/json\r\nTransfer-Encoding: {chunked}\r\n\r\n"
    )
    chunk = b"[" + b"1," * (64 << 10)
    sent = 0
    with served.connect() as sock:
        sock.sendall(head.encode())
        answer = b""
        try:
            while sent < 64 << 20 and not answer:
                sock.sendall(f"{len(chunk):x}\r\n".encode() + chunk + b"\r\n")
                sent += len(chunk)
                sock.setblocking(False)
                with contextlib.suppress(BlockingIOError):
                    answer = sock.recv(65536)
                sock.setblocking(True)
        except (BrokenPipeError, ConnectionResetError):
            pass
        sock.settimeout(5)
        while b"\r\n\r\n" not in answer:
            answer += sock.recv(65536)
    assert answer.startswith(b"HTTP/1.1 413") and sent < 16 << 20  # stopped near 1 MiB, not 64
    # the API still answers everyone else
    assert client.get("/api/health").status_code == 200


def test_malformed_or_repeated_headers_are_refused_by_the_guard_itself(client: TestClient) -> None:
    # uvicorn's own parser refuses most malformed lengths first; the guard must too, behind any server

    from backend.api.guard import RequestGuard

    reached = []

    async def app(scope, receive, send):  # type: ignore[no-untyped-def]
        reached.append(scope["path"])

    guard = RequestGuard(app, client.app.state.settings, client.app.state.session_factory)

    def status_of(headers: list[tuple[bytes, bytes]]) -> int:
        sent: list[dict] = []

        async def receive():  # type: ignore[no-untyped-def]
            return {"type": "http.request", "body": b"", "more_body": False}

        async def send(message):  # type: ignore[no-untyped-def]
            sent.append(message)

        scope = {"type": "http", "method": "POST", "path": "/api/jobs", "headers": headers}
        run_async(guard(scope, receive, send))
        return sent[0]["status"] if sent else 0

    auth = (b"authorization", f"Bearer {ADMIN_TOKEN}".encode())
    for value in (b"12abc", b"-5", b"9" * 30, "\u00b2".encode(), b""):
        assert status_of([auth, (b"content-length", value)]) == 400, value
    assert status_of([auth, (b"content-length", b"5"), (b"content-length", b"5")]) == 400
    assert status_of([auth, auth, (b"content-length", b"5")]) == 400
    assert reached == []
    assert status_of([auth, (b"content-length", b"5")]) == 0 and reached == ["/api/jobs"]  # passed on


def test_uploads_check_the_token_the_role_and_the_declared_size_first(
    served: Served, client: TestClient, settings
) -> None:  # type: ignore[no-untyped-def]
    # was: 300 MiB received without a token before the 401; 600 MiB spooled before the 413
    ctype = "multipart/form-data; boundary=x"
    status, _, took = exchange(served, post_head("/api/datasets/upload", 300 << 20, None, ctype))
    assert status == 413 and took < 1.0  # the test settings allow 1 MiB
    status, body, took = exchange(served, post_head("/api/datasets/upload", 500_000, None, ctype))
    assert status == 401 and took < 1.0
    _id, headers = add_user(client, "plain")
    token = headers["Authorization"].split()[1]
    status, body, took = exchange(served, post_head("/api/datasets/upload", 500_000, token, ctype))
    assert status == 403 and "researcher" in body["detail"] and took < 1.0
    status, body, took = exchange(served, post_head("/api/datasets/upload", 2 << 20, ADMIN_TOKEN, ctype))
    assert status == 413 and "PHIRL_MAX_UPLOAD_MB" in body["detail"] and took < 1.0
    uploads = Path(settings.data_dir) / "uploads"
    assert not uploads.exists() or not any(uploads.iterdir())  # nothing was spooled


def test_label_imports_take_a_larger_body_but_only_from_researchers(client: TestClient) -> None:
    _id, headers = add_user(client, "plain2")
    big = {"labels": {"demo_0": [{"x": "y" * 1000}] * 1500}}  # about 1.5 MB: over the JSON limit
    r = client.post("/api/datasets/1/labels/import", json=big, headers=headers)
    assert r.status_code == 403
    r = client.post("/api/datasets/1/labels/import", json=big)
    assert r.status_code in (404, 422) and r.status_code != 413  # judged on its content, not its size
    assert client.post("/api/jobs", json={"kind": "train", "x": "y" * (2 << 20)}).status_code == 413


def test_a_validation_error_does_not_echo_a_large_input(client: TestClient) -> None:
    r = client.post("/api/jobs", json={"kind": "train", "algo": "airl", "dataset_id": "x" * 500_000})
    assert r.status_code == 422 and len(r.content) < 2000
    detail = r.json()["detail"]
    assert any("not echoed" in str(e.get("input")) for e in detail)
    # small inputs are still shown, so a client sees what was wrong
    r = client.post("/api/jobs", json={"kind": "train", "algo": "airl", "dataset_id": "abc"})
    assert r.status_code == 422 and any(e.get("input") == "abc" for e in r.json()["detail"])


def test_every_api_route_that_takes_a_body_needs_a_token(client: TestClient) -> None:
    # The guard refuses a body without a token before reading it; no route may want one anyway.
    paths = client.get("/openapi.json").json()["paths"]
    taking = [(m, p) for p, ops in paths.items() for m, op in ops.items() if "requestBody" in op]
    assert len(taking) >= 10
    for method, path in taking:
        concrete = path.replace("{", "").replace("}", "")
        r = client.request(method.upper(), concrete, content=b"{}", headers={"Authorization": ""})
        assert r.status_code == 401, (method, path, r.status_code)
        authed = client.request(method.upper(), concrete, content=b"{}")
        assert authed.status_code != 401, (method, path)  # the admin's token gets past the guard


def test_huge_headers_are_refused(served: Served) -> None:
    head = f"GET /api/datasets HTTP/1.1\r\nHost: t\r\nAuthorization: Bearer {'x' * (64 << 10)}\r\n\r\n"
    with served.connect() as sock:
        sock.sendall(head.encode())
        answer = sock.recv(65536)
    # uvicorn's parser or the guard: either way a 4xx at once, never served
    assert answer.split(b" ")[1] in (b"400", b"431"), answer[:100]


def test_a_short_admin_token_is_refused_at_start() -> None:
    import pytest
    from pydantic import ValidationError

    from backend.core.config import Settings

    with pytest.raises(ValidationError, match="admin_token"):
        Settings(admin_token="admin")
