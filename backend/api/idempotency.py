"""``Idempotency-Key`` handling shared by the submit routes: replay the first result of a key."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import Header, status
from fastapi.responses import JSONResponse
from sqlalchemy import select
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from backend.db.models import Annotator, IdempotencyRecord

#: Longest ``Idempotency-Key`` accepted: with the longest route scope (``preference:``) it fits
#: the stored column (200 characters) with room to spare, so no key can fail a database write.
MAX_KEY_LENGTH = 128
#: What a key may hold: UUIDs, ULIDs, base64 and the like; no spaces or control characters.
KEY_PATTERN = r"^[A-Za-z0-9._:~+/=-]+$"

#: The request header, checked at the edge (a 422 naming it, before any database work).
IdempotencyKey = Annotated[
    str | None,
    Header(
        min_length=1,
        max_length=MAX_KEY_LENGTH,
        pattern=KEY_PATTERN,
        description=(
            f"A retry with the same key gets the first answer (1-{MAX_KEY_LENGTH} characters of"
            " A-Z a-z 0-9 . _ : ~ + / = -)."
        ),
    ),
]


def scoped_key(scope: str, key: str | None) -> str | None:
    """The stored key: one namespace per route, so a key reused on another route is not a replay."""
    return f"{scope}:{key}" if key else None


def replay(session: Session, who: Annotator, key: str | None) -> JSONResponse | None:
    """The response first given for ``key`` by this annotator, if any."""
    if key is None:
        return None
    done = session.scalar(
        select(IdempotencyRecord).where(
            IdempotencyRecord.annotator_id == who.id, IdempotencyRecord.key == key
        )
    )
    return None if done is None else JSONResponse(done.response, status_code=done.status_code)


def created(session: Session, who: Annotator, key: str | None, payload: dict[str, Any]) -> JSONResponse:
    """A 201 with ``payload``, remembered under ``key``.

    If a concurrent retry stored the key first, its response wins and this request's writes are
    rolled back with it, so one key never makes two rows.
    """
    if key is not None:
        try:
            with session.begin_nested():
                session.add(
                    IdempotencyRecord(annotator_id=who.id, key=key, status_code=201, response=payload)
                )
        except IntegrityError:
            session.rollback()
            first = replay(session, who, key)
            if first is None:
                raise
            return first
    return JSONResponse(payload, status_code=status.HTTP_201_CREATED)
