"""Online PHIRL (the paper's Algorithm 1, step 7): label the policy's own trajectories as it learns.

Every ``OnlineConfig.every`` rounds the current stochastic policy plays a few episodes on fresh
env seeds; an annotator plugin gives each its progress labels, and the labelled trajectories join
PHIRL's alignment set (never the expert demos the discriminator sees). Annotators:

- ``progress_model`` (:mod:`phirl.labels.progress_model`): a model fit on the run's annotated demos;
- ``vlm`` (:mod:`phirl.labels.vlm`): a vision-language model behind an OpenAI-style endpoint
  (:attr:`OnlineLabelling.vlm`, set by the caller so no endpoint or key is written to disk);
- ``human`` (:mod:`phirl.labels.queue`): trajectories go out to people
  (:attr:`OnlineLabelling.label_queue`; by default a folder queue in ``out/online/inbox``), and
  each round the ones labelled since join.

The trainer calls :meth:`OnlineLabelling.after_round` once a round, and :meth:`load` after a
resume. Each round's trajectories and labels are kept under ``out/online`` (``round_<r>.hdf5``,
``labels_round_<r>/``), so a resumed run continues with the same alignment set.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from phirl.algos.phirl import PHIRL, AlignmentConfig, AlignmentSet, ProgressAlignment
from phirl.demos.hdf5 import Demo, DemoDataset, read_dataset, write_dataset
from phirl.labels.progress import AnnotatorError, DemoProgress
from phirl.labels.progress_model import ProgressModel, ProgressModelAnnotator
from phirl.labels.queue import FolderLabelQueue, LabelQueue
from phirl.labels.reference_json import read_labels, write_labels
from phirl.labels.vlm import VLMAnnotator, VLMConfig
from phirl.tasks import make_env

#: A stochastic policy: observation -> action.
Act = Callable[[np.ndarray], np.ndarray]


@dataclass
class OnlineConfig:
    """Online PHIRL (Algorithm 1, step 7): label the policy's own trajectories as training goes."""

    #: Every n rounds roll out, label and add trajectories to the alignment set (0: off). PHIRL only.
    every: int = 0
    #: Trajectories per time (the current stochastic policy on a fresh env, seeded by run and round).
    trajectories: int = 4
    #: At most this many trajectories in all (0: no limit): an annotation budget, for people above all.
    limit: int = 0
    #: Equal segments per trajectory, one label at each end.
    segments: int = 10
    #: Annotator plugin: "progress_model" (``phirl.labels.progress_model``, fit on the run's
    #: annotated demos), "vlm" (``phirl.labels.vlm``; needs ``OnlineLabelling.vlm``, which the
    #: service's worker sets from ``PHIRL_VLM_*``, so no endpoint or key is written into
    #: config.json) or "human" (``phirl.labels.queue``: trajectories go out to people, and each
    #: round the ones labelled so far join the alignment set; ``OnlineLabelling.label_queue``, by
    #: default a :class:`~phirl.labels.queue.FolderLabelQueue` in ``out/online/inbox``).
    annotator: str = "progress_model"


class OnlineLabelling:
    """The online rounds of one PHIRL run: roll out, label (now or later), grow the alignment set.

    ``learner``: the run's PHIRL, whose alignment this replaces as labels arrive; ``dataset``,
    ``obs_keys``, ``frames`` (each demo's flat observations) and ``annotated`` (the labels of the
    run's annotated demos) are the run's own; ``out`` is the run's folder; ``seed`` the run's seed
    (the rollouts' env seeds come from it and the round).
    """

    def __init__(
        self,
        config: OnlineConfig,
        align: AlignmentConfig,
        learner: PHIRL,
        *,
        task: str,
        env_kwargs: Mapping[str, Any],
        dataset: DemoDataset,
        obs_keys: Sequence[str],
        frames: Mapping[str, np.ndarray],
        annotated: Mapping[str, DemoProgress],
        out: Path,
        seed: int,
    ) -> None:
        self.config = config
        self.align = align
        self.learner = learner
        self.task = task
        self.env_kwargs = dict(env_kwargs)
        self.dataset = dataset
        self.obs_keys = tuple(obs_keys)
        self.frames = dict(frames)
        self.annotated = dict(annotated)
        self.out = Path(out)
        self.seed = seed
        #: Labelled trajectories so far (names ``online_r<round>_<i>``) and their labels.
        self.demos: dict[str, Demo] = {}
        self.labels: dict[str, DemoProgress] = {}
        #: Human online trajectories handed out and not labelled yet.
        self.pending: dict[str, Demo] = {}
        #: Called after each labelled round with its trajectories (a dataset) and their labels;
        #: the service's worker stores them in the database here.
        self.on_labelled: Callable[[int, DemoDataset, list[DemoProgress]], None] | None = None
        #: Where the "vlm" annotator is served (set by the caller, never saved).
        self.vlm: VLMConfig | None = None
        #: Where the "human" annotator's trajectories go and labels come from (set by the caller;
        #: None: a folder queue in ``out/online/inbox``).
        self.label_queue: LabelQueue | None = None
        self._annotator: Any = None
        self._render_env: Any = None

    # -- the trainer's calls ----------------------------------------------------------------------
    def after_round(self, round_index: int, act: Act) -> dict[str, float]:
        """What round ``round_index`` of training asks for; returns metrics for its line.

        An online round every ``config.every`` rounds; with people as annotators, also every
        round, the labels that came back since the last.
        """
        metrics: dict[str, float] = {}
        if self.config.every and round_index % self.config.every == 0:
            metrics.update(self.label_round(round_index, act))
        if self.config.every and self.config.annotator == "human":
            metrics.update(self.collect())
        return metrics

    def load(self, up_to_round: int) -> None:
        """After a resume: the online rounds up to the checkpoint's, from ``out/online``."""
        folder = self.out / "online"
        if not folder.is_dir():
            return
        for path in sorted(folder.glob("round_*.hdf5")):
            rnd = int(path.stem.split("_")[1])
            if rnd > up_to_round:
                continue
            demos = read_dataset(path).demos
            labels_dir = folder / f"labels_round_{rnd:05d}"
            labels = (
                read_labels(labels_dir)[0] if labels_dir.is_dir() and any(labels_dir.glob("*.json")) else {}
            )
            # A human round's trajectories may be labelled in part, or not yet.
            self.pending.update({d.name: d for d in demos if d.name not in labels})
            done = [d for d in demos if d.name in labels]
            if done:
                self._add(done, [labels[d.name] for d in done])

    def close(self) -> None:
        """Close the env that draws states for the VLM, if one was made."""
        if self._render_env is not None:
            self._render_env.close()
            self._render_env = None

    # -- plugins ----------------------------------------------------------------------------------
    @property
    def annotator(self) -> Any:
        """The annotator plugin in use (made at the first round that needs it)."""
        if self._annotator is None:
            self._annotator = self.make_annotator(self.config.annotator)
        return self._annotator

    def make_annotator(self, kind: str) -> Any:
        """The online annotator plugin for ``kind``.

        Anything with ``annotate(demo, frames)``, or a :class:`~phirl.labels.queue.LabelQueue`
        (``submit`` / ``collect``) for labels that come back later. Override (or wrap) to add
        plugins; the core knows ``progress_model``, ``vlm`` and ``human``.
        """
        if kind == "human":
            return self.label_queue or FolderLabelQueue(self.out / "online" / "inbox")
        if kind == "vlm":
            if self.vlm is None:
                raise ValueError(
                    "the vlm annotator needs Trainer.online.vlm (a VLMConfig: endpoint URL and model)"
                )
            return VLMAnnotator(self.vlm, self._render_state, self.config.segments)
        if kind != "progress_model":
            raise ValueError(f"unknown online annotator {kind!r}: use 'progress_model', 'vlm' or 'human'")
        obs_dim = next(iter(self.frames.values())).shape[1]
        model = ProgressModel(obs_dim, seed=self.seed)
        model.fit(self.frames, self.annotated)
        return ProgressModelAnnotator(model, self.config.segments)

    def _render_state(self, state: np.ndarray, size: int) -> np.ndarray:
        """A simulator state drawn as an image (the task's own renderer), for the VLM."""
        if self._render_env is None:
            self._render_env = make_env(self.task, **self.env_kwargs)
            self._render_env.reset(seed=0)
        env = self._render_env.unwrapped
        env.set_sim_state(state)
        return env.render_frame(camera="agentview", size=size)

    # -- one round --------------------------------------------------------------------------------
    def rollout(self, num: int, seed: int, round_index: int, act: Act) -> list[Demo]:
        """``num`` episodes of ``act`` on a fresh env (env seeds ``seed ..``), recorded as demos."""
        env = make_env(self.task, **self.env_kwargs)
        dims = {k: int(np.prod(self.dataset.demos[0].obs[k].shape[1:])) for k in self.obs_keys}
        get_state = getattr(env.unwrapped, "get_state", None)
        demos = []
        try:
            for i in range(num):
                obs, _ = env.reset(seed=seed + i)
                frames, states, actions, rewards = [obs], [], [], []
                done = False
                while not done:
                    states.append(get_state() if get_state is not None else np.zeros(0))
                    action = act(obs)
                    obs, reward, terminated, truncated, _ = env.step(action)
                    frames.append(obs)
                    actions.append(action)
                    rewards.append(reward)
                    done = terminated or truncated
                flat = np.asarray(frames, dtype=np.float64).reshape(len(frames), -1)
                split, start = {}, 0
                for k in self.obs_keys:
                    split[k] = flat[:, start : start + dims[k]]
                    start += dims[k]
                demos.append(
                    Demo.from_episode(
                        f"online_r{round_index}_{i}",
                        states,
                        actions,
                        rewards,
                        split,
                        operator="policy",
                        reset_seed=seed + i,
                    )
                )
        finally:
            env.close()
        return demos

    def label_round(self, round_index: int, act: Act) -> dict[str, float]:
        """Roll out, label, add to the alignment set (never to the expert demos), save, report."""
        cfg = self.config
        annotator = self.annotator
        num = cfg.trajectories
        if cfg.limit:
            num = min(num, cfg.limit - len(self.demos) - len(self.pending))
            if num <= 0:
                return {}
        seed = 1_000_000 + self.seed * 10_000 + round_index * cfg.trajectories
        rolled = self.rollout(num, seed, round_index, act)
        if isinstance(annotator, LabelQueue):
            return self._hand_out(round_index, rolled)
        demos, labels = [], []
        for demo in rolled:
            try:
                labels.append(annotator.annotate(demo, demo.flat_obs(self.obs_keys)))
            except AnnotatorError as exc:  # an endpoint down for a while must not end the run
                warnings.warn(f"online round {round_index}: {demo.name} not labelled: {exc}", stacklevel=2)
                continue
            demos.append(demo)
        failed = {"online_failed": float(len(rolled) - len(demos))}
        if not demos:
            return failed
        self._add(demos, labels)
        dataset = DemoDataset(env_args=self.dataset.env_args, demos=demos)
        folder = self.out / "online"
        folder.mkdir(parents=True, exist_ok=True)
        write_dataset(folder / f"round_{round_index:05d}.hdf5", dataset)
        write_labels(folder / f"labels_round_{round_index:05d}", labels)
        if self.on_labelled is not None:
            self.on_labelled(round_index, dataset, labels)
        return {
            "online_trajectories": float(len(self.demos)),
            "online_progress": float(np.mean([lab.final_progress for lab in labels])),
            **failed,
        }

    def _hand_out(self, round_index: int, rolled: list[Demo]) -> dict[str, float]:
        """A human round: keep the trajectories (for a resume) and give them to the label queue."""
        dataset = DemoDataset(env_args=self.dataset.env_args, demos=rolled)
        folder = self.out / "online"
        folder.mkdir(parents=True, exist_ok=True)
        write_dataset(folder / f"round_{round_index:05d}.hdf5", dataset)
        self.annotator.submit(round_index, dataset)
        self.pending.update({d.name: d for d in rolled})
        return {"online_handed_out": float(len(rolled))}

    def collect(self) -> dict[str, float]:
        """People's labels that came back since the last call.

        New and changed labels join the alignment set (rebuilt only then) and are written beside
        their round's trajectories; labels that do not fit their trajectory are skipped with a
        warning, and asked for again next round.
        """
        known = {**self.pending, **self.demos}
        fresh: list[tuple[Demo, DemoProgress]] = []
        for name, lab in self.annotator.collect().items():
            demo = known.get(name)
            if demo is None or self.labels.get(name) == lab:
                continue
            frames = len(demo) + 1  # observations 0..N
            if not lab.segments or any(s.end_step >= frames for s in lab.segments):
                warnings.warn(f"online labels of {name} do not fit its {frames} frames", stacklevel=2)
                continue
            fresh.append((demo, lab))
        if fresh:
            self._add([d for d, _ in fresh], [lab for _, lab in fresh])
            for demo, lab in fresh:
                self.pending.pop(demo.name, None)
                rnd = int(demo.name.split("_")[1].lstrip("r"))
                write_labels(self.out / "online" / f"labels_round_{rnd:05d}", [lab])
        return {
            "online_trajectories": float(len(self.demos)),
            "online_pending": float(len(self.pending)),
            "online_new": float(len(fresh)),
        }

    def _add(self, demos: list[Demo], labels: list[DemoProgress]) -> None:
        """Grow the alignment set by labelled trajectories and rebuild PHIRL's alignment over it."""
        for demo, lab in zip(demos, labels, strict=True):
            self.demos[demo.name] = demo
            self.labels[demo.name] = lab
        frames = {**self.frames, **{n: d.flat_obs(self.obs_keys) for n, d in self.demos.items()}}
        align = self.align
        data = AlignmentSet.build(
            frames, {**self.annotated, **self.labels}, align.granularity, align.fail_threshold
        )
        self.learner.alignment = ProgressAlignment(data, align, num_dataset_demos=len(self.dataset.demos))
