"""The FastAPI app: ``create_app(settings)``; ``phirl api`` serves it with uvicorn."""

from __future__ import annotations

import gc
import json
import math
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from pathlib import Path
from typing import Any

from fastapi import APIRouter, FastAPI, Request
from fastapi.encoders import jsonable_encoder
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse, RedirectResponse
from fastapi.staticfiles import StaticFiles
from fastapi_offline import FastAPIOffline

from backend.api.guard import RequestGuard
from backend.api.headers import SecurityHeaders, scrub_access_log
from backend.api.routes import (
    annotators,
    campaigns,
    datasets,
    experiments,
    gold,
    jobs,
    labels,
    media,
    preferences,
)
from backend.api.schemas import ProgressOut
from backend.core.config import Settings, get_settings
from backend.db.session import make_engine, make_session_factory, session_scope
from backend.services.accounts import bootstrap_admin
from backend.services.label_writer import ProgressWriter

#: The browser app's files (``frontend/`` of the checkout).
FRONTEND = Path(__file__).resolve().parent.parent / "frontend"


def _finite(value: Any) -> Any:
    """Replace NaN and infinities (which JSON cannot carry) by their names, recursively."""
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_finite(v) for v in value]
    return value


def _detail(text: str) -> dict[str, Any]:
    return {
        "description": text,
        "content": {"application/json": {"schema": {"type": "object", "properties": {"detail": {}}}}},
    }


#: Answers every /api route may give (documented in the OpenAPI spec, which schemathesis checks).
COMMON_RESPONSES: dict[int | str, dict[str, Any]] = {
    400: _detail("malformed request (a header, a file, a path outside PHIRL_IMPORT_ROOTS)"),
    401: _detail("missing, invalid, revoked or expired bearer token"),
    403: _detail("the caller's role or membership does not allow it"),
    404: _detail("no such row"),
    409: _detail("conflicts with what is stored"),
    413: _detail("request body over the route's limit (PHIRL_MAX_BODY_KB, ..._IMPORT_MB, ..._UPLOAD_MB)"),
    431: _detail("request headers over 16 KiB"),
    503: _detail("the database or broker is away for a moment; retry"),
}

#: A rejected input longer than this (as JSON) is described in a 422, not echoed.
ECHO_LIMIT = 200


def _short_input(value: Any) -> Any:
    """``value`` if it is small, else a description (a 1 MiB array is not sent back)."""
    try:
        size = len(json.dumps(jsonable_encoder(_finite(value))))
    except (TypeError, ValueError):
        size = ECHO_LIMIT + 1
    if size <= ECHO_LIMIT:
        return value
    kind = type(value).__name__
    count = f" of {len(value)} items" if isinstance(value, list | dict) else ""
    return f"<{kind}{count}, {size} characters as JSON: not echoed>"


async def _validation_error(_request: Request, exc: Exception) -> JSONResponse:
    # FastAPI's own handler echoes the rejected input whole (a 64 MiB body came back in the
    # 422), and an "Infinity" in a body then fails to encode: a 500 instead of the 422.
    errors = exc.errors() if isinstance(exc, RequestValidationError) else [{"msg": str(exc)}]
    shown = [{**e, "input": _short_input(e["input"])} if "input" in e else e for e in errors]
    return JSONResponse(status_code=422, content={"detail": jsonable_encoder(_finite(shown))})


def create_app(settings: Settings | None = None) -> FastAPI:
    """Build the app on the settings' database (which must be migrated: ``phirl db upgrade``)."""
    settings = settings or get_settings()

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        # Move everything built at start-up (imports, the app, the ORM's registries) out of the
        # collector's reach: full collections over that heap stalled every request in flight for
        # 30-70 ms, the whole p99 of a label submit under load (docs/BENCHMARKS.md).
        gc.freeze()
        yield
        app.state.progress_writer.close()
        app.state.engine.dispose()

    # Swagger UI and ReDoc from the package's static copy, not a CDN: /docs works offline.
    app = FastAPIOffline(
        title="phirl",
        version="0.1.0",
        docs_url="/docs",
        redoc_url=None,  # ReDoc's bundle fetches its logo from a CDN: /docs alone
        openapi_url="/openapi.json",
        favicon_url="/favicon.svg",
        lifespan=lifespan,
    )
    engine = make_engine(settings.resolved_database_url, settings.sqlite_synchronous)
    app.add_exception_handler(RequestValidationError, _validation_error)
    app.state.settings = settings
    app.state.engine = engine
    app.state.session_factory = make_session_factory(engine)
    # Size and identity before any body is read (backend.api.guard).
    app.add_middleware(RequestGuard, settings=settings, session_factory=app.state.session_factory)
    # Outermost: every answer carries them, the guard's refusals included (backend.api.headers).
    app.add_middleware(SecurityHeaders)
    scrub_access_log()
    # Progress labels are written in batches by one thread (see backend.services.label_writer).
    app.state.progress_writer = ProgressWriter.for_url(
        settings.resolved_database_url,
        render=lambda fields: ProgressOut(**fields).model_dump(mode="json"),
        synchronous=settings.sqlite_synchronous,
    )
    if settings.admin_token:
        with session_scope(app.state.session_factory) as session:
            bootstrap_admin(session, settings.admin_token)

    # What any route may answer besides its own codes (the guard's refusals, auth, validation).
    api = APIRouter(prefix="/api", responses=COMMON_RESPONSES)

    @api.get("/health", tags=["meta"])
    def health() -> dict[str, str]:
        """Liveness check."""
        return {"status": "ok"}

    for module in (datasets, annotators, campaigns, gold, labels, preferences, media, jobs, experiments):
        api.include_router(module.router)
    app.include_router(api)

    @app.get("/favicon.ico", include_in_schema=False)
    def favicon() -> RedirectResponse:
        """Browsers ask for it whatever the page says; the app's icon is an SVG."""
        return RedirectResponse("/favicon.svg", status_code=301)

    if FRONTEND.is_dir():  # the browser app: plain ES modules and CSS, no build step
        app.mount("/", StaticFiles(directory=FRONTEND, html=True), name="frontend")
    return app
