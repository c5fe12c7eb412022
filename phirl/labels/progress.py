"""Progress labels: what an annotator judged at segment boundaries of one demo."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


class AnnotatorError(RuntimeError):
    """An annotator plugin could not label a trajectory (online PHIRL skips it for that round)."""


@dataclass(frozen=True)
class Segment:
    """One annotated segment: frames ``start_step..end_step`` and the progress judged at both ends."""

    start_step: int
    end_step: int
    start_progress: float
    end_progress: float


@dataclass
class DemoProgress:
    """The progress labels of one demo, segments in time order."""

    demo: str
    segments: list[Segment]
    #: Free-form provenance (annotator, source human|simulated|model|vlm, ...).
    meta: dict[str, str] = field(default_factory=dict)

    def boundaries(self) -> tuple[np.ndarray, np.ndarray]:
        """Labelled frames and their progress: the first segment's start, then every segment's end.

        Each boundary's progress is the value judged *at the end* of the segment that ends there; a
        later segment's ``start_progress`` that disagrees (a hand edit) is not used, since the end
        value is the one the annotator set while watching up to that frame.
        """
        if not self.segments:
            return np.zeros(0, dtype=np.int64), np.zeros(0)
        frames = [self.segments[0].start_step] + [s.end_step for s in self.segments]
        values = [self.segments[0].start_progress] + [s.end_progress for s in self.segments]
        return np.asarray(frames, dtype=np.int64), np.asarray(values, dtype=np.float64)

    @property
    def final_progress(self) -> float:
        """Progress at the last labelled frame (0 if there are no segments)."""
        return float(self.segments[-1].end_progress) if self.segments else 0.0


def equal_segments(num_frames: int, num_segments: int = 10) -> np.ndarray:
    """Boundary frame indices that split frames ``0..num_frames-1`` into equal segments.

    Returns ``num_segments + 1`` non-decreasing indices starting at 0 and ending at the last frame;
    a demo shorter than ``num_segments + 1`` frames gets fewer, one frame each.
    """
    if num_frames < 2:
        raise ValueError("a demo needs at least 2 frames to be segmented")
    k = min(num_segments, num_frames - 1)
    return np.unique(np.round(np.linspace(0, num_frames - 1, k + 1)).astype(np.int64))
