"""A researcher's exclusion of a preference answer, with who did it and why.

Revision ID: 0011
Revises: 0010
Create Date: 2026-12-24 07:00:00
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0011"
down_revision = "0010"
branch_labels = None
depends_on = None


def upgrade() -> None:
    """Apply this revision."""
    with op.batch_alter_table("preference_labels") as batch:
        batch.add_column(sa.Column("excluded_at", sa.DateTime(timezone=True), nullable=True))
        batch.add_column(sa.Column("excluded_reason", sa.Text(), nullable=True))
        batch.add_column(sa.Column("excluded_by_id", sa.Integer(), nullable=True))
        batch.create_foreign_key(
            op.f("fk_preference_labels_excluded_by_id_annotators"),
            "annotators",
            ["excluded_by_id"],
            ["id"],
            ondelete="SET NULL",
        )


def downgrade() -> None:
    """Revert this revision."""
    with op.batch_alter_table("preference_labels") as batch:
        batch.drop_constraint(op.f("fk_preference_labels_excluded_by_id_annotators"), type_="foreignkey")
        batch.drop_column("excluded_by_id")
        batch.drop_column("excluded_reason")
        batch.drop_column("excluded_at")
