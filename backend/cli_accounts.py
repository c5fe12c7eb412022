"""``phirl accounts``: people and their tokens, from the server's machine (no token needed).

What the admin API does over REST, for the person who runs the server: list accounts, add an
annotator or researcher, issue another token or a sign-in link (a lost admin token is recovered
this way: ``PHIRL_ADMIN_TOKEN`` only bootstraps the first admin), revoke. The database is the
service's own (``PHIRL_DATABASE_URL``, default the SQLite file in ``PHIRL_DATA_DIR``).
"""

from __future__ import annotations

import re
from collections.abc import Iterator
from contextlib import contextmanager
from datetime import timedelta
from typing import TYPE_CHECKING, Annotated, Any

import typer
from rich.table import Table

from phirl.cli import _fail, console

if TYPE_CHECKING:
    from sqlalchemy.orm import Session

accounts_app = typer.Typer(
    help="People and their tokens (list, add, token, revoke), run on the server's machine.",
    no_args_is_help=True,
)

#: What the API allows in a name (``backend.api.schemas.AnnotatorCreate``).
_NAME = re.compile(r"^[^\x00-\x1f\x7f]{1,100}$")
_URL_HELP = "Where the app is served, for the printed sign-in link (default: PHIRL_PUBLIC_URL)."


def public_url(url: str | None) -> str:
    """``url``, or the service's ``PHIRL_PUBLIC_URL`` when none was given."""
    from backend.core.config import get_settings

    return url or get_settings().public_url


@contextmanager
def _session() -> Iterator[Session]:
    """A session on the service's database; a clear error when it was never migrated."""
    from sqlalchemy import inspect

    from backend.core.config import get_settings
    from backend.db.session import make_engine, make_session_factory, session_scope

    settings = get_settings()
    engine = make_engine(settings.resolved_database_url, settings.sqlite_synchronous)
    try:
        if "annotators" not in inspect(engine).get_table_names():
            raise _fail(
                f"no service database at {settings.resolved_database_url.split('@')[-1]}: "
                "run `phirl db upgrade` (or `make up`) first"
            )
        with session_scope(make_session_factory(engine)) as session:
            yield session
    finally:
        engine.dispose()


def sign_in_link(url: str, role: str, token: str) -> str:
    """The link that signs ``token``'s holder in: the annotation screen, or the dashboard."""
    page = "/" if role == "annotator" else "/dashboard.html"
    return f"{url.rstrip('/')}{page}#token={token}"


def _account(session: Session, name: str) -> Any:
    from sqlalchemy import select

    from backend.db.models import Annotator

    found = session.scalar(select(Annotator).where(Annotator.name == name))
    if found is None:
        raise _fail(f"no account named {name!r} (`phirl accounts list` shows them)")
    return found


def _show_token(name: str, role: str, token: str, url: str | None, expires: object = None) -> None:
    until = f", valid until {expires:%Y-%m-%d %H:%M} UTC" if expires is not None else ""
    console.print(f"token for {name!r} ({role}{until}; shown once): [bold]{token}[/bold]", soft_wrap=True)
    console.print(f"sign-in link: [bold]{sign_in_link(public_url(url), role, token)}[/bold]", soft_wrap=True)


@accounts_app.command("list")
def list_accounts() -> None:
    """Every account: role, whether active, tokens in use, campaigns it is a member of."""
    from sqlalchemy import func, select

    from backend.db.models import Annotator, CampaignMember, Token, utcnow

    with _session() as session:
        live = (
            select(Token.annotator_id, func.count(Token.id))
            .where(Token.usable(utcnow()))
            .group_by(Token.annotator_id)
        )
        tokens = dict(session.execute(live).all())
        members = select(CampaignMember.annotator_id, func.count()).group_by(CampaignMember.annotator_id)
        campaigns = dict(session.execute(members).all())
        table = Table("id", "name", "role", "active", "tokens in use", "campaigns", title="accounts")
        for a in session.scalars(select(Annotator).order_by(Annotator.id)):
            table.add_row(
                str(a.id),
                a.name,
                a.role.value,
                "yes" if a.active else "no",
                str(tokens.get(a.id, 0)),
                str(campaigns.get(a.id, 0)),
            )
        console.print(table)


@accounts_app.command("add")
def add_account(
    name: Annotated[str, typer.Argument(help="The account's name (unique, 1-100 characters).")],
    role: Annotated[str, typer.Option(help="annotator, researcher or admin.")] = "annotator",
    url: Annotated[str | None, typer.Option(help=_URL_HELP)] = None,
) -> None:
    """Add an account; prints its token and sign-in link once."""
    from sqlalchemy import select

    from backend.db.models import Annotator, Role
    from backend.services.accounts import create_annotator

    if not _NAME.match(name):
        raise _fail("a name is 1-100 printable characters")
    if role not in {r.value for r in Role}:
        raise _fail(f"role must be one of {[r.value for r in Role]}, got {role!r}")
    with _session() as session:
        if session.scalar(select(Annotator).where(Annotator.name == name)) is not None:
            raise _fail(f"an account named {name!r} exists (a new token: `phirl accounts token {name}`)")
        account, token = create_annotator(session, name, Role(role))
        console.print(f"added {role} {name!r} (id {account.id})")
        _show_token(name, role, token, url)


@accounts_app.command("token")
def new_token(
    name: Annotated[str, typer.Argument(help="The account's name.")],
    expires_in_days: Annotated[
        int, typer.Option(help="The token stops working after this many days (0: never).", min=0, max=3650)
    ] = 0,
    url: Annotated[str | None, typer.Option(help=_URL_HELP)] = None,
    revoke_others: Annotated[
        bool, typer.Option(help="Revoke the account's other tokens first (a lost one stops working).")
    ] = False,
) -> None:
    """Issue another token for an account; prints it and a link once.

    The account's other tokens keep working unless ``--revoke-others``.
    """
    from backend.db.models import utcnow
    from backend.services.accounts import issue_token, revoke_tokens

    with _session() as session:
        account = _account(session, name)
        if not account.active:
            raise _fail(f"account {name!r} is deactivated: its tokens would not sign in")
        expires = utcnow() + timedelta(days=expires_in_days) if expires_in_days else None
        if revoke_others:
            count = revoke_tokens(session, account)
            console.print(f"revoked {count} other token{'s' if count != 1 else ''} of {name!r}")
        token = issue_token(session, account, expires_at=expires)
        _show_token(name, account.role.value, token, url, expires)


@accounts_app.command("revoke")
def revoke(name: Annotated[str, typer.Argument(help="The account's name.")]) -> None:
    """Revoke every token of an account (it signs in again only with a new one)."""
    from backend.services.accounts import revoke_tokens

    with _session() as session:
        count = revoke_tokens(session, _account(session, name))
        console.print(f"revoked {count} token{'s' if count != 1 else ''} of {name!r}", soft_wrap=True)
