"""Progress labels: submit, edit, undo; import and export in the reference JSON format and CSV."""

from __future__ import annotations

import csv
import io
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from sqlalchemy import func, select, update
from sqlalchemy.orm import Session

from backend.db.models import (
    Annotator,
    Campaign,
    CampaignDemo,
    Dataset,
    Demo,
    ProgressLabel,
    ProgressLabelEdit,
    Role,
    Segment,
    Source,
    utcnow,
)
from phirl.demos.hdf5 import demo_sort_key
from phirl.labels.progress import DemoProgress
from phirl.labels.progress import Segment as LabelSegment
from phirl.labels.reference_json import LabelFormatError


class LabelImportError(LabelFormatError):
    """Labels that do not fit the dataset or campaign; ``problems`` lists every one."""


def add_progress_label(
    session: Session,
    segment: Segment,
    annotator: Annotator,
    value: float,
    campaign_id: int | None = None,
    source: Source = Source.human,
    start_value: float | None = None,
    by: Annotator | None = None,
) -> ProgressLabel:
    """Store one label with its "created" history entry (``by``: who stored it for ``annotator``).

    In a campaign, the label records why the segment's demo is in its queue (``choice``).
    """
    choice = None
    if campaign_id is not None:
        placed = session.get(CampaignDemo, (campaign_id, segment.demo_id))
        if placed is not None and placed.criterion is not None:
            choice = {"criterion": placed.criterion, "score": placed.score, "round": placed.round}
    label = ProgressLabel(
        segment_id=segment.id,
        annotator_id=annotator.id,
        campaign_id=campaign_id,
        value=value,
        start_value=start_value,
        source=source,
        choice=choice,
    )
    label.history.append(
        ProgressLabelEdit(
            action="created", old_value=None, new_value=value, by_id=by.id if by is not None else None
        )
    )
    session.add(label)
    session.flush()
    return label


class LabelGoneError(RuntimeError):
    """The label was undone while an edit waited for it."""


def edit_progress_label(session: Session, label: ProgressLabel, value: float) -> None:
    """Change a label's value, keeping the old one in its history, safe against concurrent edits.

    A compare-and-set: the row changes only if it still holds the value (and time) this edit read;
    otherwise it is read again and the edit retried, so every history entry's old value is the
    value the edit replaced (16 concurrent edits used to record the same old value 15 times).
    """
    for _ in range(100):
        old, stamp = label.value, label.updated_at
        now = utcnow()
        done = session.execute(
            update(ProgressLabel)
            .where(
                ProgressLabel.id == label.id,
                ProgressLabel.value == old,
                ProgressLabel.updated_at.is_not_distinct_from(stamp),
                ProgressLabel.deleted_at.is_(None),
            )
            .values(value=value, updated_at=now)
            .execution_options(synchronize_session=False)
        )
        if done.rowcount == 1:  # type: ignore[attr-defined]
            session.add(ProgressLabelEdit(label_id=label.id, action="edited", old_value=old, new_value=value))
            session.flush()
            session.refresh(label)
            return
        session.refresh(label)  # another edit came first: start from what it left
        if label.deleted_at is not None:
            raise LabelGoneError(f"label {label.id} was undone")
    raise RuntimeError(f"label {label.id}: too many concurrent edits")


def exclude_progress_label(label: ProgressLabel, reason: str, by: Annotator) -> None:
    """Leave a label out of training and the JSON export; the reason goes into its history."""
    label.excluded_at = utcnow()
    label.excluded_reason = reason
    label.history.append(
        ProgressLabelEdit(
            action="excluded", old_value=label.value, new_value=label.value, by_id=by.id, note=reason
        )
    )


def include_progress_label(label: ProgressLabel, by: Annotator) -> None:
    """Undo :func:`exclude_progress_label` (the history keeps both)."""
    label.excluded_at = None
    label.excluded_reason = None
    label.history.append(
        ProgressLabelEdit(action="included", old_value=label.value, new_value=label.value, by_id=by.id)
    )


def label_rows(
    session: Session, campaign_id: int, page: Any, annotator_id: int | None = None
) -> list[dict[str, Any]]:
    """A campaign's live labels with demo, segment and annotator, in ``page`` (by label id)."""
    query = select(ProgressLabel).where(
        ProgressLabel.campaign_id == campaign_id, ProgressLabel.deleted_at.is_(None)
    )
    if annotator_id is not None:
        query = query.where(ProgressLabel.annotator_id == annotator_id)
    labels = page.rows(session, query, ProgressLabel.id)
    segment_ids = {x.segment_id for x in labels}
    segments = {s.id: s for s in session.scalars(select(Segment).where(Segment.id.in_(segment_ids)))}
    demo_ids = {s.demo_id for s in segments.values()}
    demos = {d.id: d.name for d in session.scalars(select(Demo).where(Demo.id.in_(demo_ids)))}
    who = {x.annotator_id for x in labels}
    names = dict(session.execute(select(Annotator.id, Annotator.name).where(Annotator.id.in_(who))).all())
    rows = []
    for x in labels:
        seg = segments[x.segment_id]
        rows.append(
            {
                "id": x.id,
                "demo_id": seg.demo_id,
                "demo": demos[seg.demo_id],
                "segment_id": seg.id,
                "segment_index": seg.index,
                "start_frame": seg.start_frame,
                "end_frame": seg.end_frame,
                "annotator_id": x.annotator_id,
                "annotator": names.get(x.annotator_id, ""),
                "value": x.value,
                "source": x.source,
                "created_at": x.created_at,
                "updated_at": x.updated_at,
                "excluded": x.excluded_at is not None,
                "excluded_reason": x.excluded_reason,
                "choice": x.choice,
            }
        )
    return rows


def undo_progress_label(label: ProgressLabel) -> None:
    """Withdraw a label (kept, with history, but no longer counted or exported)."""
    label.history.append(ProgressLabelEdit(action="undone", old_value=label.value, new_value=None))
    label.deleted_at = utcnow()


@dataclass
class ImportResult:
    """What :func:`import_reference` did."""

    #: Labels stored.
    added: int
    #: Labels the file has that were stored already (same annotator, campaign, segment, value).
    already: int


def import_reference(
    session: Session,
    dataset: Dataset,
    labels: Mapping[str, DemoProgress],
    annotator: Annotator,
    source: Source = Source.human,
    by: Annotator | None = None,
    campaign: Campaign | None = None,
) -> ImportResult:
    """Store reference-format labels for ``dataset`` as ``annotator``'s, in ``campaign`` if given.

    ``by``: who imported them, recorded in each label's history when it is not ``annotator``.
    Into a campaign, every segment must be one of the campaign's own (the dataset's ten per demo),
    so that its labels never overlap. Importing the same labels again adds nothing: a label the
    annotator already has, live, on
    the same segment of the same campaign with the same value is counted in ``already``; one
    with another value is a conflict. Segments with the file's own boundaries are added where
    the dataset lacks them. Everything is checked first, and :class:`LabelImportError` lists every
    problem (demos not in the dataset or the campaign, frames past a demo's end, conflicts); the
    caller's transaction makes the import all or nothing.
    """
    demos = {d.name: d for d in session.scalars(select(Demo).where(Demo.dataset_id == dataset.id))}
    problems: list[str] = []
    unknown = sorted(set(labels) - set(demos), key=demo_sort_key)
    if unknown:
        shown = ", ".join(unknown[:5]) + (" ..." if len(unknown) > 5 else "")
        problems.append(f"{len(unknown)} demos are not in dataset {dataset.name!r}: {shown}")
    if campaign is not None:
        chosen = {d.name for d in campaign.demos}
        outside = sorted((set(labels) & set(demos)) - chosen, key=demo_sort_key)
        if outside:
            shown = ", ".join(outside[:5]) + (" ..." if len(outside) > 5 else "")
            problems.append(f"{len(outside)} demos are not in campaign {campaign.id}: {shown}")
    stored = {
        label.segment_id: label
        for label in session.scalars(
            select(ProgressLabel)
            .join(Segment, Segment.id == ProgressLabel.segment_id)
            .join(Demo, Demo.id == Segment.demo_id)
            .where(
                Demo.dataset_id == dataset.id,
                ProgressLabel.annotator_id == annotator.id,
                ProgressLabel.campaign_id == (campaign.id if campaign is not None else None),
                ProgressLabel.deleted_at.is_(None),
            )
        )
    }
    plan: list[tuple[Demo, Segment | None, LabelSegment]] = []
    already = 0
    for name, progress in labels.items():
        if name not in demos:
            continue
        demo = demos[name]
        last = demo.length - 1
        existing = {(s.start_frame, s.end_frame): s for s in demo.segments}
        for i, seg in enumerate(progress.segments):
            if seg.end_step > last:
                problems.append(
                    f"{name}: segment {i} ends at frame {seg.end_step}, past the demo's last frame {last}"
                )
                continue
            segment = existing.get((seg.start_step, seg.end_step))
            if campaign is not None and (segment is None or segment.index is None):
                # a campaign's labels are on its own segments: others would overlap them
                own = ", ".join(
                    f"{s.start_frame}-{s.end_frame}" for s in demo.segments if s.index is not None
                )
                problems.append(
                    f"{name}: segment {i} (frames {seg.start_step}-{seg.end_step}) is not one of the "
                    f"campaign's segments of this demo ({own})"
                )
                continue
            label = stored.get(segment.id) if segment is not None else None
            if label is None:
                plan.append((demo, segment, seg))
            elif label.value == seg.end_progress:
                already += 1
            else:
                problems.append(
                    f"{name}: segment {i} (frames {seg.start_step}-{seg.end_step}) already has "
                    f"{label.value:g} from {annotator.name!r} (label {label.id}); the file says "
                    f"{seg.end_progress:g} (edit that label instead)"
                )
    if problems:
        raise LabelImportError(problems)
    for demo, segment, seg in plan:
        if segment is None:
            segment = Segment(demo_id=demo.id, start_frame=seg.start_step, end_frame=seg.end_step)
            session.add(segment)
            session.flush()
        add_progress_label(
            session,
            segment,
            annotator,
            seg.end_progress,
            campaign_id=campaign.id if campaign is not None else None,
            source=source,
            start_value=seg.start_progress,
            by=by if by is not None and by.id != annotator.id else None,
        )
    return ImportResult(added=len(plan), already=already)


def _live_labels(
    session: Session,
    dataset: Dataset,
    annotator_id: int | None,
    campaign_id: int | None = None,
    with_excluded: bool = True,
) -> list[tuple[Demo, Segment, ProgressLabel]]:
    query = (
        select(Demo, Segment, ProgressLabel)
        .join(Segment, Segment.demo_id == Demo.id)
        .join(ProgressLabel, ProgressLabel.segment_id == Segment.id)
        .where(Demo.dataset_id == dataset.id, ProgressLabel.deleted_at.is_(None))
        .order_by(Demo.id, Segment.start_frame, Segment.end_frame, ProgressLabel.id)
    )
    if annotator_id is not None:
        query = query.where(ProgressLabel.annotator_id == annotator_id)
    if campaign_id == 0:  # imported into no campaign
        query = query.where(ProgressLabel.campaign_id.is_(None))
    elif campaign_id is not None:
        query = query.where(ProgressLabel.campaign_id == campaign_id)
    if not with_excluded:
        query = query.where(ProgressLabel.excluded_at.is_(None))
    return [tuple(row) for row in session.execute(query)]  # type: ignore[misc]


class MixedExportError(ValueError):
    """A reference export would mix annotators, or one annotator's overlapping segmentations."""


def export_reference(
    session: Session, dataset: Dataset, annotator_id: int | None = None, campaign_id: int | None = None
) -> dict[str, DemoProgress]:
    """One annotator's live labels per demo in the reference format (of one campaign, if given).

    Labels a researcher excluded are left out (the CSV export keeps them, with the reason).

    The reference format is one person's labels on one segmentation of each demo, so
    :class:`MixedExportError` says what to choose when the selection holds several annotators'
    labels, or one annotator's on overlapping segments (two campaigns, or a campaign and an
    import, over the same demo). A segment's ``start_progress`` is the value given for it
    (imports) or else the previous segment's end value (0 before the first).
    """
    rows = _live_labels(session, dataset, annotator_id, campaign_id, with_excluded=False)
    annotators = sorted({label.annotator_id for _d, _s, label in rows})
    if len(annotators) > 1:
        raise MixedExportError(
            f"labels of {len(annotators)} annotators (ids {', '.join(map(str, annotators[:10]))}): "
            "the reference format holds one person's; choose one with annotator_id (CSV has them all)"
        )
    last_end: dict[int, tuple[int, int | None]] = {}
    for demo, segment, label in rows:
        seen = last_end.get(demo.id)
        if seen is not None and segment.start_frame < seen[0]:
            campaigns = sorted({str(seen[1]), str(label.campaign_id)})
            raise MixedExportError(
                f"{demo.name}: labels on overlapping segments (campaigns {', '.join(campaigns)}; "
                "None: imported into no campaign): choose one with campaign_id (0: no campaign)"
            )
        last_end[demo.id] = (max(segment.end_frame, seen[0] if seen else 0), label.campaign_id)
    out: dict[str, DemoProgress] = {}
    for demo, segment, label in rows:
        progress = out.setdefault(demo.name, DemoProgress(demo=demo.name, segments=[]))
        previous = progress.segments[-1].end_progress if progress.segments else 0.0
        start = label.start_value if label.start_value is not None else previous
        progress.segments.append(LabelSegment(segment.start_frame, segment.end_frame, start, label.value))
    return dict(sorted(out.items(), key=lambda kv: demo_sort_key(kv[0])))


CSV_FIELDS = (
    "demo",
    "start_step",
    "end_step",
    "start_progress",
    "end_progress",
    "annotator",
    "source",
    "label_id",
    "campaign_id",
    "excluded_reason",
    "chosen_by",
    "choice_score",
    "choice_round",
)


def _choice_cells(choice: dict[str, Any] | None) -> list[object]:
    """Why the label's demo was queued, as three CSV cells (empty for labels outside campaigns)."""
    if not choice:
        return ["", "", ""]
    score, round_ = choice.get("score"), choice.get("round")
    return [choice.get("criterion") or "", "" if score is None else score, "" if round_ is None else round_]


def export_csv(
    session: Session, dataset: Dataset, annotator_id: int | None = None, campaign_id: int | None = None
) -> str:
    """Every live label (of one annotator, one campaign, if given) as one CSV row."""
    names = {a.id: a.name for a in session.scalars(select(Annotator))}
    buf = io.StringIO()
    writer = csv.writer(buf)
    writer.writerow(CSV_FIELDS)
    for demo, segment, label in _live_labels(session, dataset, annotator_id, campaign_id):
        writer.writerow(
            [
                demo.name,
                segment.start_frame,
                segment.end_frame,
                "" if label.start_value is None else label.start_value,
                label.value,
                names.get(label.annotator_id, ""),
                label.source.value,
                label.id,
                "" if label.campaign_id is None else label.campaign_id,
                label.excluded_reason or "",
                *_choice_cells(label.choice),
            ]
        )
    return buf.getvalue()


def count_training_labels(
    session: Session,
    campaign_id: int,
    sources: Sequence[Source],
    annotators: Sequence[int] | None = None,
    exclude: Sequence[int] | None = None,
) -> int:
    """How many live labels :func:`training_labels` would take (a count, nothing read)."""
    query = select(func.count(ProgressLabel.id)).where(
        ProgressLabel.campaign_id == campaign_id,
        ProgressLabel.deleted_at.is_(None),
        ProgressLabel.excluded_at.is_(None),
        ProgressLabel.source.in_(list(sources)),
    )
    if annotators is not None:
        query = query.where(ProgressLabel.annotator_id.in_(list(annotators)))
    if exclude:
        query = query.where(ProgressLabel.annotator_id.not_in(list(exclude)))
    return int(session.scalar(query) or 0)


def training_labels(
    session: Session,
    campaign_id: int,
    sources: Sequence[Source],
    annotators: Sequence[int] | None = None,
    exclude: Sequence[int] | None = None,
) -> tuple[dict[str, DemoProgress], list[int]]:
    """A campaign's live progress labels as one reference-format label set, and the label ids.

    Only labels from ``sources`` (and ``annotators``, when given; none of ``exclude``'s). Where
    several annotators labelled a segment, its value is their mean; a segment's start is the
    previous segment's end (0 first).
    """
    query = (
        select(Demo.name, Segment.start_frame, Segment.end_frame, ProgressLabel.id, ProgressLabel.value)
        .join(Segment, Segment.demo_id == Demo.id)
        .join(ProgressLabel, ProgressLabel.segment_id == Segment.id)
        .where(
            ProgressLabel.campaign_id == campaign_id,
            ProgressLabel.deleted_at.is_(None),
            ProgressLabel.excluded_at.is_(None),  # a researcher left it out
            ProgressLabel.source.in_(list(sources)),
        )
        .order_by(Demo.id, Segment.start_frame, Segment.end_frame, ProgressLabel.id)
    )
    if annotators is not None:
        query = query.where(ProgressLabel.annotator_id.in_(list(annotators)))
    if exclude:
        query = query.where(ProgressLabel.annotator_id.not_in(list(exclude)))
    values: dict[str, dict[tuple[int, int], list[float]]] = {}
    ids: list[int] = []
    for demo, start, end, label_id, value in session.execute(query):
        values.setdefault(demo, {}).setdefault((start, end), []).append(float(value))
        ids.append(int(label_id))
    out: dict[str, DemoProgress] = {}
    for demo, segments in values.items():
        progress = DemoProgress(demo=demo, segments=[])
        previous = 0.0
        for (start, end), vals in sorted(segments.items()):
            mean = sum(vals) / len(vals)
            progress.segments.append(LabelSegment(start, end, previous, mean))
            previous = mean
        out[demo] = progress
    return dict(sorted(out.items(), key=lambda kv: demo_sort_key(kv[0]))), sorted(ids)


#: The account simulated labels are stored under (``add_simulated_labels``).
SIMULATED_ACCOUNT = "simulated"


def add_simulated_labels(session: Session, campaign: Campaign, by: Annotator, task: str = "fastlift") -> int:
    """Label every segment of a progress campaign's demos with a simulated annotator.

    Values are the task's privileged progress at each segment's end frame, rounded to whole
    numbers (``phirl.labels.simulated``), stored with source ``simulated`` under the account
    :data:`SIMULATED_ACCOUNT` (made if missing; it has no token). Segments that already have a
    live simulated label in the campaign are left as they are, so a second call adds nothing.
    Returns the number of labels added.
    """
    import numpy as np

    from phirl.demos.hdf5 import read_dataset
    from phirl.labels.oracle import dataset_oracle
    from phirl.labels.simulated import SimulatedAnnotator

    account = session.scalar(select(Annotator).where(Annotator.name == SIMULATED_ACCOUNT))
    if account is None:
        account = Annotator(name=SIMULATED_ACCOUNT, role=Role.annotator)
        session.add(account)
        session.flush()
    done = set(
        session.scalars(
            select(ProgressLabel.segment_id).where(
                ProgressLabel.campaign_id == campaign.id,
                ProgressLabel.source == Source.simulated,
                ProgressLabel.deleted_at.is_(None),
            )
        )
    )
    wanted = {demo.name: demo for demo in campaign.demos}
    judge = SimulatedAnnotator(name=SIMULATED_ACCOUNT)
    rng = np.random.default_rng(0)  # unused: the annotator adds no noise
    row_of_dataset = session.get(Dataset, campaign.dataset_id)
    assert row_of_dataset is not None  # a campaign's dataset is deleted with it
    dataset = read_dataset(row_of_dataset.path, load_obs=False)
    added = 0
    with dataset_oracle(dataset, task) as oracle:
        for demo in dataset.demos:
            row = wanted.get(demo.name)
            if row is None:
                continue
            progress = oracle(demo)
            for segment in row.segments:
                if segment.id in done:
                    continue
                value = float(judge.judge(np.array([progress(demo.states[segment.end_frame])]), rng)[0])
                add_progress_label(session, segment, account, value, campaign.id, Source.simulated, by=by)
                added += 1
    return added
