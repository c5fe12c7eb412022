"""Progress labels: submit (idempotent), read, edit, undo; import and export."""

from __future__ import annotations

from typing import Annotated, Literal

from fastapi import APIRouter, HTTPException, Query, Request, status
from fastapi.responses import JSONResponse, PlainTextResponse
from sqlalchemy import select

from backend.api.deps import (
    Bearer,
    CurrentAnnotator,
    PageDep,
    PathId,
    Researcher,
    SessionDep,
    SettingsDep,
    server_path,
)
from backend.api.idempotency import IdempotencyKey, scoped_key
from backend.api.routes.campaigns import get_campaign, labelling_campaign
from backend.api.routes.datasets import ready_dataset
from backend.api.schemas import (
    INT_MAX,
    ImportOut,
    LabelEditOut,
    LabelExclusion,
    LabelImport,
    LabelRow,
    ProgressCreate,
    ProgressEdit,
    ProgressOut,
)
from backend.db.models import (
    Annotator,
    Campaign,
    Dataset,
    Mode,
    ProgressLabel,
    Role,
    Token,
)
from backend.services.label_writer import ProgressSubmission, ProgressWriter
from backend.services.labels import (
    LabelGoneError,
    LabelImportError,
    MixedExportError,
    edit_progress_label,
    exclude_progress_label,
    export_csv,
    export_reference,
    import_reference,
    include_progress_label,
    label_rows,
    undo_progress_label,
)
from backend.services.review import model_gaps
from phirl.labels.reference_json import LabelFormatError, parse_labels, read_labels, to_payload

router = APIRouter(tags=["labels"])


def label_out(label: ProgressLabel, reviewer: bool = True) -> ProgressOut:
    """A label's response body, with its history.

    ``reviewer=False`` (an annotator reading a label): without a researcher's reasons for an
    exclusion, which can tell what others answered in a blind campaign.
    """
    history = [LabelEditOut.model_validate(h) for h in label.history]
    if not reviewer:
        history = [h.model_copy(update={"note": None}) for h in history]
    return ProgressOut(
        id=label.id,
        segment_id=label.segment_id,
        annotator_id=label.annotator_id,
        campaign_id=label.campaign_id,
        value=label.value,
        start_value=label.start_value,
        source=label.source,
        created_at=label.created_at,
        updated_at=label.updated_at,
        deleted=label.deleted_at is not None,
        excluded=label.excluded_at is not None,
        excluded_reason=label.excluded_reason if reviewer else None,
        choice=label.choice,
        history=history,
    )


@router.post(
    "/labels/progress",
    response_model=ProgressOut,
    status_code=status.HTTP_201_CREATED,
    responses={
        401: {"description": "missing, invalid or revoked token"},
        403: {"description": "not a member of the campaign, or the segment is outside it"},
        404: {"description": "unknown campaign or segment"},
        409: {"description": "a preference campaign, or a segment one has labelled already"},
        503: {"description": "the database refused the batch; retry with the same key"},
    },
)
async def submit_progress(
    body: ProgressCreate,
    request: Request,
    creds: Bearer,
    idempotency_key: IdempotencyKey = None,
) -> JSONResponse:
    """Store a progress label. A retry with the same ``Idempotency-Key`` returns the first result.

    Runs on the event loop and hands the label to the batching writer
    (``backend.services.label_writer``); it answers once the label is committed.
    """
    if creds is None:
        raise HTTPException(
            status.HTTP_401_UNAUTHORIZED, "missing bearer token", headers={"WWW-Authenticate": "Bearer"}
        )
    writer: ProgressWriter = request.app.state.progress_writer
    outcome = await writer.submit(
        ProgressSubmission(
            token=creds.credentials,
            segment_id=body.segment_id,
            campaign_id=body.campaign_id,
            value=body.value,
            idempotency_key=scoped_key("progress", idempotency_key),
        )
    )
    return JSONResponse(outcome.body, status_code=outcome.status_code, headers=outcome.headers or None)


@router.get("/labels/progress", response_model=list[ProgressOut])
def my_progress_labels(
    campaign_id: Annotated[int, Query(ge=1, le=INT_MAX)],
    session: SessionDep,
    who: CurrentAnnotator,
    page: PageDep,
) -> list[ProgressOut]:
    """The caller's live labels in a campaign, newest first (what the app's undo walks back), paged."""
    labelling_campaign(session, campaign_id, who, Mode.progress)
    query = select(ProgressLabel).where(
        ProgressLabel.campaign_id == campaign_id,
        ProgressLabel.annotator_id == who.id,
        ProgressLabel.deleted_at.is_(None),
    )
    reviewer = who.role != Role.annotator
    return [
        label_out(label, reviewer) for label in page.rows(session, query, ProgressLabel.id, newest_first=True)
    ]


@router.get("/campaigns/{campaign_id}/labels", response_model=list[ProgressOut])
def campaign_progress_labels(
    campaign_id: PathId, session: SessionDep, who: Researcher, page: PageDep
) -> list[ProgressOut]:
    """Every live progress label of a campaign (researchers; the dashboard's demo view), paged."""
    get_campaign(session, campaign_id, who)
    query = select(ProgressLabel).where(
        ProgressLabel.campaign_id == campaign_id, ProgressLabel.deleted_at.is_(None)
    )
    return [label_out(label) for label in page.rows(session, query, ProgressLabel.id)]


@router.get("/campaigns/{campaign_id}/label-table", response_model=list[LabelRow])
def campaign_label_table(
    campaign_id: PathId,
    session: SessionDep,
    who: Researcher,
    page: PageDep,
    annotator_id: Annotated[int | None, Query(ge=1, le=INT_MAX, description="Only this annotator's.")] = None,
) -> list[LabelRow]:
    """A campaign's live labels with their demo, segment and annotator (the dashboard's table), paged."""
    get_campaign(session, campaign_id, who)
    return [LabelRow(**row) for row in label_rows(session, campaign_id, page, annotator_id)]


@router.get("/campaigns/{campaign_id}/model-gaps")
def campaign_model_gaps(campaign_id: PathId, session: SessionDep, who: Researcher) -> dict[str, object]:
    """Each live label's gap to a progress model fitted on the campaign's other demos' labels.

    ``labels``: label id -> ``{"model": progress 0..100, "gap": value - model}``; the largest gaps
    are the labels to review first. Researchers only: annotators never see a model's opinion.
    """
    campaign = get_campaign(session, campaign_id, who)
    try:
        gaps = model_gaps(session, campaign)
    except (OSError, ValueError) as exc:  # the dataset's file is gone, or stores no features
        raise HTTPException(
            status.HTTP_409_CONFLICT, f"campaign {campaign_id}: no progress model: {exc}"
        ) from exc
    return {
        "campaign_id": campaign.id,
        "labels": {str(i): {"model": m, "gap": g} for i, (m, g) in gaps.items()},
    }


@router.post("/labels/progress/{label_id}/exclude", response_model=ProgressOut)
def exclude_progress(
    label_id: PathId, body: LabelExclusion, session: SessionDep, who: Researcher
) -> ProgressOut:
    """Leave a label out of training (and of the JSON export), with a reason kept in its history."""
    label = _label(session, label_id)
    if label.excluded_at is not None:
        raise HTTPException(status.HTTP_409_CONFLICT, f"label {label_id} is excluded already")
    exclude_progress_label(label, body.reason, who)
    session.flush()
    return label_out(label)


@router.post("/labels/progress/{label_id}/include", response_model=ProgressOut)
def include_progress(label_id: PathId, session: SessionDep, who: Researcher) -> ProgressOut:
    """Take an excluded label back into training (its history keeps both changes)."""
    label = _label(session, label_id)
    if label.excluded_at is None:
        raise HTTPException(status.HTTP_409_CONFLICT, f"label {label_id} is not excluded")
    include_progress_label(label, who)
    session.flush()
    return label_out(label)


def _label(session: SessionDep, label_id: int) -> ProgressLabel:
    label = session.get(ProgressLabel, label_id)
    if label is None:
        raise HTTPException(status.HTTP_404_NOT_FOUND, f"label {label_id} not found")
    if label.deleted_at is not None:
        raise HTTPException(status.HTTP_409_CONFLICT, f"label {label_id} was undone")
    return label


def _own_label(session: SessionDep, label_id: int, who: Annotator, write: bool) -> ProgressLabel:
    label = session.get(ProgressLabel, label_id)
    if label is None:
        raise HTTPException(status.HTTP_404_NOT_FOUND, f"label {label_id} not found")
    if label.annotator_id != who.id and (write or who.role == Role.annotator):
        raise HTTPException(status.HTTP_403_FORBIDDEN, f"label {label_id} is not yours")
    return label


@router.get("/labels/progress/{label_id}", response_model=ProgressOut)
def read_progress(label_id: PathId, session: SessionDep, who: CurrentAnnotator) -> ProgressOut:
    """One label with its history (one's own; researchers any)."""
    return label_out(_own_label(session, label_id, who, write=False), who.role != Role.annotator)


@router.patch("/labels/progress/{label_id}", response_model=ProgressOut)
def edit_progress(
    label_id: PathId, body: ProgressEdit, session: SessionDep, who: CurrentAnnotator
) -> ProgressOut:
    """Change one's own label; the old value stays in its history."""
    label = _own_label(session, label_id, who, write=True)
    if label.deleted_at is not None:
        raise HTTPException(status.HTTP_409_CONFLICT, f"label {label_id} was undone")
    try:
        edit_progress_label(session, label, body.value)
    except LabelGoneError as exc:
        raise HTTPException(status.HTTP_409_CONFLICT, str(exc)) from exc
    return label_out(label, who.role != Role.annotator)


@router.delete("/labels/progress/{label_id}", response_model=ProgressOut)
def undo_progress(label_id: PathId, session: SessionDep, who: CurrentAnnotator) -> ProgressOut:
    """Undo one's own label (kept with its history, no longer counted)."""
    label = _own_label(session, label_id, who, write=True)
    if label.deleted_at is None:
        undo_progress_label(label)
        session.flush()
    return label_out(label, who.role != Role.annotator)


def _dataset(session: SessionDep, dataset_id: int) -> Dataset:
    return ready_dataset(session, dataset_id)  # 404, or 409 while a background import writes it


@router.post(
    "/datasets/{dataset_id}/labels/import", response_model=ImportOut, status_code=status.HTTP_201_CREATED
)
def import_labels(
    dataset_id: PathId, body: LabelImport, session: SessionDep, settings: SettingsDep, who: Researcher
) -> ImportOut:
    """Import reference-format progress labels (one transaction: all or nothing)."""
    dataset = _dataset(session, dataset_id)
    try:
        if body.path is not None:
            labels, _report = read_labels(server_path(settings, body.path))
        else:
            labels = parse_labels(body.labels or {})
    except LabelFormatError as exc:
        raise HTTPException(422, exc.every()) from exc
    except OSError as exc:
        raise HTTPException(422, str(exc)) from exc
    if not labels:
        raise HTTPException(422, "no labels to import")
    owner = who
    if body.annotator_name and body.annotator_name != who.name:
        owner = session.scalar(select(Annotator).where(Annotator.name == body.annotator_name))
        if owner is None:  # a new import account: it holds labels, it cannot sign in
            owner = Annotator(name=body.annotator_name, role=Role.annotator)
            session.add(owner)
            session.flush()
        elif session.scalar(select(Token.id).where(Token.annotator_id == owner.id).limit(1)) is not None:
            # A person's account (it has had a token): nobody else may put labels in their name.
            raise HTTPException(
                status.HTTP_403_FORBIDDEN,
                f"{body.annotator_name!r} is a person's account: import as yourself or name a new "
                "import account",
            )
    campaign = None
    if body.campaign_id is not None:
        campaign = session.get(Campaign, body.campaign_id)
        if campaign is None:
            raise HTTPException(status.HTTP_404_NOT_FOUND, f"campaign {body.campaign_id} not found")
        if campaign.dataset_id != dataset.id or campaign.mode != Mode.progress:
            raise HTTPException(
                422, f"campaign {campaign.id} is not a progress campaign of dataset {dataset.id}"
            )
    try:
        done = import_reference(
            session, dataset, labels, owner, source=body.source, by=who, campaign=campaign
        )
    except LabelImportError as exc:
        raise HTTPException(422, exc.every()) from exc
    return ImportOut(
        demos=len(labels),
        labels=done.added,
        already=done.already,
        annotator_id=owner.id,
        campaign_id=body.campaign_id,
    )


@router.get(
    "/datasets/{dataset_id}/labels/export",
    response_model=None,
    responses={
        200: {
            "description": "reference JSON (`{demo: [segments]}`), or CSV with `format=csv`",
            "content": {
                "application/json": {"schema": {"type": "object"}},
                "text/csv": {"schema": {"type": "string"}},
            },
        }
    },
)
def export_labels(
    dataset_id: PathId,
    session: SessionDep,
    _who: Researcher,
    format: Literal["json", "csv"] = "json",
    annotator_id: Annotated[
        int | None, Query(ge=1, le=INT_MAX, description="Only this annotator's labels.")
    ] = None,
    campaign_id: Annotated[
        int | None,
        Query(ge=0, le=INT_MAX, description="Only this campaign's labels (0: those in no campaign)."),
    ] = None,
) -> JSONResponse | PlainTextResponse:
    """Live progress labels: reference JSON (``{demo: [segments]}``, one annotator's) or CSV (all).

    JSON is one person's labels on one segmentation per demo: 422 naming what to choose
    (``annotator_id``, ``campaign_id``) when the selection mixes annotators or overlapping segments.
    """
    dataset = _dataset(session, dataset_id)
    if format == "csv":
        return PlainTextResponse(
            export_csv(session, dataset, annotator_id, campaign_id), media_type="text/csv"
        )
    try:
        exported = export_reference(session, dataset, annotator_id, campaign_id)
    except MixedExportError as exc:
        raise HTTPException(422, str(exc)) from exc
    return JSONResponse({name: to_payload(p) for name, p in exported.items()})
