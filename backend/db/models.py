"""The service's tables (SQLAlchemy 2 typed models). Alembic migrations live in ``migrations/``."""

from __future__ import annotations

import enum
from datetime import datetime, timezone
from typing import Any

from sqlalchemy import (
    JSON,
    Boolean,
    DateTime,
    Enum,
    Float,
    ForeignKey,
    Index,
    Integer,
    MetaData,
    String,
    Text,
    UniqueConstraint,
    text,
)
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column, relationship

# Stable constraint names, so migrations can refer to them on every backend.
NAMING = {
    "ix": "ix_%(column_0_label)s",
    "uq": "uq_%(table_name)s_%(column_0_name)s",
    "ck": "ck_%(table_name)s_%(constraint_name)s",
    "fk": "fk_%(table_name)s_%(column_0_name)s_%(referred_table_name)s",
    "pk": "pk_%(table_name)s",
}


def utcnow() -> datetime:
    """Timezone-aware now, in UTC."""
    return datetime.now(timezone.utc)


class Base(DeclarativeBase):
    """Declarative base with the naming convention."""

    metadata = MetaData(naming_convention=NAMING)


class Role(str, enum.Enum):
    """What an annotator account may do: admins manage accounts, researchers campaigns."""

    admin = "admin"
    researcher = "researcher"
    annotator = "annotator"


class Mode(str, enum.Enum):
    """What a campaign collects."""

    progress = "progress"
    preference = "preference"


class JobKind(str, enum.Enum):
    """What a job does."""

    train = "train"
    render = "render"
    evaluate = "evaluate"
    tune = "tune"
    import_ = "import"


class JobStatus(str, enum.Enum):
    """Where a job is; the last three are final."""

    queued = "queued"
    running = "running"
    succeeded = "succeeded"
    failed = "failed"
    cancelled = "cancelled"


class Source(str, enum.Enum):
    """Where a label came from."""

    human = "human"
    simulated = "simulated"
    model = "model"
    vlm = "vlm"


class Choice(str, enum.Enum):
    """A preference answer."""

    left = "left"
    right = "right"
    equal = "equal"
    skip = "skip"


def _enum(cls: type[enum.Enum]) -> Enum:
    # Stored as strings (the members' values), the same on SQLite and Postgres.
    return Enum(
        cls,
        native_enum=False,
        length=16,
        validate_strings=True,
        values_callable=lambda members: [m.value for m in members],
    )


class DatasetStatus(str, enum.Enum):
    """``importing`` while a background import writes its rows (nothing may use it yet)."""

    importing = "importing"
    ready = "ready"


class Dataset(Base):
    """A registered demonstration file (robomimic layout) under the data dir."""

    __tablename__ = "datasets"
    id: Mapped[int] = mapped_column(primary_key=True)
    name: Mapped[str] = mapped_column(String(100), unique=True)
    env_name: Mapped[str] = mapped_column(String(200))
    env_type: Mapped[int] = mapped_column(Integer)
    path: Mapped[str] = mapped_column(Text)
    num_demos: Mapped[int] = mapped_column(Integer)
    summary: Mapped[dict[str, Any]] = mapped_column(JSON, default=dict)
    clips_dir: Mapped[str | None] = mapped_column(Text, nullable=True)
    status: Mapped[DatasetStatus] = mapped_column(_enum(DatasetStatus), default=DatasetStatus.ready)
    #: The background ``import`` job that writes its rows (None for a file registered in a request).
    import_job_id: Mapped[int | None] = mapped_column(Integer, nullable=True)
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)
    demos: Mapped[list[Demo]] = relationship(back_populates="dataset", cascade="all, delete-orphan")


class Demo(Base):
    """One demonstration of a dataset; ``length`` is its number of transitions (frames - 1)."""

    __tablename__ = "demos"
    __table_args__ = (UniqueConstraint("dataset_id", "name"),)
    id: Mapped[int] = mapped_column(primary_key=True)
    dataset_id: Mapped[int] = mapped_column(ForeignKey("datasets.id", ondelete="CASCADE"), index=True)
    name: Mapped[str] = mapped_column(String(100))
    length: Mapped[int] = mapped_column(Integer)
    operator: Mapped[str | None] = mapped_column(String(100), nullable=True)
    dataset: Mapped[Dataset] = relationship(back_populates="demos")
    segments: Mapped[list[Segment]] = relationship(
        back_populates="demo", cascade="all, delete-orphan", order_by="Segment.start_frame"
    )


class Segment(Base):
    """Frames ``start_frame..end_frame`` of a demo.

    A demo's default segments split it equally; imported labels may add others (their own
    boundaries).
    """

    __tablename__ = "segments"
    __table_args__ = (UniqueConstraint("demo_id", "start_frame", "end_frame"),)
    id: Mapped[int] = mapped_column(primary_key=True)
    demo_id: Mapped[int] = mapped_column(ForeignKey("demos.id", ondelete="CASCADE"), index=True)
    #: Position among the demo's default equal segments; None for segments added by imports.
    index: Mapped[int | None] = mapped_column(Integer, nullable=True)
    start_frame: Mapped[int] = mapped_column(Integer)
    end_frame: Mapped[int] = mapped_column(Integer)
    #: Rendered files, relative to the dataset's clips dir (None until rendered).
    clip: Mapped[str | None] = mapped_column(Text, nullable=True)
    poster: Mapped[str | None] = mapped_column(Text, nullable=True)
    demo: Mapped[Demo] = relationship(back_populates="segments")


class Annotator(Base):
    """A person (or a program) that labels, with a role."""

    __tablename__ = "annotators"
    id: Mapped[int] = mapped_column(primary_key=True)
    name: Mapped[str] = mapped_column(String(100), unique=True)
    role: Mapped[Role] = mapped_column(_enum(Role))
    active: Mapped[bool] = mapped_column(Boolean, default=True)
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)


class Token(Base):
    """A bearer token, stored as its SHA-256 only."""

    __tablename__ = "tokens"
    id: Mapped[int] = mapped_column(primary_key=True)
    annotator_id: Mapped[int] = mapped_column(ForeignKey("annotators.id", ondelete="CASCADE"), index=True)
    token_hash: Mapped[str] = mapped_column(String(64), unique=True)
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)
    revoked_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True), nullable=True)
    #: After this the token no longer signs in (None: it never expires).
    expires_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True), nullable=True, default=None)
    annotator: Mapped[Annotator] = relationship()

    @classmethod
    def usable(cls, now: Any) -> Any:
        """The SQL condition of a token that signs in at ``now`` (a value or a bind parameter)."""
        return cls.revoked_at.is_(None) & (cls.expires_at.is_(None) | (cls.expires_at > now))


class Campaign(Base):
    """A labelling job: which demos of a dataset, what to collect, how many labels per item."""

    __tablename__ = "campaigns"
    id: Mapped[int] = mapped_column(primary_key=True)
    name: Mapped[str] = mapped_column(String(200))
    dataset_id: Mapped[int] = mapped_column(ForeignKey("datasets.id", ondelete="CASCADE"), index=True)
    mode: Mapped[Mode] = mapped_column(_enum(Mode))
    #: Seeded random share of the dataset's demos (None when ``demo_names`` was given).
    fraction: Mapped[float | None] = mapped_column(Float, nullable=True)
    seed: Mapped[int] = mapped_column(Integer, default=0)
    #: Labels wanted per item (segment or pair).
    k: Mapped[int] = mapped_column(Integer, default=1)
    #: Blind: annotators never see others' labels.
    blind: Mapped[bool] = mapped_column(Boolean, default=True)
    #: The annotator's screen takes a label once the clip has played this long (ms); None: only
    #: once it has been seen to its last frame.
    min_dwell_ms: Mapped[int | None] = mapped_column(Integer, nullable=True)
    #: Where the annotator's slider starts on each segment: "previous" (the annotator's value for
    #: the demo's previous segment; progress only grows along a demo), "zero", or "empty".
    slider_start: Mapped[str] = mapped_column(String(16), default="previous", server_default="previous")
    #: What the researcher tells annotators (what "complete" means for this task); plain text.
    instructions: Mapped[str | None] = mapped_column(Text, nullable=True)
    #: Segments whose end frames illustrate progress 0 and 100 in the instructions.
    example_0_segment_id: Mapped[int | None] = mapped_column(
        ForeignKey("segments.id", ondelete="SET NULL"), nullable=True
    )
    example_100_segment_id: Mapped[int | None] = mapped_column(
        ForeignKey("segments.id", ondelete="SET NULL"), nullable=True
    )
    #: Which demos are labelled: "random" (a seeded share, or ``demo_names``, chosen at once) or
    #: "active" (a seeded random start, then rounds of the demos a progress-model ensemble
    #: disagrees on most, added by the workers' ranker as labels arrive: ``worker.ranker``).
    selection: Mapped[str] = mapped_column(String(16), default="random", server_default="random")
    #: Active campaigns: how many demos will be labelled in all (``fraction`` of the dataset's).
    budget: Mapped[int | None] = mapped_column(Integer, nullable=True)
    #: Share of an annotator's queue given to gold items (segments with a reference progress a
    #: researcher set, :class:`GoldItem`), mixed in unmarked; 0: none.
    gold_rate: Mapped[float] = mapped_column(Float, default=0.0, server_default="0")
    created_by: Mapped[int] = mapped_column(ForeignKey("annotators.id"))
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)
    demos: Mapped[list[Demo]] = relationship(secondary="campaign_demos", order_by="Demo.id")
    members: Mapped[list[Annotator]] = relationship(secondary="campaign_members", order_by="Annotator.id")


class CampaignDemo(Base):
    """A demo chosen for a campaign, where it stands in the queue, and why it was chosen."""

    __tablename__ = "campaign_demos"
    campaign_id: Mapped[int] = mapped_column(ForeignKey("campaigns.id", ondelete="CASCADE"), primary_key=True)
    demo_id: Mapped[int] = mapped_column(ForeignKey("demos.id", ondelete="CASCADE"), primary_key=True)
    #: Queue order (lowest first; then demo id). None: demo order (campaigns made before it).
    position: Mapped[int | None] = mapped_column(Integer, nullable=True)
    #: Why: "random" (seeded share or start), "named" (the researcher's list), "disagreement".
    criterion: Mapped[str | None] = mapped_column(String(32), nullable=True)
    #: The criterion's value when it was chosen (disagreement: mean ensemble sd of progress, 0..1).
    score: Mapped[float | None] = mapped_column(Float, nullable=True)
    #: 0 when the campaign was made, then the active round that added it.
    round: Mapped[int | None] = mapped_column(Integer, nullable=True)


class GoldItem(Base):
    """A segment of a campaign with a reference progress: each annotator's label of it is scored."""

    __tablename__ = "gold_items"
    __table_args__ = (UniqueConstraint("campaign_id", "segment_id"),)
    id: Mapped[int] = mapped_column(primary_key=True)
    campaign_id: Mapped[int] = mapped_column(ForeignKey("campaigns.id", ondelete="CASCADE"), index=True)
    segment_id: Mapped[int] = mapped_column(ForeignKey("segments.id", ondelete="CASCADE"))
    #: The reference progress at the segment's end (0..100).
    value: Mapped[float] = mapped_column(Float)
    created_by: Mapped[int | None] = mapped_column(
        ForeignKey("annotators.id", ondelete="SET NULL"), nullable=True
    )
    #: The account whose label the reference was taken from (``from_annotator``), if any: their
    #: own labels of gold items are not scored.
    source_annotator_id: Mapped[int | None] = mapped_column(
        ForeignKey("annotators.id", ondelete="SET NULL"), nullable=True
    )
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)


class CampaignMember(Base):
    """An annotator who may label in a campaign."""

    __tablename__ = "campaign_members"
    campaign_id: Mapped[int] = mapped_column(ForeignKey("campaigns.id", ondelete="CASCADE"), primary_key=True)
    annotator_id: Mapped[int] = mapped_column(
        ForeignKey("annotators.id", ondelete="CASCADE"), primary_key=True
    )


class ProgressLabel(Base):
    """Progress judged at a segment's end (``value``) and, for imports, at its start."""

    __tablename__ = "progress_labels"
    id: Mapped[int] = mapped_column(primary_key=True)
    segment_id: Mapped[int] = mapped_column(ForeignKey("segments.id", ondelete="CASCADE"), index=True)
    annotator_id: Mapped[int] = mapped_column(ForeignKey("annotators.id"), index=True)
    campaign_id: Mapped[int | None] = mapped_column(ForeignKey("campaigns.id"), nullable=True, index=True)
    value: Mapped[float] = mapped_column(Float)
    #: Progress at the segment's start as the source gave it (reference files carry both ends).
    start_value: Mapped[float | None] = mapped_column(Float, nullable=True)
    source: Mapped[Source] = mapped_column(_enum(Source), default=Source.human)
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)
    updated_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)
    #: Set by undo; undone labels are kept (with their history) but count for nothing.
    deleted_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True), nullable=True)
    #: Set when a researcher excludes the label (training jobs and the JSON export leave it out);
    #: the reason is kept here and in the history entry.
    excluded_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True), nullable=True)
    excluded_reason: Mapped[str | None] = mapped_column(Text, nullable=True)
    #: Why its demo was in the annotator's queue when the label was given (the campaign demo's
    #: criterion, score and round then): ``{"criterion": ..., "score": ..., "round": ...}``.
    choice: Mapped[dict[str, Any] | None] = mapped_column(JSON(none_as_null=True), nullable=True)
    segment: Mapped[Segment] = relationship()
    history: Mapped[list[ProgressLabelEdit]] = relationship(
        back_populates="label", cascade="all, delete-orphan", order_by="ProgressLabelEdit.id"
    )


class ProgressLabelEdit(Base):
    """One change to a progress label: created, edited, undone, excluded, included."""

    __tablename__ = "progress_label_edits"
    id: Mapped[int] = mapped_column(primary_key=True)
    label_id: Mapped[int] = mapped_column(ForeignKey("progress_labels.id", ondelete="CASCADE"), index=True)
    action: Mapped[str] = mapped_column(String(16))
    #: Why (an exclusion's reason).
    note: Mapped[str | None] = mapped_column(Text, nullable=True, default=None)
    old_value: Mapped[float | None] = mapped_column(Float, nullable=True)
    new_value: Mapped[float | None] = mapped_column(Float, nullable=True)
    at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)
    #: Who made the change when it was not the label's annotator (an import: the researcher).
    by_id: Mapped[int | None] = mapped_column(
        ForeignKey("annotators.id", ondelete="SET NULL"), nullable=True, default=None
    )
    label: Mapped[ProgressLabel] = relationship(back_populates="history")


class PreferencePair(Base):
    """Two segments shown side by side in a preference campaign."""

    __tablename__ = "preference_pairs"
    id: Mapped[int] = mapped_column(primary_key=True)
    campaign_id: Mapped[int] = mapped_column(ForeignKey("campaigns.id", ondelete="CASCADE"), index=True)
    left_segment_id: Mapped[int] = mapped_column(ForeignKey("segments.id", ondelete="CASCADE"))
    right_segment_id: Mapped[int] = mapped_column(ForeignKey("segments.id", ondelete="CASCADE"))


class PreferenceLabel(Base):
    """One annotator's answer for a pair."""

    __tablename__ = "preference_labels"
    # One live answer per (pair, annotator), enforced by the database: concurrent identical submits
    # stored several (16 -> 6). An undone answer (deleted_at set) makes room for a new one.
    __table_args__ = (
        Index(
            "uq_preference_labels_live",
            "pair_id",
            "annotator_id",
            unique=True,
            sqlite_where=text("deleted_at IS NULL"),
            postgresql_where=text("deleted_at IS NULL"),
        ),
    )
    id: Mapped[int] = mapped_column(primary_key=True)
    pair_id: Mapped[int] = mapped_column(ForeignKey("preference_pairs.id", ondelete="CASCADE"), index=True)
    annotator_id: Mapped[int] = mapped_column(ForeignKey("annotators.id"), index=True)
    choice: Mapped[Choice] = mapped_column(_enum(Choice))
    source: Mapped[Source] = mapped_column(_enum(Source), default=Source.human)
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)
    deleted_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True), nullable=True)
    #: A researcher's exclusion from training and the JSON export (who, when, why); None: used.
    excluded_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True), nullable=True)
    excluded_reason: Mapped[str | None] = mapped_column(Text, nullable=True)
    excluded_by_id: Mapped[int | None] = mapped_column(
        ForeignKey("annotators.id", ondelete="SET NULL"), nullable=True
    )

    @property
    def excluded(self) -> bool:
        """Whether a researcher left this answer out of training."""
        return self.excluded_at is not None


class IdempotencyRecord(Base):
    """The first response to a request sent with an ``Idempotency-Key``, replayed on retries."""

    __tablename__ = "idempotency_records"
    __table_args__ = (UniqueConstraint("annotator_id", "key"),)
    id: Mapped[int] = mapped_column(primary_key=True)
    annotator_id: Mapped[int] = mapped_column(ForeignKey("annotators.id", ondelete="CASCADE"))
    key: Mapped[str] = mapped_column(String(200))
    status_code: Mapped[int] = mapped_column(Integer)
    response: Mapped[dict[str, Any]] = mapped_column(JSON)
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)


class Experiment(Base):
    """A grid of training jobs submitted together (``POST /api/experiments``), reported as one."""

    __tablename__ = "experiments"
    id: Mapped[int] = mapped_column(primary_key=True)
    name: Mapped[str] = mapped_column(String(200))
    #: The validated request (``backend.api.schemas.ExperimentCreate``), exactly as submitted.
    spec: Mapped[dict[str, Any]] = mapped_column(JSON)
    created_by: Mapped[int | None] = mapped_column(ForeignKey("annotators.id"), nullable=True)
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)
    jobs: Mapped[list[Job]] = relationship(back_populates="experiment", order_by="Job.id")


class Job(Base):
    """A unit of work for the workers: training, rendering or evaluation (see ``worker/``).

    Its state lives here, not in Celery's result backend: the API reads it, the worker writes it.
    """

    __tablename__ = "jobs"
    id: Mapped[int] = mapped_column(primary_key=True)
    kind: Mapped[JobKind] = mapped_column(_enum(JobKind))
    status: Mapped[JobStatus] = mapped_column(_enum(JobStatus), default=JobStatus.queued, index=True)
    #: The validated request (``backend.api.schemas`` job specs), exactly as submitted.
    spec: Mapped[dict[str, Any]] = mapped_column(JSON)
    created_by: Mapped[int | None] = mapped_column(ForeignKey("annotators.id"), nullable=True)
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)
    started_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True), nullable=True)
    finished_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True), nullable=True)
    #: 0..1 and the estimated seconds left, updated by the worker as it goes.
    progress: Mapped[float] = mapped_column(Float, default=0.0)
    eta_s: Mapped[float | None] = mapped_column(Float, nullable=True)
    error: Mapped[str | None] = mapped_column(Text, nullable=True)
    cancel_requested: Mapped[bool] = mapped_column(Boolean, default=False)
    worker: Mapped[str | None] = mapped_column(String(200), nullable=True)
    heartbeat_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True), nullable=True)
    attempts: Mapped[int] = mapped_column(Integer, default=0)
    #: Where the run writes (metrics.jsonl, checkpoints, artefacts), under the data dir.
    out_dir: Mapped[str | None] = mapped_column(Text, nullable=True)
    #: What a training job trained on: label ids and their hash; the code version; the summary.
    label_ids: Mapped[list[int] | None] = mapped_column(JSON, nullable=True)
    label_hash: Mapped[str | None] = mapped_column(String(64), nullable=True)
    code_version: Mapped[str | None] = mapped_column(String(100), nullable=True)
    result: Mapped[dict[str, Any] | None] = mapped_column(JSON, nullable=True)
    #: The experiment the job is a run of, and its cell of the grid (``<dataset>/<variant>/seed<k>``).
    experiment_id: Mapped[int | None] = mapped_column(
        ForeignKey("experiments.id", ondelete="CASCADE"), nullable=True, index=True
    )
    experiment_run: Mapped[str | None] = mapped_column(String(300), nullable=True)
    experiment: Mapped[Experiment | None] = relationship(back_populates="jobs")
