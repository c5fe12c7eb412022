"""Who made a label change for its annotator (an import's researcher): progress_label_edits.by_id.

Revision ID: 0005
Revises: 0004
Create Date: 2026-12-18 07:45:00
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0005"
down_revision = "0004"
branch_labels = None
depends_on = None


def upgrade() -> None:
    """Apply this revision."""
    # batch mode: SQLite adds a foreign key by rebuilding the table
    with op.batch_alter_table("progress_label_edits") as batch:
        batch.add_column(sa.Column("by_id", sa.Integer(), nullable=True))
        batch.create_foreign_key(
            op.f("fk_progress_label_edits_by_id_annotators"),
            "annotators",
            ["by_id"],
            ["id"],
            ondelete="SET NULL",
        )


def downgrade() -> None:
    """Revert this revision."""
    with op.batch_alter_table("progress_label_edits") as batch:
        batch.drop_constraint(op.f("fk_progress_label_edits_by_id_annotators"), type_="foreignkey")
        batch.drop_column("by_id")
