"""Size and identity before a request body is read (an ASGI middleware).

FastAPI parses a route's body before it resolves the route's dependencies, so without this an
unauthenticated 64 MiB JSON array was parsed on the event loop before the 401 (55 s in which
every other request waited), and an upload was spooled whole before its token or size was
looked at. :class:`RequestGuard` sits in front of the app and, for every request that carries a
body:

1. refuses a declared ``Content-Length`` above the route's limit with 413 before reading a byte
   (a malformed one with 400);
2. refuses headers over 16 KiB in all with 431; under ``/api``, refuses a missing, unknown or
   revoked bearer token with 401, and a caller without the researcher role on the large-body
   routes (uploads, label imports) with 403, before reading a byte; the token check is cached
   for a few seconds on the small-body routes (the route's own check still runs after the small
   body, so a revoked token is refused there at once), never on the large-body ones;
3. counts the bytes as they stream in and answers 413 at the limit (chunked bodies, or a
   ``Content-Length`` that lies).

Limits: ``PHIRL_MAX_BODY_KB`` for JSON routes (default 1 MiB), 16 KiB for the label submits (a label
is about 100 bytes), ``PHIRL_MAX_IMPORT_MB`` for label imports and ``PHIRL_MAX_UPLOAD_MB`` for
dataset uploads.
"""

from __future__ import annotations

import json
import re
import time
from collections.abc import Callable
from typing import Any

import anyio
from fastapi import HTTPException
from sqlalchemy.orm import Session, sessionmaker
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from backend.core.config import Settings
from backend.core.security import hash_token
from backend.db.models import Role
from backend.db.session import session_scope
from backend.services.accounts import role_for_token_hash

#: Label submits: a body is about 100 bytes.
LABEL_BODY_LIMIT = 16 << 10
#: How long a token found valid is trusted by the guard (the route checks it again anyway).
TOKEN_TTL_S = 10.0
#: Tokens remembered at most (the cache is emptied when full).
TOKEN_CACHE_SIZE = 10_000
#: Most bytes of request headers (names and values): a 1 MB Authorization header was served.
MAX_HEADER_BYTES = 16 << 10

_DIGITS = re.compile(r"[0-9]{1,19}")
#: Headers that must come once: the guard and the app must agree on which value counts.
_SINGLE = frozenset({"content-length", "authorization", "transfer-encoding"})
_UPLOAD = re.compile(r"^/api/datasets/upload/?$")
_IMPORT = re.compile(r"^/api/datasets/[^/]+/labels/import/?$")
_LABELS = re.compile(r"^/api/labels/(progress|preference)/?$")
#: Roles that may send the large bodies (what those routes require).
_LARGE_BODY_ROLES = frozenset({Role.admin, Role.researcher})


class RequestGuard:
    """The middleware; ``session_factory`` is the app's database."""

    def __init__(self, app: ASGIApp, settings: Settings, session_factory: sessionmaker[Session]) -> None:
        self.app = app
        self.settings = settings
        self.session_factory = session_factory
        #: token hash -> (trusted until, monotonic s; role)
        self._tokens: dict[str, tuple[float, Role]] = {}

    def limit_for(self, path: str) -> tuple[int, str, bool]:
        """(bytes, the setting that sets it, whether the route takes large bodies) for ``path``."""
        s = self.settings
        if _UPLOAD.match(path):
            return s.max_upload_mb << 20, "PHIRL_MAX_UPLOAD_MB", True
        if _IMPORT.match(path):
            return s.max_import_mb << 20, "PHIRL_MAX_IMPORT_MB", True
        if _LABELS.match(path):
            return LABEL_BODY_LIMIT, "a label's size", False
        return s.max_body_kb << 10, "PHIRL_MAX_BODY_KB", False

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        """Check the request's size and caller, then pass it on (its body counted as it streams)."""
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        if sum(len(k) + len(v) for k, v in scope.get("headers", [])) > MAX_HEADER_BYTES:
            await _answer(send, 431, f"request headers too large: at most {MAX_HEADER_BYTES >> 10} KiB")
            return
        headers, repeated = _headers(scope)
        if repeated:  # two Content-Length or Authorization headers: which one counts is ambiguous
            await _answer(send, 400, f"repeated {repeated} header")
            return
        path: str = scope["path"]
        limit, setting, large = self.limit_for(path)
        declared: int | None = None
        if "content-length" in headers:
            raw = headers["content-length"]
            if not _DIGITS.fullmatch(raw):
                await _answer(send, 400, "malformed Content-Length header")
                return
            declared = int(raw)
            if declared > limit:
                await _answer(send, 413, _too_large(limit, setting))
                return
        # A body comes with a non-zero Content-Length or any Transfer-Encoding (its value's case
        # varies: "Chunked" must count too); uvicorn serves HTTP/1.1 only, where nothing else can.
        has_body = bool(declared) or "transfer-encoding" in headers
        if has_body and path.startswith("/api/") and scope["method"] not in ("GET", "HEAD"):
            refusal = await self._identity(headers.get("authorization", ""), large)
            if refusal is not None:
                status, detail = refusal
                extra = [(b"www-authenticate", b"Bearer")] if status == 401 else []
                await _answer(send, status, detail, extra)
                return
        # Counted whatever the headers said: the limit holds even for a body they did not announce.
        await self.app(scope, _counting(receive, limit, setting), send)

    async def _identity(self, authorization: str, large: bool) -> tuple[int, str] | None:
        """None when the caller may send this body; else (status, reason)."""
        scheme, _, token = authorization.partition(" ")
        if scheme.lower() != "bearer" or not token.strip():
            return 401, "missing bearer token"
        digest = hash_token(token.strip())
        now = time.monotonic()
        # The large bodies (uploads, imports) always ask the database: a token revoked or a role
        # taken away must not get hundreds of MiB spooled in the cache's few seconds.
        known = None if large else self._tokens.get(digest)
        if known is None or known[0] < now:
            role = await anyio.to_thread.run_sync(self._lookup, digest)
            if role is None:
                self._tokens.pop(digest, None)
                return 401, "invalid or revoked token"
            if len(self._tokens) >= TOKEN_CACHE_SIZE:
                self._tokens.clear()
            known = self._tokens[digest] = (now + TOKEN_TTL_S, role)
        if large and known[1] not in _LARGE_BODY_ROLES:
            return 403, "this needs the admin or researcher role"
        return None

    def _lookup(self, digest: str) -> Role | None:
        with session_scope(self.session_factory) as session:
            return role_for_token_hash(session, digest)


def _headers(scope: Scope) -> tuple[dict[str, str], str | None]:
    """The request's headers by lower-case name, and the name of a guarded one sent twice."""
    out: dict[str, str] = {}
    repeated = None
    for key, value in scope.get("headers", []):
        name = key.decode("latin-1").lower()
        if name in out and name in _SINGLE:
            repeated = name
        out[name] = value.decode("latin-1")
    return out, repeated


def _too_large(limit: int, setting: str) -> str:
    size = f"{limit >> 20} MiB" if limit >= 1 << 20 else f"{limit >> 10} KiB"
    return f"request body too large: the limit here is {size} ({setting})"


def _counting(receive: Receive, limit: int, setting: str) -> Callable[[], Any]:
    """``receive`` that raises 413 once more than ``limit`` body bytes came in."""
    seen = 0

    async def counted() -> Message:
        nonlocal seen
        message = await receive()
        if message["type"] == "http.request":
            seen += len(message.get("body", b""))
            if seen > limit:
                # Raised inside the route's body reading: FastAPI answers it as a 413 at once.
                raise HTTPException(413, _too_large(limit, setting))
        return message

    return counted


async def _answer(
    send: Send, status: int, detail: str, extra: list[tuple[bytes, bytes]] | None = None
) -> None:
    body = json.dumps({"detail": detail}).encode()
    headers = [(b"content-type", b"application/json"), (b"content-length", str(len(body)).encode())]
    # The body was not read: the client must not reuse the connection for its next request.
    headers.append((b"connection", b"close"))
    await send({"type": "http.response.start", "status": status, "headers": headers + (extra or [])})
    await send({"type": "http.response.body", "body": body})
