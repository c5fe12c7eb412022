"""A learned annotator: a small regressor from observation to progress, fit on human labels.

Online PHIRL (Algorithm 1, step 7) labels the policy's own trajectories as training goes on; people
cannot watch every rollout, so a model trained on the labels people gave stands in for them.
:class:`ProgressModel` is that model (an MLP on normalised observations); :class:`ProgressModelAnnotator`
labels a trajectory the way a person labels a demo: progress at the end of each of its equal
segments.

Training data: every frame of every labelled demo, its progress interpolated linearly between the
labelled boundary frames (labels say how far the task is at segment ends; frames in between get the
straight line, about ten times the data of the boundaries alone).
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import torch
from torch import nn

from phirl.demos.hdf5 import Demo
from phirl.labels.progress import DemoProgress, Segment, equal_segments

#: ``source`` of the labels this annotator writes (the service's ``Source.model``).
SOURCE = "model"


def interpolated_progress(labels: DemoProgress, num_frames: int) -> tuple[np.ndarray, np.ndarray]:
    """Frames from the first to the last labelled boundary and their linearly interpolated progress."""
    frames, values = labels.boundaries()
    if len(frames) == 0:
        return np.zeros(0, dtype=np.int64), np.zeros(0)
    if frames.max() >= num_frames:
        raise ValueError(f"{labels.demo}: labels reach frame {int(frames.max())} of {num_frames}")
    steps = np.arange(int(frames[0]), int(frames[-1]) + 1)
    return steps, np.interp(steps, frames, values)


class ProgressModel:
    """``observation -> progress (0-100)``: an MLP regressor with input normalisation."""

    def __init__(self, obs_dim: int, hidden: tuple[int, ...] = (64, 64), seed: int = 0) -> None:
        gen = torch.Generator().manual_seed(seed)
        layers: list[nn.Module] = []
        width = obs_dim
        for h in hidden:
            layers += [nn.Linear(width, h), nn.Tanh()]
            width = h
        layers.append(nn.Linear(width, 1))
        self.net = nn.Sequential(*layers)
        with torch.no_grad():
            for p in self.net.parameters():
                p.copy_(torch.randn(p.shape, generator=gen) * (1.0 / max(1, p.shape[-1])) ** 0.5)
        self.mean = torch.zeros(obs_dim)
        self.std = torch.ones(obs_dim)
        self.seed = seed

    def fit(
        self,
        frames: Mapping[str, np.ndarray],
        labels: Mapping[str, DemoProgress],
        epochs: int = 150,
        lr: float = 3e-3,
        batch_size: int = 256,
    ) -> float:
        """Fit on the labelled demos' frames (``frames[name]``: ``(N + 1, obs_dim)``); returns the MSE.

        Raises ``ValueError`` when no label names a demo in ``frames``.
        """
        xs, ys = [], []
        for name, progress in labels.items():
            if name not in frames:
                continue
            steps, values = interpolated_progress(progress, len(frames[name]))
            xs.append(frames[name][steps])
            ys.append(values)
        if not xs:
            raise ValueError("no labelled demo to fit the progress model on")
        x = torch.as_tensor(np.concatenate(xs), dtype=torch.float32)
        y = torch.as_tensor(np.concatenate(ys) / 100.0, dtype=torch.float32)
        self.mean = x.mean(0)
        self.std = x.std(0).clamp_min(1e-6)
        xn = (x - self.mean) / self.std
        opt = torch.optim.Adam(self.net.parameters(), lr=lr)
        gen = torch.Generator().manual_seed(self.seed)
        loss = torch.zeros(())
        for _ in range(epochs):
            order = torch.randperm(len(xn), generator=gen)
            for start in range(0, len(xn), batch_size):
                idx = order[start : start + batch_size]
                loss = ((self.net(xn[idx]).squeeze(-1) - y[idx]) ** 2).mean()
                opt.zero_grad()
                loss.backward()
                opt.step()
        with torch.no_grad():
            return float(((self.net(xn).squeeze(-1) - y) ** 2).mean()) * 100.0**2

    def predict(self, obs: np.ndarray) -> np.ndarray:
        """Progress (0-100) for observations ``(n, obs_dim)``."""
        with torch.no_grad():
            x = (torch.as_tensor(np.asarray(obs), dtype=torch.float32) - self.mean) / self.std
            return np.clip(self.net(x).squeeze(-1).numpy() * 100.0, 0.0, 100.0).astype(np.float64)


class ProgressModelAnnotator:
    """Labels trajectories with a :class:`ProgressModel` at the ends of equal segments."""

    name = "progress_model"
    source = SOURCE

    def __init__(self, model: ProgressModel, num_segments: int = 10) -> None:
        self.model = model
        self.num_segments = num_segments

    def annotate(self, demo: Demo, frames: np.ndarray) -> DemoProgress:
        """Labels for a trajectory from its observations at frames ``0..N`` (``demo.flat_obs``).

        Boundaries are the service's segments of an ``N``-step demo (``equal_segments(N)``), so the
        labels can be stored against them.
        """
        name = demo.name
        bounds = equal_segments(len(frames) - 1, self.num_segments)
        values = self.model.predict(frames[bounds])
        segments = [
            Segment(int(bounds[i]), int(bounds[i + 1]), float(values[i]), float(values[i + 1]))
            for i in range(len(bounds) - 1)
        ]
        return DemoProgress(
            demo=name, segments=segments, meta={"annotator": self.name, "source": self.source}
        )
