"""Agreement within a progress campaign.

Krippendorff's alpha (interval), per-annotator offset and scale, and coverage.
"""

from __future__ import annotations

from dataclasses import dataclass

import krippendorff
import numpy as np
from sqlalchemy import func, select
from sqlalchemy.orm import Session

from backend.db.models import Annotator, Campaign, CampaignDemo, Demo, ProgressLabel, Segment
from backend.services.campaigns import segments_to_choose
from phirl.demos.hdf5 import demo_sort_key


@dataclass
class AnnotatorFit:
    """How one annotator's values relate to the consensus: ``value ~ scale * consensus + offset``."""

    annotator_id: int
    name: str
    labels: int
    offset: float | None
    scale: float | None


def interval_alpha(matrix: np.ndarray) -> float | None:
    """Krippendorff's alpha, interval metric, annotators x units with NaN for missing.

    None when it is undefined (fewer than two pairable values, or no variation at all).
    """
    pairable = np.sum(np.sum(~np.isnan(matrix), axis=0) >= 2)
    if pairable < 1:
        return None
    values = matrix[~np.isnan(matrix)]
    if np.allclose(values, values[0]):
        return None
    return float(krippendorff.alpha(reliability_data=matrix, level_of_measurement="interval"))


def campaign_agreement(session: Session, campaign: Campaign) -> dict:
    """Alpha over the campaign's live labels, each annotator's fit to the others' mean, coverage."""
    rows = session.execute(
        select(ProgressLabel.annotator_id, ProgressLabel.segment_id, ProgressLabel.value).where(
            ProgressLabel.campaign_id == campaign.id, ProgressLabel.deleted_at.is_(None)
        )
    ).all()
    annotators = sorted({r[0] for r in rows})
    segments = sorted({r[1] for r in rows})
    a_index = {a: i for i, a in enumerate(annotators)}
    s_index = {s: j for j, s in enumerate(segments)}
    matrix = np.full((len(annotators), len(segments)), np.nan)
    for a, s, v in rows:
        matrix[a_index[a], s_index[s]] = v
    names = dict(
        session.execute(select(Annotator.id, Annotator.name).where(Annotator.id.in_(annotators))).all()
    )
    fits = []
    for a, i in a_index.items():
        mine = matrix[i]
        others = np.delete(matrix, i, axis=0)
        with np.errstate(all="ignore"):
            consensus = np.nanmean(others, axis=0) if len(others) else np.full_like(mine, np.nan)
        ok = ~np.isnan(mine) & ~np.isnan(consensus)
        offset = scale = None
        if ok.sum() >= 2 and np.ptp(consensus[ok]) > 0:
            scale_, offset_ = np.polyfit(consensus[ok], mine[ok], 1)
            scale, offset = float(scale_), float(offset_)
        fits.append(AnnotatorFit(a, names.get(a, ""), int((~np.isnan(mine)).sum()), offset, scale))
    wanted_segments = (
        session.scalar(
            select(func.count())
            .select_from(Segment)
            .join(CampaignDemo, CampaignDemo.demo_id == Segment.demo_id)
            .where(CampaignDemo.campaign_id == campaign.id, Segment.index.is_not(None))
        )
        or 0
    )
    if campaign.selection == "active":
        # demos an active campaign has yet to choose are wanted too (about as many segments each)
        wanted_segments += segments_to_choose(session, campaign)
    wanted = int(wanted_segments) * campaign.k
    where = session.execute(
        select(Segment.id, Segment.index, Demo.name)
        .join(Demo, Demo.id == Segment.demo_id)
        .where(Segment.id.in_(segments))
    ).all()
    cells = []
    for seg_id, index, demo in where:
        values = matrix[:, s_index[seg_id]]
        values = values[~np.isnan(values)]
        cells.append(
            {
                "demo": demo,
                "index": index,
                "segment_id": seg_id,
                "n": len(values),
                "mean": float(values.mean()),
                "spread": float(values.std()),  # 0 with one label
            }
        )
    cells.sort(key=lambda c: (demo_sort_key(c["demo"]), c["index"] if c["index"] is not None else -1))
    labelled = int(sum(min(campaign.k, int(np.sum(~np.isnan(matrix[:, j])))) for j in range(len(segments))))
    return {
        "campaign_id": campaign.id,
        "alpha": interval_alpha(matrix) if len(annotators) >= 2 else None,
        "annotators": [fit.__dict__ for fit in fits],
        #: Per labelled segment: the demo, the segment index, how many labels, their mean and std
        #: (the dashboard's heatmap of disagreement).
        "cells": cells,
        "coverage": {
            "labelled": labelled,
            "wanted": wanted,
            "fraction": labelled / wanted if wanted else 0.0,
        },
    }
