"""Preferences between two segments (for the Pref and AIRL+Pref baselines), and a simulated judge.

A pair shows two segments, possibly of different demos; the judge says which made more progress
(``left``, ``right``), that they are about ``equal``, or ``skip``. File format (JSON)::

    {"pairs": [{"left":  {"demo": "demo_3", "start_step": 0,  "end_step": 9},
                "right": {"demo": "demo_7", "start_step": 18, "end_step": 27},
                "label": "left", "annotator": "sim-pref", "source": "simulated"}, ...]}
"""

from __future__ import annotations

import itertools
import json
import os
from collections.abc import Callable, Iterable, Mapping
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from phirl.common.files import atomic_write_text
from phirl.demos.hdf5 import Demo
from phirl.labels.progress import equal_segments

LABELS = ("left", "right", "equal", "skip")


@dataclass(frozen=True)
class SegmentRef:
    """A segment of a demo: frames ``start_step..end_step``."""

    demo: str
    start_step: int
    end_step: int


@dataclass(frozen=True)
class PreferenceLabel:
    """One judged pair."""

    left: SegmentRef
    right: SegmentRef
    label: str
    annotator: str = ""
    source: str = "human"


class PreferenceFormatError(ValueError):
    """A preference file is malformed; the message says where."""


def sample_pairs(
    demos: Iterable[Demo], num_pairs: int, rng: np.random.Generator, num_segments: int = 10
) -> list[tuple[SegmentRef, SegmentRef]]:
    """``num_pairs`` random pairs of distinct segments (equal segments of each demo)."""
    segments = []
    for demo in demos:
        bounds = equal_segments(len(demo), num_segments)
        segments += [SegmentRef(demo.name, int(a), int(b)) for a, b in itertools.pairwise(bounds)]
    if len(segments) < 2:
        raise ValueError("need at least two segments to form a pair")
    pairs = []
    for _ in range(num_pairs):
        i, j = rng.choice(len(segments), size=2, replace=False)
        pairs.append((segments[int(i)], segments[int(j)]))
    return pairs


@dataclass(frozen=True)
class SimulatedPreferenceAnnotator:
    """Prefers the segment whose oracle progress grew more.

    ``|delta_left - delta_right| <= tie_margin`` (progress points) is a tie (``equal``); otherwise
    the answer is flipped with probability ``error_rate``.
    """

    name: str = "sim-pref"
    error_rate: float = 0.0
    tie_margin: float = 1.0

    def judge(
        self,
        pair: tuple[SegmentRef, SegmentRef],
        progress: Callable[[SegmentRef, int], float],
        rng: np.random.Generator,
    ) -> PreferenceLabel:
        """Judge one pair; ``progress(segment, frame)`` is the oracle at a frame of its demo."""
        left, right = pair
        d_left = progress(left, left.end_step) - progress(left, left.start_step)
        d_right = progress(right, right.end_step) - progress(right, right.start_step)
        if abs(d_left - d_right) <= self.tie_margin:
            label = "equal"
        else:
            label = "left" if d_left > d_right else "right"
            if rng.random() < self.error_rate:
                label = "right" if label == "left" else "left"
        return PreferenceLabel(left, right, label, annotator=self.name, source="simulated")


def write_preferences(path: str | os.PathLike[str], labels: Iterable[PreferenceLabel]) -> int:
    """Write a preference file (atomically); returns the number of pairs."""
    rows = [asdict(lab) for lab in labels]
    atomic_write_text(path, json.dumps({"pairs": rows}, indent=1))
    return len(rows)


def _ref(row: Any, where: str) -> SegmentRef:
    if not isinstance(row, Mapping):
        raise PreferenceFormatError(f"{where}: expected an object with demo, start_step, end_step")
    try:
        ref = SegmentRef(str(row["demo"]), int(row["start_step"]), int(row["end_step"]))
    except (KeyError, TypeError, ValueError) as exc:
        raise PreferenceFormatError(f"{where}: {exc!r}") from exc
    if ref.end_step <= ref.start_step or ref.start_step < 0:
        raise PreferenceFormatError(f"{where}: needs 0 <= start_step < end_step")
    return ref


def read_preferences(path: str | os.PathLike[str]) -> list[PreferenceLabel]:
    """Read a preference file; raises :class:`PreferenceFormatError` naming the bad pair."""
    try:
        data = json.loads(Path(path).read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise PreferenceFormatError(f"{path}: {exc}") from exc
    if not isinstance(data, Mapping) or not isinstance(data.get("pairs"), list):
        raise PreferenceFormatError(f"{path}: expected {{'pairs': [...]}}")
    out = []
    for i, row in enumerate(data["pairs"]):
        where = f"{path}: pair {i}"
        if not isinstance(row, Mapping):
            raise PreferenceFormatError(f"{where}: not an object")
        label = row.get("label")
        if label not in LABELS:
            raise PreferenceFormatError(f"{where}: label {label!r} is not one of {LABELS}")
        out.append(
            PreferenceLabel(
                _ref(row.get("left"), where + " left"),
                _ref(row.get("right"), where + " right"),
                str(label),
                annotator=str(row.get("annotator", "")),
                source=str(row.get("source", "human")),
            )
        )
    return out
