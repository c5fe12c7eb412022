"""Gold items (issue 20): segments with a reference progress, mixed into annotators' queues.

Revision ID: 0013
Revises: 0012
Create Date: 2026-12-24 13:10:00
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0013"
down_revision = "0012"
branch_labels = None
depends_on = None


def upgrade() -> None:
    """Apply this revision."""
    with op.batch_alter_table("campaigns") as batch:
        batch.add_column(sa.Column("gold_rate", sa.Float(), nullable=False, server_default="0"))
    op.create_table(
        "gold_items",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("campaign_id", sa.Integer(), nullable=False),
        sa.Column("segment_id", sa.Integer(), nullable=False),
        sa.Column("value", sa.Float(), nullable=False),
        sa.Column("created_by", sa.Integer(), nullable=True),
        sa.Column("created_at", sa.DateTime(timezone=True), nullable=False),
        sa.ForeignKeyConstraint(
            ["campaign_id"],
            ["campaigns.id"],
            name=op.f("fk_gold_items_campaign_id_campaigns"),
            ondelete="CASCADE",
        ),
        sa.ForeignKeyConstraint(
            ["segment_id"],
            ["segments.id"],
            name=op.f("fk_gold_items_segment_id_segments"),
            ondelete="CASCADE",
        ),
        sa.ForeignKeyConstraint(
            ["created_by"],
            ["annotators.id"],
            name=op.f("fk_gold_items_created_by_annotators"),
            ondelete="SET NULL",
        ),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_gold_items")),
        sa.UniqueConstraint("campaign_id", "segment_id", name=op.f("uq_gold_items_campaign_id")),
    )
    op.create_index(op.f("ix_gold_items_campaign_id"), "gold_items", ["campaign_id"])


def downgrade() -> None:
    """Revert this revision."""
    op.drop_index(op.f("ix_gold_items_campaign_id"), table_name="gold_items")
    op.drop_table("gold_items")
    with op.batch_alter_table("campaigns") as batch:
        batch.drop_column("gold_rate")
