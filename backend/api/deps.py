"""Request dependencies: a DB session per request, the calling annotator, role checks."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from pathlib import Path as FilePath
from typing import Annotated, Any

from fastapi import Depends, HTTPException, Path, Query, Request, Response, status
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer
from sqlalchemy import Select
from sqlalchemy.orm import Session

from backend.core.config import Settings
from backend.db.models import Annotator, Role
from backend.db.session import session_scope
from backend.services.accounts import annotator_for_token

_bearer = HTTPBearer(auto_error=False)


def get_session(request: Request) -> Iterator[Session]:
    """A session whose transaction commits when the route returns and rolls back on errors."""
    with session_scope(request.app.state.session_factory) as session:
        yield session


def get_app_settings(request: Request) -> Settings:
    """The settings the app was built with."""
    return request.app.state.settings


#: ``scope="function"``: the transaction commits when the route returns, before the response is
#: sent, so a client told 201 finds the row and a failed commit is answered 500 (FastAPI's default
#: scope would commit after the response had gone out).
SessionDep = Annotated[Session, Depends(get_session, scope="function")]
#: A row id in a URL path (1 .. 2**31 - 1, what every backend's INTEGER holds).
PathId = Annotated[int, Path(ge=1, le=2_147_483_647)]
SettingsDep = Annotated[Settings, Depends(get_app_settings)]


#: The bearer credentials, if any (no database work; routes that check tokens themselves).
Bearer = Annotated[HTTPAuthorizationCredentials | None, Depends(_bearer)]


def current_annotator(session: SessionDep, creds: Bearer) -> Annotator:
    """The account behind the bearer token; 401 without a valid one."""
    if creds is None:
        raise HTTPException(
            status.HTTP_401_UNAUTHORIZED, "missing bearer token", headers={"WWW-Authenticate": "Bearer"}
        )
    annotator = annotator_for_token(session, creds.credentials)
    if annotator is None:
        raise HTTPException(
            status.HTTP_401_UNAUTHORIZED, "invalid or revoked token", headers={"WWW-Authenticate": "Bearer"}
        )
    return annotator


CurrentAnnotator = Annotated[Annotator, Depends(current_annotator)]


def require(*roles: Role) -> Callable[[Annotator], Annotator]:
    """A dependency that lets only ``roles`` through (403 otherwise)."""

    def check(annotator: CurrentAnnotator) -> Annotator:
        if annotator.role not in roles:
            allowed = " or ".join(r.value for r in roles)
            raise HTTPException(status.HTTP_403_FORBIDDEN, f"this needs the {allowed} role")
        return annotator

    return check


Admin = Annotated[Annotator, Depends(require(Role.admin))]
Researcher = Annotated[Annotator, Depends(require(Role.admin, Role.researcher))]


def server_path(settings: Settings, raw: str) -> str:
    """A server path a request names, if it lies under ``PHIRL_IMPORT_ROOTS`` (when set).

    Outside them the answer is the same 400 whether the path exists or not, and does not repeat
    the path, so a caller learns nothing about the disk.
    """
    roots = settings.roots
    if not roots:
        return raw
    resolved = FilePath(raw).expanduser().resolve()
    if not any(resolved.is_relative_to(root) for root in roots):
        raise HTTPException(status.HTTP_400_BAD_REQUEST, "server paths must lie under PHIRL_IMPORT_ROOTS")
    return str(resolved)


#: Rows a list answers at most by default, and at most when asked.
PAGE_DEFAULT, PAGE_MAX = 1000, 10_000


class Page:
    """A list's page: ``limit`` rows from the cursor ``after`` (the last id of the previous page).

    The answer is the same JSON array as ever; when more rows remain, the ``X-Next-After`` header
    holds the cursor for the next page (``frontend/api.js``'s ``apiAll`` follows it).
    """

    def __init__(
        self,
        response: Response,
        limit: Annotated[int, Query(ge=1, le=PAGE_MAX, description="Rows per page.")] = PAGE_DEFAULT,
        after: Annotated[
            int | None, Query(ge=0, le=2_147_483_647, description="X-Next-After of the previous page.")
        ] = None,
    ) -> None:
        self.response, self.limit, self.after = response, limit, after

    def apply(self, query: Select[Any], id_column: Any, newest_first: bool = False) -> Select[Any]:
        """``query`` ordered by ``id_column`` from the cursor, one row more than a page."""
        if self.after is not None:
            query = query.where(id_column < self.after if newest_first else id_column > self.after)
        order = id_column.desc() if newest_first else id_column
        return query.order_by(order).limit(self.limit + 1)

    def rows(
        self, session: Session, query: Select[Any], id_column: Any, newest_first: bool = False
    ) -> list[Any]:
        """The page's rows; sets ``X-Next-After`` when another page follows."""
        rows = list(session.scalars(self.apply(query, id_column, newest_first)))
        if len(rows) > self.limit:
            rows = rows[: self.limit]
            self.response.headers["X-Next-After"] = str(rows[-1].id)
        return rows


PageDep = Annotated[Page, Depends()]
