"""``Idempotency-Key`` handling shared by the submit routes: replay the first result of a key."""

from __future__ import annotations

from typing import Any

from fastapi import status
from fastapi.responses import JSONResponse
from sqlalchemy import select
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from backend.db.models import Annotator, IdempotencyRecord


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
