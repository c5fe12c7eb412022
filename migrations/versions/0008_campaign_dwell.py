"""Campaign settings of the annotator's screen: minimum clip dwell, where the slider starts.

Revision ID: 0008
Revises: 0007
Create Date: 2026-12-18 14:00:00
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0008"
down_revision = "0007"
branch_labels = None
depends_on = None


def upgrade() -> None:
    """Apply this revision."""
    with op.batch_alter_table("campaigns") as batch:
        batch.add_column(sa.Column("min_dwell_ms", sa.Integer(), nullable=True))
        batch.add_column(sa.Column("slider_start", sa.String(16), nullable=False, server_default="previous"))


def downgrade() -> None:
    """Revert this revision."""
    with op.batch_alter_table("campaigns") as batch:
        batch.drop_column("slider_start")
        batch.drop_column("min_dwell_ms")
