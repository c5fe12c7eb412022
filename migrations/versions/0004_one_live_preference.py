"""One live preference answer per (pair, annotator), enforced by a partial unique index.

Concurrent identical submits used to store several answers. Duplicates already stored are
resolved first: the earliest live answer stays, later ones are marked undone (``deleted_at``),
so nothing is deleted and exports count each (pair, annotator) once.

Revision ID: 0004
Revises: 0003
Create Date: 2026-12-18 07:30:00
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0004"
down_revision = "0003"
branch_labels = None
depends_on = None

_LIVE = sa.text("deleted_at IS NULL")


def upgrade() -> None:
    """Apply this revision."""
    op.execute(
        """
        UPDATE preference_labels SET deleted_at = created_at
        WHERE deleted_at IS NULL AND id NOT IN (
            SELECT MIN(id) FROM preference_labels WHERE deleted_at IS NULL
            GROUP BY pair_id, annotator_id
        )
        """
    )
    op.create_index(
        "uq_preference_labels_live",
        "preference_labels",
        ["pair_id", "annotator_id"],
        unique=True,
        sqlite_where=_LIVE,
        postgresql_where=_LIVE,
    )


def downgrade() -> None:
    """Revert this revision (the duplicates it resolved stay undone)."""
    op.drop_index("uq_preference_labels_live", table_name="preference_labels")
