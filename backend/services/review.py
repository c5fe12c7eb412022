"""Labels to review first (issue 20): the largest gaps between a person's value and a progress model.

The model is :func:`phirl.labels.active.held_out_progress`: a ridge regression from the dataset's
stored low-dimensional observations to progress, fitted on the campaign's labels of every *other*
demo, so each label is compared with what the rest of the labels say. Researchers see the gaps
(the dashboard's Labels view sorts by them); annotators never do: the queue and the labels an
annotator reads carry none of it.
"""

from __future__ import annotations

import os
import threading
from collections import OrderedDict

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from backend.db.models import Campaign, Dataset, Demo, ProgressLabel, Segment, Source
from backend.services.active import FrameCache
from backend.services.labels import training_labels
from phirl.labels.active import held_out_progress

#: Each dataset file's feature frames, read once per API process while the file stays the same.
FRAMES = FrameCache()
_GAPS: OrderedDict[tuple[object, ...], dict[int, tuple[float, float]]] = OrderedDict()
_KEEP = 16
_LOCK = threading.Lock()  # the routes run in a thread pool


def model_gaps(session: Session, campaign: Campaign) -> dict[int, tuple[float, float]]:
    """Per live label of the campaign: ``(model's progress, value - model)``.

    Labels of demos with no other labelled demo to learn from are left out. Cached until the
    campaign's labels change.
    """
    excluded = ProgressLabel.excluded_at.is_not(None)
    stamp = session.execute(
        select(
            func.count(ProgressLabel.id),
            func.max(ProgressLabel.id),
            func.max(ProgressLabel.updated_at),
            # exclusions do not touch updated_at: which labels are out is part of the key
            func.count(ProgressLabel.id).filter(excluded),
            func.coalesce(func.sum(ProgressLabel.id).filter(excluded), 0),
        ).where(ProgressLabel.campaign_id == campaign.id, ProgressLabel.deleted_at.is_(None))
    ).one()
    dataset = session.get(Dataset, campaign.dataset_id)
    if dataset is None or not stamp[0]:
        return {}
    st = os.stat(dataset.path)
    key = (campaign.id, dataset.path, st.st_mtime_ns, st.st_size, *stamp)
    with _LOCK:
        hit = _GAPS.get(key)
        if hit is not None:
            _GAPS.move_to_end(key)
            return hit
    frames = FRAMES.frames(dataset.path)
    labels, _ids = training_labels(session, campaign.id, list(Source))
    predicted = held_out_progress(
        {n: frames[n] for n in frames}, {n: labels[n] for n in labels if n in frames}
    )
    at_end = {
        (name, int(seg.end_step)): float(value)
        for name, values in predicted.items()
        for seg, value in zip(labels[name].segments, values, strict=True)
    }
    rows = session.execute(
        select(ProgressLabel.id, ProgressLabel.value, Demo.name, Segment.end_frame)
        .join(Segment, Segment.id == ProgressLabel.segment_id)
        .join(Demo, Demo.id == Segment.demo_id)
        .where(ProgressLabel.campaign_id == campaign.id, ProgressLabel.deleted_at.is_(None))
    )
    gaps = {}
    for label_id, value, demo, end in rows:
        model = at_end.get((demo, int(end)))
        if model is not None:
            gaps[int(label_id)] = (model, float(value) - model)
    with _LOCK:
        _GAPS[key] = gaps
        while len(_GAPS) > _KEEP:
            _GAPS.popitem(last=False)
    return gaps
