"""Which demos to annotate: a seeded random share, or the ones progress models disagree on most.

Issue 20's active selection, in the core library (no service): given the demos' observations and
the labels that *would* be given (a simulation study has them all; the service will have them as
they arrive), :func:`choose_active` picks ``k`` demos in rounds. It starts from a seeded random
set (the same first demos :func:`choose_random` would take), then each round fits a small ensemble
of progress models on the labelled demos so far and adds the unlabelled demos whose predicted
progress the ensemble disagrees on most (query by committee, Seung et al. 1992; for regression,
the spread of bootstrap fits, Burbidge et al. 2007).

The ensemble is deliberately simple: ridge regressions from the flat observation to progress (0..1
at the labelled boundary frames), each fitted on a bootstrap sample of the labelled *demos*
(resampling demos, not frames, so a member differs in which trajectories it saw). A demo's score is
the ensemble's standard deviation of predicted progress, averaged over its frames. Whether this
criterion is worth its labels is what issue 20's benchmark measures; random stays the default.

Every choice records its criterion, score and round (:class:`Choice`), so a study can be audited.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass

import numpy as np

from phirl.common import streams
from phirl.labels.progress import DemoProgress

#: ``TrainConfig.annotated_selection`` values.
SELECTIONS = ("random", "active")


@dataclass(frozen=True)
class Choice:
    """One demo chosen for annotation, and why."""

    demo: str
    #: "random" (the seeded start, or random selection) or "disagreement".
    criterion: str
    #: The criterion's value when it was chosen (disagreement: mean ensemble sd of progress, 0..1).
    score: float | None
    #: 0 for the seeded start, then the active round that added it.
    round: int

    def to_dict(self) -> dict[str, object]:
        """JSON-ready fields."""
        return asdict(self)


@dataclass(frozen=True)
class ActiveSettings:
    """How :func:`choose_active` works; the defaults are the ones issue 20's benchmark starts from."""

    #: Ensemble members (bootstrap fits).
    members: int = 5
    #: Ridge penalty on the standardised features.
    ridge: float = 1.0
    #: Share of ``k`` chosen at random first (at least 2 demos, so that bootstraps differ).
    start_share: float = 0.25
    #: Share of ``k`` added per round (at least 1).
    batch_share: float = 0.125


def choose_random(candidates: Sequence[str], k: int, seed: int) -> list[Choice]:
    """``k`` of ``candidates`` in one seeded order (the order of ``phirl.train.choose_annotated``)."""
    order = streams.stream(seed, streams.ANNOTATED).permutation(len(candidates))
    return [Choice(candidates[i], "random", None, 0) for i in order[:k]]


def ensemble_disagreement(
    frames: Mapping[str, np.ndarray],
    labelled: Mapping[str, DemoProgress],
    candidates: Sequence[str],
    rng: np.random.Generator,
    settings: ActiveSettings = ActiveSettings(),
) -> dict[str, float]:
    """Per candidate demo, the ensemble's sd of predicted progress, averaged over its frames.

    ``frames``: each demo's flat observations (frames 0..N); ``labelled``: the demos with labels so
    far (at least one). Features are standardised over every frame of ``frames``.
    """
    if not labelled:
        raise ValueError("disagreement needs at least one labelled demo")
    everything = np.concatenate([np.asarray(frames[name], dtype=np.float64) for name in frames])
    mean, scale = everything.mean(axis=0), everything.std(axis=0)
    scale[scale == 0] = 1.0

    def features(x: np.ndarray) -> np.ndarray:
        z = (np.asarray(x, dtype=np.float64) - mean) / scale
        return np.hstack([z, np.ones((len(z), 1))])

    per_demo = []
    for name, label in labelled.items():
        at, values = label.boundaries()
        at = np.clip(at, 0, len(frames[name]) - 1)
        per_demo.append((features(frames[name][at]), values / 100.0))
    dim = per_demo[0][0].shape[1]
    penalty = settings.ridge * np.eye(dim)
    penalty[-1, -1] = 0.0  # the intercept is not shrunk
    weights = []
    for _ in range(settings.members):
        picks = rng.integers(0, len(per_demo), size=len(per_demo))
        x = np.vstack([per_demo[i][0] for i in picks])
        y = np.concatenate([per_demo[i][1] for i in picks])
        weights.append(np.linalg.solve(x.T @ x + penalty, x.T @ y))
    w = np.stack(weights, axis=1)  # (dim, members)
    return {name: float((features(frames[name]) @ w).std(axis=1).mean()) for name in candidates}


def choose_active(
    frames: Mapping[str, np.ndarray],
    labels: Mapping[str, DemoProgress],
    k: int,
    seed: int,
    settings: ActiveSettings = ActiveSettings(),
) -> list[Choice]:
    """``k`` demos of ``labels``, chosen in rounds by ensemble disagreement after a random start.

    Only the chosen demos' labels are read (the others stand for labels nobody has given yet).
    Deterministic for ``seed``; the start is :func:`choose_random`'s first demos.
    """
    candidates = [name for name in frames if name in labels]
    if not 0 < k <= len(candidates):
        raise ValueError(f"cannot choose {k} of {len(candidates)} labelled demos")
    start = min(k, max(2, math.ceil(settings.start_share * k)))
    batch = max(1, math.ceil(settings.batch_share * k))
    chosen = choose_random(candidates, start, seed)
    rng = streams.stream(seed, streams.ACTIVE)
    round_ = 0
    while len(chosen) < k:
        round_ += 1
        taken = {c.demo for c in chosen}
        rest = [name for name in candidates if name not in taken]
        scores = ensemble_disagreement(frames, {c.demo: labels[c.demo] for c in chosen}, rest, rng, settings)
        # highest disagreement first; ties by name, so the order never depends on dict order
        ranked = sorted(rest, key=lambda name: (-scores[name], name))
        take = ranked[: min(batch, k - len(chosen))]
        chosen += [Choice(name, "disagreement", scores[name], round_) for name in take]
    return chosen
