"""Simulated annotators: progress labels from a privileged oracle, with human-like distortions."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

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


@dataclass(frozen=True)
class SimulatedPanel:
    """Several simulated annotators who differ as people do, each labelling a share of the demos.

    Annotator ``k`` of ``size`` gets its own scale, offset, noise and rounding, drawn once from
    ``seed`` (scale uniform in ``scale_range``, offset normal with sd ``offset_sd``, noise uniform in
    ``noise_range``, rounding one of ``roundings``); demo ``i`` is labelled by annotator
    ``i mod size``, so every annotator labels about as many demos as the others. People scale
    progress differently; this is what PHIRL's magnitude term (relative, within one demo) is for.
    """

    size: int = 4
    scale_range: tuple[float, float] = (0.9, 1.15)
    offset_sd: float = 4.0
    noise_range: tuple[float, float] = (2.0, 6.0)
    roundings: tuple[float, ...] = (1.0, 5.0, 10.0)
    seed: int = 0

    def annotators(self) -> list[SimulatedAnnotator]:
        """The panel's members, the same for the same settings."""
        if self.size < 1:
            raise ValueError("a panel needs at least one annotator")
        rng = np.random.default_rng(self.seed)
        out = []
        for k in range(self.size):
            out.append(
                SimulatedAnnotator(
                    name=f"sim-{k}",
                    scale=float(rng.uniform(*self.scale_range)),
                    offset=float(rng.normal(0.0, self.offset_sd)),
                    noise=float(rng.uniform(*self.noise_range)),
                    rounding=float(self.roundings[int(rng.integers(len(self.roundings)))]),
                )
            )
        return out

    def annotate_all(
        self,
        demos: Sequence[Demo],
        oracle: Callable[[Demo], Callable[[np.ndarray], float]],
        rng: np.random.Generator,
        num_segments: int = 10,
    ) -> list[DemoProgress]:
        """Label every demo, demo ``i`` by member ``i mod size``.

        Each label's ``meta`` names its annotator and their settings (in memory: the reference JSON
        format has no place for them, so a study writes :meth:`annotators` beside the labels).
        """
        members = self.annotators()
        out = []
        for i, demo in enumerate(demos):
            ann = members[i % len(members)]
            lab = ann.annotate(demo, oracle(demo), rng, num_segments)
            meta = {
                **lab.meta,
                "scale": f"{ann.scale:.4g}",
                "offset": f"{ann.offset:.4g}",
                "noise": f"{ann.noise:.4g}",
                "rounding": f"{ann.rounding:g}",
            }
            out.append(replace(lab, meta=meta))
        return out
