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
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass

import numpy as np

from phirl.common import streams
from phirl.demos.hdf5 import DemoDataset, demo_sort_key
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


#: Stored observations wider than this per frame (images, point clouds) are not features.
MAX_FEATURE_DIM = 256


def feature_keys(dataset: DemoDataset) -> list[str]:
    """The observation keys the service's ensemble reads: every stored low-dimensional one, sorted.

    Training passes the env's own observation (:func:`phirl.train.demo_frames`); a service has no
    env at hand, and any state features serve a progress model. A key is low-dimensional when a
    frame is at most a vector of :data:`MAX_FEATURE_DIM` numbers (camera images are not).
    """
    if not dataset.demos:
        return []
    first = dataset.demos[0]
    keys = [
        key
        for key, value in sorted(first.obs.items())
        if value.ndim <= 2 and int(np.prod(value.shape[1:], dtype=np.int64)) <= MAX_FEATURE_DIM
    ]
    if not keys:
        raise ValueError(f"{dataset.env_name}: no low-dimensional observation is stored to choose demos by")
    return keys


def feature_frames(dataset: DemoDataset) -> dict[str, np.ndarray]:
    """Per demo, frames ``0..N`` of :func:`feature_keys` (what active campaigns choose by)."""
    keys = feature_keys(dataset)
    return {demo.name: demo.flat_obs(keys) for demo in dataset.demos}


def choose_random(candidates: Sequence[str], k: int, seed: int) -> list[Choice]:
    """``k`` of ``candidates`` in one seeded order (the order of ``phirl.train.choose_annotated``)."""
    order = streams.stream(seed, streams.ANNOTATED).permutation(len(candidates))
    return [Choice(candidates[i], "random", None, 0) for i in order[:k]]


def _standardiser(frames: Mapping[str, np.ndarray]) -> Callable[[np.ndarray], np.ndarray]:
    """Standardised features (over every frame of ``frames``) with a constant column."""
    everything = np.concatenate([np.asarray(frames[name], dtype=np.float64) for name in frames])
    mean, scale = everything.mean(axis=0), everything.std(axis=0)
    scale[scale == 0] = 1.0

    def features(x: np.ndarray) -> np.ndarray:
        z = (np.asarray(x, dtype=np.float64) - mean) / scale
        return np.hstack([z, np.ones((len(z), 1))])

    return features


def _ridge(x: np.ndarray, y: np.ndarray, ridge: float) -> np.ndarray:
    penalty = ridge * np.eye(x.shape[1])
    penalty[-1, -1] = 0.0  # the intercept is not shrunk
    return np.linalg.solve(x.T @ x + penalty, x.T @ y)


def held_out_progress(
    frames: Mapping[str, np.ndarray],
    labels: Mapping[str, DemoProgress],
    settings: ActiveSettings = ActiveSettings(),
) -> dict[str, np.ndarray]:
    """Per labelled demo, a progress model's value (0..100) at each of its segments' end frames.

    The model is the ensemble's ridge regression, fitted on every *other* labelled demo (leave one
    demo out), so a label is compared with what the rest of the labels say, not with itself. Demos
    with no other labelled demo to learn from are left out. Features as in
    :func:`ensemble_disagreement` (standardised over ``frames``).
    """
    features = _standardiser(frames)
    per_demo = {}
    for name, label in sorted(labels.items(), key=lambda kv: demo_sort_key(kv[0])):
        at, values = label.boundaries()
        at = np.clip(at, 0, len(frames[name]) - 1)
        per_demo[name] = (features(frames[name][at]), values / 100.0)
    out: dict[str, np.ndarray] = {}
    for name, label in labels.items():
        rest = [per_demo[other] for other in per_demo if other != name]
        if not rest:
            continue
        w = _ridge(np.vstack([x for x, _ in rest]), np.concatenate([y for _, y in rest]), settings.ridge)
        ends = np.clip([seg.end_step for seg in label.segments], 0, len(frames[name]) - 1)
        out[name] = 100.0 * (features(frames[name][ends]) @ w)
    return out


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
    features = _standardiser(frames)

    per_demo = []
    # in name order, so the bootstrap draws do not depend on the order labels arrived in
    for name, label in sorted(labelled.items(), key=lambda kv: demo_sort_key(kv[0])):
        at, values = label.boundaries()
        at = np.clip(at, 0, len(frames[name]) - 1)
        per_demo.append((features(frames[name][at]), values / 100.0))
    weights = []
    for _ in range(settings.members):
        picks = rng.integers(0, len(per_demo), size=len(per_demo))
        x = np.vstack([per_demo[i][0] for i in picks])
        y = np.concatenate([per_demo[i][1] for i in picks])
        weights.append(_ridge(x, y, settings.ridge))
    w = np.stack(weights, axis=1)  # (dim, members)
    return {name: float((features(frames[name]) @ w).std(axis=1).mean()) for name in candidates}


def round_sizes(k: int, settings: ActiveSettings = ActiveSettings()) -> tuple[int, int]:
    """How many of ``k`` demos the random start takes, and how many each later round adds."""
    start = min(k, max(2, math.ceil(settings.start_share * k)))
    return start, max(1, math.ceil(settings.batch_share * k))


def active_round(
    frames: Mapping[str, np.ndarray],
    labelled: Mapping[str, DemoProgress],
    rest: Sequence[str],
    take: int,
    round_: int,
    seed: int,
    settings: ActiveSettings = ActiveSettings(),
) -> list[Choice]:
    """Round ``round_`` (1, 2, ...): the ``take`` demos of ``rest`` the ensemble disagrees on most.

    The ensemble is fitted on ``labelled``; its bootstrap draws come from a stream of their own for
    each ``(seed, round_)``, so a round's choice depends only on what was labelled before it (the
    service, which runs each round when it is due, chooses what :func:`choose_active` does).
    """
    rng = np.random.default_rng([int(seed), streams.ACTIVE, int(round_)])
    scores = ensemble_disagreement(frames, labelled, rest, rng, settings)
    # highest disagreement first; ties by name, so the order never depends on dict order
    ranked = sorted(rest, key=lambda name: (-scores[name], name))
    return [Choice(name, "disagreement", scores[name], round_) for name in ranked[:take]]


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
    start, batch = round_sizes(k, settings)
    chosen = choose_random(candidates, start, seed)
    round_ = 0
    while len(chosen) < k:
        round_ += 1
        taken = {c.demo for c in chosen}
        rest = [name for name in candidates if name not in taken]
        labelled = {c.demo: labels[c.demo] for c in chosen}
        chosen += active_round(frames, labelled, rest, min(batch, k - len(chosen)), round_, seed, settings)
    return chosen
