"""Annotator accounts and their tokens."""

from __future__ import annotations

from datetime import datetime
from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session

from backend.core.security import hash_token, new_token
from backend.db.models import Annotator, Role, Token, utcnow


def create_annotator(session: Session, name: str, role: Role) -> tuple[Annotator, str]:
    """A new account and its first token (returned in plain text once, stored hashed)."""
    annotator = Annotator(name=name, role=role)
    session.add(annotator)
    session.flush()
    return annotator, issue_token(session, annotator)


def issue_token(
    session: Session, annotator: Annotator, token: str | None = None, expires_at: datetime | None = None
) -> str:
    """Add a token for ``annotator`` (valid until ``expires_at``, if given); returns the plain token."""
    token = token or new_token()
    session.add(Token(annotator_id=annotator.id, token_hash=hash_token(token), expires_at=expires_at))
    session.flush()
    return token


def _owned_by_token(digest: str) -> tuple[Any, ...]:
    """The conditions of an active account holding a usable token whose hash is ``digest``."""
    return (Token.token_hash == digest, Token.usable(utcnow()), Annotator.active.is_(True))


def annotator_for_token(session: Session, token: str) -> Annotator | None:
    """The active account a token belongs to, if the token is valid, not revoked, not expired."""
    query = select(Annotator).join(Token, Token.annotator_id == Annotator.id)
    return session.scalar(query.where(*_owned_by_token(hash_token(token))))


def role_for_token_hash(session: Session, digest: str) -> Role | None:
    """The role of the account behind a token's hash, on the same terms (the request guard's)."""
    query = select(Annotator.role).join(Token, Token.annotator_id == Annotator.id)
    return session.scalar(query.where(*_owned_by_token(digest)))


def revoke_tokens(session: Session, annotator: Annotator) -> int:
    """Revoke every token of an account; returns how many."""
    rows = session.scalars(
        select(Token).where(Token.annotator_id == annotator.id, Token.revoked_at.is_(None))
    )
    count = 0
    for row in rows:
        row.revoked_at = utcnow()
        count += 1
    return count


def bootstrap_admin(session: Session, token: str | None, name: str = "admin") -> tuple[Annotator, str] | None:
    """Create the first admin when the database has none.

    With ``token`` (``PHIRL_ADMIN_TOKEN``) that token is the admin's; without, a fresh one is
    made and returned so the caller can print it once. Returns None when an admin exists.
    """
    if session.scalar(select(Annotator).where(Annotator.role == Role.admin)) is not None:
        return None
    admin = Annotator(name=name, role=Role.admin)
    session.add(admin)
    session.flush()
    return admin, issue_token(session, admin, token)
