"""Simulated annotators: progress labels from a privileged oracle, with human-like distortions."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from phirl.demos.hdf5 import Demo
from phirl.labels.progress import DemoProgress, Segment, equal_segments


@dataclass(frozen=True)
class SimulatedAnnotator:
    """Turns true progress into what a person would type: ``scale * p + offset + noise``, rounded.

    The result is clipped to 0-100. ``rounding=5`` gives multiples of 5, as people tend to type.
    """

    name: str = "sim-0"
    scale: float = 1.0
    offset: float = 0.0
    noise: float = 0.0
    rounding: float = 1.0

    def judge(self, true_progress: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Distort an array of true progress values."""
        p = self.scale * np.asarray(true_progress, dtype=np.float64) + self.offset
        if self.noise > 0:
            p = p + rng.normal(0.0, self.noise, size=p.shape)
        if self.rounding > 0:
            p = np.round(p / self.rounding) * self.rounding
        return np.clip(p, 0.0, 100.0)

    def annotate(
        self,
        demo: Demo,
        oracle: Callable[[np.ndarray], float],
        rng: np.random.Generator,
        num_segments: int = 10,
    ) -> DemoProgress:
        """Label a demo at the ends of ``num_segments`` equal segments of its frames ``0..N-1``."""
        frames = equal_segments(len(demo), num_segments)
        values = self.judge(np.array([oracle(demo.states[f]) for f in frames]), rng)
        segments = [
            Segment(int(frames[i]), int(frames[i + 1]), float(values[i]), float(values[i + 1]))
            for i in range(len(frames) - 1)
        ]
        return DemoProgress(
            demo=demo.name, segments=segments, meta={"annotator": self.name, "source": "simulated"}
        )
