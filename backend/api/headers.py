"""Security headers on every response, and tokens kept out of the access log.

The browser app is plain ES modules from this origin with no inline script or style, so its
Content-Security-Policy allows only ``'self'`` (plus ``blob:`` for the clips and posters the app
fetches with its token into object URLs). The ``/docs`` page loads Swagger UI from this origin
(``fastapi-offline``'s copy) with an inline bootstrap script; it gets a policy that allows exactly
that and nothing else.
"""

from __future__ import annotations

import logging
import re

from starlette.types import ASGIApp, Message, Receive, Scope, Send

#: The app's pages and the API's answers.
APP_CSP = (
    "default-src 'self'; img-src 'self' blob: data:; media-src 'self' blob:; object-src 'none'; "
    "base-uri 'none'; frame-ancestors 'none'; form-action 'self'"
)
#: The interactive docs (Swagger UI from this origin, an inline script that starts it).
DOCS_CSP = (
    "default-src 'self'; script-src 'self' 'unsafe-inline'; style-src 'self' 'unsafe-inline'; "
    "worker-src blob:; img-src 'self' data:; object-src 'none'; base-uri 'none'; frame-ancestors 'none'"
)
_COMMON = [
    (b"x-content-type-options", b"nosniff"),
    (b"x-frame-options", b"DENY"),
    # A sign-in link's token must never travel on in a Referer (the app's own requests included).
    (b"referrer-policy", b"no-referrer"),
]
#: FastAPI's docs pages, exactly (a prefix would cover any path that starts so).
_DOCS = frozenset({"/docs", "/docs/oauth2-redirect"})


class SecurityHeaders:
    """ASGI middleware adding the headers above to every HTTP response."""

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        """Pass the request on; add the headers to its response's start."""
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        csp = DOCS_CSP if scope["path"] in _DOCS else APP_CSP
        extra = [*_COMMON, (b"content-security-policy", csp.encode())]

        async def send_with_headers(message: Message) -> None:
            if message["type"] == "http.response.start":
                present = {k.lower() for k, _ in message.get("headers", [])}
                message["headers"] = list(message.get("headers", [])) + [
                    (k, v) for k, v in extra if k not in present
                ]
            await send(message)

        await self.app(scope, receive, send_with_headers)


_TOKEN_IN_QUERY = re.compile(r"((?:^|[?&])token=)[^&\s]*", re.IGNORECASE)


class ScrubTokens(logging.Filter):
    """Replace ``token=...`` in a logged request line by ``token=***`` (uvicorn's access log)."""

    def filter(self, record: logging.LogRecord) -> bool:
        """Scrub the record's arguments in place; never drops a record."""
        if isinstance(record.args, tuple):
            record.args = tuple(
                _TOKEN_IN_QUERY.sub(r"\1***", a) if isinstance(a, str) else a for a in record.args
            )
        return True


def scrub_access_log() -> None:
    """Install :class:`ScrubTokens` on uvicorn's access logger (once per process)."""
    logger = logging.getLogger("uvicorn.access")
    if not any(isinstance(f, ScrubTokens) for f in logger.filters):
        logger.addFilter(ScrubTokens())
