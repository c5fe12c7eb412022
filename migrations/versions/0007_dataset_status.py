"""Datasets imported in the background: datasets.status (importing, ready) and import_job_id.

Revision ID: 0007
Revises: 0006
Create Date: 2026-12-18 11:00:00
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0007"
down_revision = "0006"
branch_labels = None
depends_on = None


def upgrade() -> None:
    """Apply this revision."""
    with op.batch_alter_table("datasets") as batch:
        batch.add_column(sa.Column("status", sa.String(16), nullable=False, server_default="ready"))
        batch.add_column(sa.Column("import_job_id", sa.Integer(), nullable=True))


def downgrade() -> None:
    """Revert this revision; refused while a dataset is still being imported.

    Without its ``status`` such a dataset's half-written demos would look like a ready dataset.
    """
    importing = op.get_bind().execute(sa.text("SELECT name FROM datasets WHERE status = 'importing'")).all()
    if importing:
        names = ", ".join(repr(name) for (name,) in importing)
        raise RuntimeError(
            f"datasets {names} are still being imported: let the import finish, or cancel its job "
            "(which removes its rows), then downgrade"
        )
    with op.batch_alter_table("datasets") as batch:
        batch.drop_column("import_job_id")
        batch.drop_column("status")
