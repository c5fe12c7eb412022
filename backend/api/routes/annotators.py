"""Accounts and tokens (admin), and the caller's own account."""

from __future__ import annotations

from datetime import timedelta

from fastapi import APIRouter, HTTPException, status
from sqlalchemy import select

from backend.api.deps import Admin, CurrentAnnotator, PageDep, PathId, Researcher, SessionDep
from backend.api.schemas import (
    AnnotatorCreate,
    AnnotatorOut,
    AnnotatorWithToken,
    MemberProgress,
    TokenCreate,
    TokenOut,
)
from backend.db.models import Annotator, utcnow
from backend.services.accounts import create_annotator, issue_token, revoke_tokens
from backend.services.campaigns import member_progress

router = APIRouter(tags=["annotators"])


@router.get("/me", response_model=AnnotatorOut)
def me(who: CurrentAnnotator) -> Annotator:
    """The calling account."""
    return who


@router.post("/annotators", response_model=AnnotatorWithToken, status_code=status.HTTP_201_CREATED)
def add_annotator(body: AnnotatorCreate, session: SessionDep, _admin: Admin) -> AnnotatorWithToken:
    """Create an account; its token is in this response only."""
    if session.scalar(select(Annotator).where(Annotator.name == body.name)) is not None:
        raise HTTPException(status.HTTP_409_CONFLICT, f"an annotator named {body.name!r} exists")
    annotator, token = create_annotator(session, body.name, body.role)
    return AnnotatorWithToken(
        id=annotator.id, name=annotator.name, role=annotator.role, active=annotator.active, token=token
    )


@router.get("/annotators", response_model=list[AnnotatorOut])
def list_annotators(session: SessionDep, _who: Researcher, page: PageDep) -> list[Annotator]:
    """Every account, paged (researchers too: they choose campaign members by name)."""
    return page.rows(session, select(Annotator), Annotator.id)


@router.get("/annotators/progress", response_model=list[MemberProgress])
def people_progress(session: SessionDep, _who: Researcher) -> list[dict[str, int | bool]]:
    """Each person's labels per campaign (members, and anyone else with labels in one)."""
    return member_progress(session)


@router.post(
    "/annotators/{annotator_id}/tokens", response_model=TokenOut, status_code=status.HTTP_201_CREATED
)
def new_token(
    annotator_id: PathId, session: SessionDep, _admin: Admin, body: TokenCreate | None = None
) -> TokenOut:
    """Issue another token for an account (shown once), optionally expiring after some days."""
    annotator = session.get(Annotator, annotator_id)
    if annotator is None:
        raise HTTPException(status.HTTP_404_NOT_FOUND, f"annotator {annotator_id} not found")
    days = body.expires_in_days if body is not None else None
    expires = utcnow() + timedelta(days=days) if days else None
    return TokenOut(token=issue_token(session, annotator, expires_at=expires), expires_at=expires)


@router.delete("/annotators/{annotator_id}/tokens", status_code=status.HTTP_200_OK)
def revoke(annotator_id: PathId, session: SessionDep, _admin: Admin) -> dict[str, int]:
    """Revoke all of an account's tokens."""
    annotator = session.get(Annotator, annotator_id)
    if annotator is None:
        raise HTTPException(status.HTTP_404_NOT_FOUND, f"annotator {annotator_id} not found")
    return {"revoked": revoke_tokens(session, annotator)}
