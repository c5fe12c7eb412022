"""Active selection (issue 20): campaigns' selection, demos' queue positions and reasons.

A campaign's selection and budget, each campaign demo's queue position and why it was chosen,
and each progress label's record of that choice.

Revision ID: 0012
Revises: 0011
Create Date: 2026-12-24 12:20:00
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0012"
down_revision = "0011"
branch_labels = None
depends_on = None


def upgrade() -> None:
    """Apply this revision."""
    with op.batch_alter_table("campaigns") as batch:
        batch.add_column(sa.Column("selection", sa.String(16), nullable=False, server_default="random"))
        batch.add_column(sa.Column("budget", sa.Integer(), nullable=True))
    with op.batch_alter_table("campaign_demos") as batch:
        batch.add_column(sa.Column("position", sa.Integer(), nullable=True))
        batch.add_column(sa.Column("criterion", sa.String(32), nullable=True))
        batch.add_column(sa.Column("score", sa.Float(), nullable=True))
        batch.add_column(sa.Column("round", sa.Integer(), nullable=True))
    with op.batch_alter_table("progress_labels") as batch:
        batch.add_column(sa.Column("choice", sa.JSON(), nullable=True))
    # Campaigns made before: their demos were a seeded share ("fraction") or a named list.
    op.execute(
        "UPDATE campaign_demos SET round = 0, criterion = CASE WHEN (SELECT fraction FROM campaigns "
        "WHERE campaigns.id = campaign_demos.campaign_id) IS NULL THEN 'named' ELSE 'random' END"
    )


def downgrade() -> None:
    """Revert this revision."""
    with op.batch_alter_table("progress_labels") as batch:
        batch.drop_column("choice")
    with op.batch_alter_table("campaign_demos") as batch:
        for name in ("round", "score", "criterion", "position"):
            batch.drop_column(name)
    with op.batch_alter_table("campaigns") as batch:
        batch.drop_column("budget")
        batch.drop_column("selection")
