"""A researcher's exclusion of a progress label, with its reason (kept in the label's history).

Revision ID: 0010
Revises: 0009
Create Date: 2026-12-18 19:30:00
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0010"
down_revision = "0009"
branch_labels = None
depends_on = None


def upgrade() -> None:
    """Apply this revision."""
    with op.batch_alter_table("progress_labels") as batch:
        batch.add_column(sa.Column("excluded_at", sa.DateTime(timezone=True), nullable=True))
        batch.add_column(sa.Column("excluded_reason", sa.Text(), nullable=True))
    with op.batch_alter_table("progress_label_edits") as batch:
        batch.add_column(sa.Column("note", sa.Text(), nullable=True))


def downgrade() -> None:
    """Revert this revision."""
    with op.batch_alter_table("progress_label_edits") as batch:
        batch.drop_column("note")
    with op.batch_alter_table("progress_labels") as batch:
        batch.drop_column("excluded_reason")
        batch.drop_column("excluded_at")
