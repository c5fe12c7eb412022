"""Initial schema.

Revision ID: 0001
Revises:
Create Date: 2026-12-14 06:43:54.736870
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0001"
down_revision = None
branch_labels = None
depends_on = None


def upgrade() -> None:
    """Apply this revision."""
    op.create_table(
        "annotators",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("name", sa.String(length=100), nullable=False),
        sa.Column(
            "role",
            sa.Enum("admin", "researcher", "annotator", name="role", native_enum=False, length=16),
            nullable=False,
        ),
        sa.Column("active", sa.Boolean(), nullable=False),
        sa.Column("created_at", sa.DateTime(timezone=True), nullable=False),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_annotators")),
        sa.UniqueConstraint("name", name=op.f("uq_annotators_name")),
    )
    op.create_table(
        "datasets",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("name", sa.String(length=100), nullable=False),
        sa.Column("env_name", sa.String(length=200), nullable=False),
        sa.Column("env_type", sa.Integer(), nullable=False),
        sa.Column("path", sa.Text(), nullable=False),
        sa.Column("num_demos", sa.Integer(), nullable=False),
        sa.Column("summary", sa.JSON(), nullable=False),
        sa.Column("clips_dir", sa.Text(), nullable=True),
        sa.Column("created_at", sa.DateTime(timezone=True), nullable=False),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_datasets")),
        sa.UniqueConstraint("name", name=op.f("uq_datasets_name")),
    )
    op.create_table(
        "campaigns",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("name", sa.String(length=200), nullable=False),
        sa.Column("dataset_id", sa.Integer(), nullable=False),
        sa.Column(
            "mode",
            sa.Enum("progress", "preference", name="mode", native_enum=False, length=16),
            nullable=False,
        ),
        sa.Column("fraction", sa.Float(), nullable=True),
        sa.Column("seed", sa.Integer(), nullable=False),
        sa.Column("k", sa.Integer(), nullable=False),
        sa.Column("blind", sa.Boolean(), nullable=False),
        sa.Column("created_by", sa.Integer(), nullable=False),
        sa.Column("created_at", sa.DateTime(timezone=True), nullable=False),
        sa.ForeignKeyConstraint(
            ["created_by"], ["annotators.id"], name=op.f("fk_campaigns_created_by_annotators")
        ),
        sa.ForeignKeyConstraint(
            ["dataset_id"], ["datasets.id"], name=op.f("fk_campaigns_dataset_id_datasets"), ondelete="CASCADE"
        ),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_campaigns")),
    )
    with op.batch_alter_table("campaigns", schema=None) as batch_op:
        batch_op.create_index(batch_op.f("ix_campaigns_dataset_id"), ["dataset_id"], unique=False)

    op.create_table(
        "demos",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("dataset_id", sa.Integer(), nullable=False),
        sa.Column("name", sa.String(length=100), nullable=False),
        sa.Column("length", sa.Integer(), nullable=False),
        sa.Column("operator", sa.String(length=100), nullable=True),
        sa.ForeignKeyConstraint(
            ["dataset_id"], ["datasets.id"], name=op.f("fk_demos_dataset_id_datasets"), ondelete="CASCADE"
        ),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_demos")),
        sa.UniqueConstraint("dataset_id", "name", name=op.f("uq_demos_dataset_id")),
    )
    with op.batch_alter_table("demos", schema=None) as batch_op:
        batch_op.create_index(batch_op.f("ix_demos_dataset_id"), ["dataset_id"], unique=False)

    op.create_table(
        "idempotency_records",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("annotator_id", sa.Integer(), nullable=False),
        sa.Column("key", sa.String(length=200), nullable=False),
        sa.Column("status_code", sa.Integer(), nullable=False),
        sa.Column("response", sa.JSON(), nullable=False),
        sa.Column("created_at", sa.DateTime(timezone=True), nullable=False),
        sa.ForeignKeyConstraint(
            ["annotator_id"],
            ["annotators.id"],
            name=op.f("fk_idempotency_records_annotator_id_annotators"),
            ondelete="CASCADE",
        ),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_idempotency_records")),
        sa.UniqueConstraint("annotator_id", "key", name=op.f("uq_idempotency_records_annotator_id")),
    )
    op.create_table(
        "tokens",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("annotator_id", sa.Integer(), nullable=False),
        sa.Column("token_hash", sa.String(length=64), nullable=False),
        sa.Column("created_at", sa.DateTime(timezone=True), nullable=False),
        sa.Column("revoked_at", sa.DateTime(timezone=True), nullable=True),
        sa.ForeignKeyConstraint(
            ["annotator_id"],
            ["annotators.id"],
            name=op.f("fk_tokens_annotator_id_annotators"),
            ondelete="CASCADE",
        ),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_tokens")),
        sa.UniqueConstraint("token_hash", name=op.f("uq_tokens_token_hash")),
    )
    with op.batch_alter_table("tokens", schema=None) as batch_op:
        batch_op.create_index(batch_op.f("ix_tokens_annotator_id"), ["annotator_id"], unique=False)

    op.create_table(
        "campaign_demos",
        sa.Column("campaign_id", sa.Integer(), nullable=False),
        sa.Column("demo_id", sa.Integer(), nullable=False),
        sa.ForeignKeyConstraint(
            ["campaign_id"],
            ["campaigns.id"],
            name=op.f("fk_campaign_demos_campaign_id_campaigns"),
            ondelete="CASCADE",
        ),
        sa.ForeignKeyConstraint(
            ["demo_id"], ["demos.id"], name=op.f("fk_campaign_demos_demo_id_demos"), ondelete="CASCADE"
        ),
        sa.PrimaryKeyConstraint("campaign_id", "demo_id", name=op.f("pk_campaign_demos")),
    )
    op.create_table(
        "campaign_members",
        sa.Column("campaign_id", sa.Integer(), nullable=False),
        sa.Column("annotator_id", sa.Integer(), nullable=False),
        sa.ForeignKeyConstraint(
            ["annotator_id"],
            ["annotators.id"],
            name=op.f("fk_campaign_members_annotator_id_annotators"),
            ondelete="CASCADE",
        ),
        sa.ForeignKeyConstraint(
            ["campaign_id"],
            ["campaigns.id"],
            name=op.f("fk_campaign_members_campaign_id_campaigns"),
            ondelete="CASCADE",
        ),
        sa.PrimaryKeyConstraint("campaign_id", "annotator_id", name=op.f("pk_campaign_members")),
    )
    op.create_table(
        "segments",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("demo_id", sa.Integer(), nullable=False),
        sa.Column("index", sa.Integer(), nullable=True),
        sa.Column("start_frame", sa.Integer(), nullable=False),
        sa.Column("end_frame", sa.Integer(), nullable=False),
        sa.Column("clip", sa.Text(), nullable=True),
        sa.Column("poster", sa.Text(), nullable=True),
        sa.ForeignKeyConstraint(
            ["demo_id"], ["demos.id"], name=op.f("fk_segments_demo_id_demos"), ondelete="CASCADE"
        ),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_segments")),
        sa.UniqueConstraint("demo_id", "start_frame", "end_frame", name=op.f("uq_segments_demo_id")),
    )
    with op.batch_alter_table("segments", schema=None) as batch_op:
        batch_op.create_index(batch_op.f("ix_segments_demo_id"), ["demo_id"], unique=False)

    op.create_table(
        "preference_pairs",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("campaign_id", sa.Integer(), nullable=False),
        sa.Column("left_segment_id", sa.Integer(), nullable=False),
        sa.Column("right_segment_id", sa.Integer(), nullable=False),
        sa.ForeignKeyConstraint(
            ["campaign_id"],
            ["campaigns.id"],
            name=op.f("fk_preference_pairs_campaign_id_campaigns"),
            ondelete="CASCADE",
        ),
        sa.ForeignKeyConstraint(
            ["left_segment_id"],
            ["segments.id"],
            name=op.f("fk_preference_pairs_left_segment_id_segments"),
            ondelete="CASCADE",
        ),
        sa.ForeignKeyConstraint(
            ["right_segment_id"],
            ["segments.id"],
            name=op.f("fk_preference_pairs_right_segment_id_segments"),
            ondelete="CASCADE",
        ),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_preference_pairs")),
    )
    with op.batch_alter_table("preference_pairs", schema=None) as batch_op:
        batch_op.create_index(batch_op.f("ix_preference_pairs_campaign_id"), ["campaign_id"], unique=False)

    op.create_table(
        "progress_labels",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("segment_id", sa.Integer(), nullable=False),
        sa.Column("annotator_id", sa.Integer(), nullable=False),
        sa.Column("campaign_id", sa.Integer(), nullable=True),
        sa.Column("value", sa.Float(), nullable=False),
        sa.Column("start_value", sa.Float(), nullable=True),
        sa.Column(
            "source",
            sa.Enum("human", "simulated", "model", "vlm", name="source", native_enum=False, length=16),
            nullable=False,
        ),
        sa.Column("created_at", sa.DateTime(timezone=True), nullable=False),
        sa.Column("updated_at", sa.DateTime(timezone=True), nullable=False),
        sa.Column("deleted_at", sa.DateTime(timezone=True), nullable=True),
        sa.ForeignKeyConstraint(
            ["annotator_id"], ["annotators.id"], name=op.f("fk_progress_labels_annotator_id_annotators")
        ),
        sa.ForeignKeyConstraint(
            ["campaign_id"], ["campaigns.id"], name=op.f("fk_progress_labels_campaign_id_campaigns")
        ),
        sa.ForeignKeyConstraint(
            ["segment_id"],
            ["segments.id"],
            name=op.f("fk_progress_labels_segment_id_segments"),
            ondelete="CASCADE",
        ),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_progress_labels")),
    )
    with op.batch_alter_table("progress_labels", schema=None) as batch_op:
        batch_op.create_index(batch_op.f("ix_progress_labels_annotator_id"), ["annotator_id"], unique=False)
        batch_op.create_index(batch_op.f("ix_progress_labels_campaign_id"), ["campaign_id"], unique=False)
        batch_op.create_index(batch_op.f("ix_progress_labels_segment_id"), ["segment_id"], unique=False)

    op.create_table(
        "preference_labels",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("pair_id", sa.Integer(), nullable=False),
        sa.Column("annotator_id", sa.Integer(), nullable=False),
        sa.Column(
            "choice",
            sa.Enum("left", "right", "equal", "skip", name="choice", native_enum=False, length=16),
            nullable=False,
        ),
        sa.Column(
            "source",
            sa.Enum("human", "simulated", "model", "vlm", name="source", native_enum=False, length=16),
            nullable=False,
        ),
        sa.Column("created_at", sa.DateTime(timezone=True), nullable=False),
        sa.Column("deleted_at", sa.DateTime(timezone=True), nullable=True),
        sa.ForeignKeyConstraint(
            ["annotator_id"], ["annotators.id"], name=op.f("fk_preference_labels_annotator_id_annotators")
        ),
        sa.ForeignKeyConstraint(
            ["pair_id"],
            ["preference_pairs.id"],
            name=op.f("fk_preference_labels_pair_id_preference_pairs"),
            ondelete="CASCADE",
        ),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_preference_labels")),
    )
    with op.batch_alter_table("preference_labels", schema=None) as batch_op:
        batch_op.create_index(batch_op.f("ix_preference_labels_annotator_id"), ["annotator_id"], unique=False)
        batch_op.create_index(batch_op.f("ix_preference_labels_pair_id"), ["pair_id"], unique=False)

    op.create_table(
        "progress_label_edits",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("label_id", sa.Integer(), nullable=False),
        sa.Column("action", sa.String(length=16), nullable=False),
        sa.Column("old_value", sa.Float(), nullable=True),
        sa.Column("new_value", sa.Float(), nullable=True),
        sa.Column("at", sa.DateTime(timezone=True), nullable=False),
        sa.ForeignKeyConstraint(
            ["label_id"],
            ["progress_labels.id"],
            name=op.f("fk_progress_label_edits_label_id_progress_labels"),
            ondelete="CASCADE",
        ),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_progress_label_edits")),
    )
    with op.batch_alter_table("progress_label_edits", schema=None) as batch_op:
        batch_op.create_index(batch_op.f("ix_progress_label_edits_label_id"), ["label_id"], unique=False)


def downgrade() -> None:
    """Revert this revision."""
    with op.batch_alter_table("progress_label_edits", schema=None) as batch_op:
        batch_op.drop_index(batch_op.f("ix_progress_label_edits_label_id"))

    op.drop_table("progress_label_edits")
    with op.batch_alter_table("preference_labels", schema=None) as batch_op:
        batch_op.drop_index(batch_op.f("ix_preference_labels_pair_id"))
        batch_op.drop_index(batch_op.f("ix_preference_labels_annotator_id"))

    op.drop_table("preference_labels")
    with op.batch_alter_table("progress_labels", schema=None) as batch_op:
        batch_op.drop_index(batch_op.f("ix_progress_labels_segment_id"))
        batch_op.drop_index(batch_op.f("ix_progress_labels_campaign_id"))
        batch_op.drop_index(batch_op.f("ix_progress_labels_annotator_id"))

    op.drop_table("progress_labels")
    with op.batch_alter_table("preference_pairs", schema=None) as batch_op:
        batch_op.drop_index(batch_op.f("ix_preference_pairs_campaign_id"))

    op.drop_table("preference_pairs")
    with op.batch_alter_table("segments", schema=None) as batch_op:
        batch_op.drop_index(batch_op.f("ix_segments_demo_id"))

    op.drop_table("segments")
    op.drop_table("campaign_members")
    op.drop_table("campaign_demos")
    with op.batch_alter_table("tokens", schema=None) as batch_op:
        batch_op.drop_index(batch_op.f("ix_tokens_annotator_id"))

    op.drop_table("tokens")
    op.drop_table("idempotency_records")
    with op.batch_alter_table("demos", schema=None) as batch_op:
        batch_op.drop_index(batch_op.f("ix_demos_dataset_id"))

    op.drop_table("demos")
    with op.batch_alter_table("campaigns", schema=None) as batch_op:
        batch_op.drop_index(batch_op.f("ix_campaigns_dataset_id"))

    op.drop_table("campaigns")
    op.drop_table("datasets")
    op.drop_table("annotators")
