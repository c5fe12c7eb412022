"""Campaign instructions for annotators, with example frames for progress 0 and 100.

Revision ID: 0009
Revises: 0008
Create Date: 2026-12-18 14:20:00
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0009"
down_revision = "0008"
branch_labels = None
depends_on = None


def upgrade() -> None:
    """Apply this revision."""
    with op.batch_alter_table("campaigns") as batch:
        batch.add_column(sa.Column("instructions", sa.Text(), nullable=True))
        for name in ("example_0_segment_id", "example_100_segment_id"):
            batch.add_column(sa.Column(name, sa.Integer(), nullable=True))
            batch.create_foreign_key(
                f"fk_campaigns_{name}_segments", "segments", [name], ["id"], ondelete="SET NULL"
            )


def downgrade() -> None:
    """Revert this revision."""
    with op.batch_alter_table("campaigns") as batch:
        for name in ("example_100_segment_id", "example_0_segment_id"):
            batch.drop_constraint(f"fk_campaigns_{name}_segments", type_="foreignkey")
            batch.drop_column(name)
        batch.drop_column("instructions")
