"""Whose labels a gold item's reference came from; earlier campaigns' "all" criterion and budget.

Revision ID: 0014
Revises: 0013
Create Date: 2026-12-24 13:20:00
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0014"
down_revision = "0013"
branch_labels = None
depends_on = None


def upgrade() -> None:
    """Apply this revision."""
    with op.batch_alter_table("gold_items") as batch:
        batch.add_column(sa.Column("source_annotator_id", sa.Integer(), nullable=True))
        batch.create_foreign_key(
            op.f("fk_gold_items_source_annotator_id_annotators"),
            "annotators",
            ["source_annotator_id"],
            ["id"],
            ondelete="SET NULL",
        )
    # Campaigns over every demo of their dataset (a fraction of 1, as each online round's is)
    # chose "all" of them; a campaign with no budget labels the demos it has (both idempotent).
    op.execute(
        "UPDATE campaign_demos SET criterion = 'all' WHERE criterion = 'random' AND campaign_id IN "
        "(SELECT id FROM campaigns WHERE fraction >= 1 AND selection = 'random')"
    )
    op.execute(
        "UPDATE campaigns SET budget = (SELECT count(*) FROM campaign_demos WHERE "
        "campaign_demos.campaign_id = campaigns.id) WHERE budget IS NULL"
    )


def downgrade() -> None:
    """Revert this revision (the backfilled criteria and budgets stay: they describe the same demos)."""
    with op.batch_alter_table("gold_items") as batch:
        batch.drop_constraint(op.f("fk_gold_items_source_annotator_id_annotators"), type_="foreignkey")
        batch.drop_column("source_annotator_id")
