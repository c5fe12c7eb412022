"""The training loop that drives any reward learner: rounds, evaluation, checkpoints, metrics.

One round = one PPO rollout of ``n_envs * ppo_n_steps`` env steps rewarded by the learner's
current reward, PPO's update, then the learner's own update (AIRL: discriminator steps; PHIRL:
those plus alignment steps). Output folder::

    config.json      the exact configuration
    metrics.jsonl    one line per round (steps, discriminator, alignment terms, eval when run)
    summary.json     final evaluation, timings, the label set trained on, code version
    reward_net.pt    g and h (evaluate with g; f = g + gamma h' - h is the discriminator's)
    policy.zip       the PPO policy (stable-baselines3 format)
    checkpoint/      the latest checkpoint, for --resume
"""

from __future__ import annotations

import dataclasses
import hashlib
import importlib
import json
import random
import shutil
import subprocess
import time
import warnings
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.running_mean_std import RunningMeanStd
from stable_baselines3.common.utils import obs_as_tensor, set_random_seed
from stable_baselines3.common.vec_env import DummyVecEnv

import phirl
from phirl.algos import ALGOS, NEEDS_PREFERENCES, NEEDS_PROGRESS
from phirl.algos.airl import AIRL, AIRLConfig
from phirl.algos.base import RewardLearner
from phirl.algos.bc import behaviour_clone
from phirl.algos.env_reward import EnvReward
from phirl.algos.phirl import PHIRL, AlignmentConfig, AlignmentSet, ProgressAlignment
from phirl.algos.preference import AIRLPref, Pref, PrefConfig, PreferenceSet
from phirl.algos.rank2reward import Rank2Reward, Rank2RewardConfig
from phirl.common.collector import WorkerCollector, policy_params
from phirl.common.collector import supports as collector_supports
from phirl.common.demo_reset import DemoStateReset
from phirl.common.limits import check_round_size
from phirl.common.recorder import TransitionRecorder
from phirl.common.types import Transitions
from phirl.common.vec_env import EpisodePool, GroupedSubprocVecEnv, subproc_vec_env
from phirl.demos.hdf5 import DemoDataset, read_dataset
from phirl.evaluate import (
    FINAL_FIRST_SEED,
    SELECTION_EPISODES,
    SELECTION_FIRST_SEED,
    EvalResult,
    SeedOverlapError,
    UnrecordedSeedsWarning,
    check_seeds,
    evaluate,
    evaluate_in_pool,
    evaluate_in_workers,
    seed_range,
)
from phirl.labels.active import SELECTIONS, Choice, choose_active, choose_random
from phirl.labels.preferences import PreferenceLabel, read_preferences
from phirl.labels.progress import DemoProgress
from phirl.labels.reference_json import read_labels, to_payload
from phirl.online import OnlineConfig, OnlineLabelling
from phirl.rewards.net import RewardNet
from phirl.tasks import make_env, resolve_task


@dataclass
class PPOConfig:
    """The generator's PPO settings (stable-baselines3 names)."""

    #: Steps per env per rollout (one round collects ``n_envs * n_steps``).
    n_steps: int = 256
    #: Minibatch size of PPO's update.
    batch_size: int = 256
    #: PPO epochs over each rollout.
    n_epochs: int = 10
    #: Adam learning rate of policy and value function.
    learning_rate: float = 3e-4
    #: GAE lambda.
    gae_lambda: float = 0.95
    #: PPO clip range.
    clip_range: float = 0.2
    #: Entropy bonus; keep 0 when the AIRL reward already contains -log pi.
    ent_coef: float = 0.0
    #: Hidden widths of the policy and value MLPs.
    net_arch: tuple[int, ...] = (64, 64)
    #: Generalised state-dependent exploration (rl-zoo uses it for Pendulum).
    use_sde: bool = False
    #: Resample the gSDE noise every n steps (-1: once per rollout).
    sde_sample_freq: int = -1
    #: Initial log std of the Gaussian policy.
    log_std_init: float = -0.5
    #: Stop an update's epochs once the approximate KL to the collecting policy passes this
    #: (SB3's ``target_kl``; None: every epoch runs). It bounds how far one update moves the policy
    #: without tying the step size to the run's budget, as a decaying learning rate would.
    target_kl: float | None = None


@dataclass
class SACConfig:
    """The generator's settings when ``TrainConfig.learner`` is "sac" (stable-baselines3 names).

    An off-policy learner for every reward method (``phirl.offpolicy``): the replay buffer keeps
    the env's transitions and each sampled batch is rewarded by the learner's current reward.
    """

    #: Steps per env per round (one round collects ``n_envs * steps_per_round``, then the reward
    #: learner's update and, every ``eval_every`` rounds, an evaluation): PPO's ``n_steps``.
    steps_per_round: int = 256
    #: Adam learning rate of actor, critics and the entropy coefficient.
    learning_rate: float = 3e-4
    #: Transitions the replay buffer keeps.
    buffer_size: int = 1_000_000
    #: Env steps of uniformly random actions before the first update.
    learning_starts: int = 10_000
    #: Minibatch size of each gradient step.
    batch_size: int = 256
    #: Polyak coefficient of the target critics.
    tau: float = 0.005
    #: Gradient steps after each step of the vec env (which is ``n_envs`` env steps): updates per
    #: env step = ``gradient_steps / n_envs``.
    gradient_steps: int = 2
    #: Entropy coefficient ("auto": learned towards the target entropy, SAC's default).
    ent_coef: str | float = "auto"
    #: Hidden widths of actor and critics.
    net_arch: tuple[int, ...] = (256, 256)


#: ``TrainConfig.learner`` values: the generator's RL algorithm.
LEARNERS = ("ppo", "sac")


@dataclass
class TrainConfig:
    """Everything one training run depends on; saved as ``config.json``."""

    #: Method: "phirl", or a baseline: "airl", "pref" (preferences only), "airlpref", "rank2reward",
    #: "ppo" (PPO on the env's own reward, the reference); see ``phirl.algos``.
    algo: str = "phirl"
    #: Task alias (``fastlift``) or gymnasium env id.
    task: str = "fastlift"
    #: Demonstrations, robomimic-layout HDF5.
    demos: str = ""
    #: Progress labels (reference JSON file or folder); required for phirl.
    labels: str | None = None
    #: Segment preferences (``phirl.labels.preferences`` JSON); required for pref and airlpref.
    preferences: str | None = None
    #: Fraction of the dataset's demos whose labels are used.
    annotated_fraction: float = 0.2
    #: How those demos are chosen: "random" (seeded) or "active" (``phirl.labels.active``: a random
    #: start, then the demos a small ensemble of progress models disagrees on most).
    annotated_selection: str = "random"
    #: Env steps of training.
    total_steps: int = 200_000
    #: Seed of PPO, the envs, the learner and the annotated subset.
    seed: int = 0
    #: Parallel training envs.
    n_envs: int = 8
    #: "dummy" (one process, best for fast envs), "subproc" (the envs in ``vec_processes``
    #: subprocesses) or "auto" (the task's choice: subproc for robosuite tasks, so training uses
    #: every core).
    vec_env: str = "auto"
    #: Subprocesses of a "subproc" vec env, each stepping its share of the ``n_envs`` envs in turn
    #: (``phirl.common.vec_env``); 0: one per available core, at most ``n_envs``. Results do not
    #: depend on it; speed does.
    vec_processes: int = 0
    #: The one discount, for PPO and for AIRL's shaping term.
    gamma: float = 0.99
    #: Env constructor overrides on top of the dataset's ``env_args["env_kwargs"]``.
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    #: Treat each demo's last transition as a termination. None (auto): only when the env ends its
    #: episodes on success (``env_kwargs["terminate_on_success"]``), since then a demo's end is the
    #: MDP's end; otherwise demo ends are not MDP ends.
    expert_terminal_at_end: bool | None = None
    #: Behaviour-cloning epochs on the demos before the first round (0: none); a warm start for
    #: the policy, see ``phirl.algos.bc``. Its loss and an evaluation are logged as round 0.
    bc_epochs: int = 0
    #: Adam learning rate of the behaviour-cloning warm start.
    bc_lr: float = 1e-3
    #: Probability that a training episode starts from a random demo state instead of the env's
    #: own reset (reference-state initialisation, see ``phirl.common.demo_reset``); 0 disables.
    #: robosuite demos must come from the env's own scene (generated files) for this.
    demo_reset_prob: float = 0.0
    #: The generator's RL algorithm: "ppo" (the paper's) or "sac" (off-policy, ``phirl.offpolicy``;
    #: settings in ``sac``, built by :func:`make_trainer`).
    learner: str = "ppo"
    ppo: PPOConfig = field(default_factory=PPOConfig)
    sac: SACConfig = field(default_factory=SACConfig)
    airl: AIRLConfig = field(default_factory=AIRLConfig)
    align: AlignmentConfig = field(default_factory=AlignmentConfig)
    pref: PrefConfig = field(default_factory=PrefConfig)
    rank2reward: Rank2RewardConfig = field(default_factory=Rank2RewardConfig)
    online: OnlineConfig = field(default_factory=OnlineConfig)
    #: Evaluate every n rounds during training (0: only at the end).
    eval_every: int = 10
    #: Episodes per evaluation during training (env seeds from ``selection_first_seed``).
    eval_episodes_during: int = SELECTION_EPISODES
    #: Episodes of the final evaluation (env seeds from ``eval_first_seed``; the paper uses 100;
    #: 0: none, as in a tuning trial, which is judged on selection seeds only).
    eval_episodes: int = 100
    #: First env seed of the final evaluation (seeds ``eval_first_seed .. + eval_episodes - 1``).
    #: None of them may be a demo's reset seed (the policy would start in a demonstrated scene) or a
    #: selection seed; the default lies far above the seeds demos are generated with.
    eval_first_seed: int = FINAL_FIRST_SEED
    #: First env seed of the in-training evaluations (``eval_episodes_during`` of them), on which
    #: ``keep_best`` selects a policy: apart from the demos' and the final evaluation's seeds.
    selection_first_seed: int = SELECTION_FIRST_SEED
    #: Checkpoint every n rounds (0: never).
    checkpoint_every: int = 10
    #: Scale the learned reward PPO sees by a running mean and std over every reward given so far
    #: (imitation's ``RunningNorm`` on the reward net's output). The reward net itself, and what
    #: is saved and evaluated, are unchanged; PPO's value targets stay at a steady scale while the
    #: discriminator's ``f`` drifts from about -100 to +10 during training.
    normalize_reward: bool = True
    #: Keep the policy of the best in-training evaluation (success rate, then return) as
    #: ``policy_best.zip`` and its figures as ``summary["best_eval"]``. Adversarial training can
    #: reach a good policy and lose it again; this keeps what it reached. Selecting by the env's
    #: own evaluation uses the true reward, so report it as such.
    keep_best: bool = True
    #: Torch intra-op threads (small MLPs run fastest on one).
    torch_threads: int = 1
    #: How PPO's rollouts are collected (``phirl.common.collector``): "sb3" (SB3's
    #: ``collect_rollouts``, the policy in the main process at every step), "workers" (each env
    #: process runs a whole rollout with a NumPy copy of the policy, then the update) or "async"
    #: (as "workers", with the next rollout collected while the current one is learned from: the
    #: policy collecting is one update behind); the last two need a subprocess vec env, and their
    #: evaluation episodes are played in the env processes by the same NumPy copy. "auto":
    #: "workers" on a subprocess vec env with a policy it supports (an MLP Gaussian, no gSDE),
    #: else "sb3". Over 10 paired seeds of the fast task no difference from "sb3" was detected
    #: (docs/BENCHMARKS.md, "Training at the physics limit"); set "sb3" to repeat a run made before
    #: 2026-12-18, when "auto" meant "sb3" (summary.json records the collector a run used).
    collector: str = "auto"

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> TrainConfig:
        """Rebuild from :meth:`to_dict`; unknown keys raise ``ValueError`` naming them."""
        data = dict(data)
        for key, typ in nested_configs().items():
            if key in data and isinstance(data[key], Mapping):
                data[key] = _build(typ, data[key], key)
        return _build(cls, data, "config")


def nested_configs() -> dict[str, type]:
    """``TrainConfig``'s groups of settings: field name -> its dataclass."""
    return {
        "ppo": PPOConfig,
        "sac": SACConfig,
        "airl": AIRLConfig,
        "align": AlignmentConfig,
        "pref": PrefConfig,
        "rank2reward": Rank2RewardConfig,
        "online": OnlineConfig,
    }


#: ``TrainConfig.collector`` values.
COLLECTORS = ("auto", "sb3", "workers", "async")


def _build(cls: Any, data: Mapping[str, Any], where: str) -> Any:
    names = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - set(names))
    if unknown:
        raise ValueError(f"{where}: unknown fields {unknown}")
    kwargs = {}
    for k, v in data.items():
        kwargs[k] = tuple(v) if isinstance(v, list) and names[k].type.startswith("tuple") else v
    return cls(**kwargs)


# ------------------------------------------------------------------------------------------------
# Data
# ------------------------------------------------------------------------------------------------


def obs_keys_for(env: Any, dataset: DemoDataset) -> tuple[str, ...]:
    """The observation keys whose concatenation is the env's flat observation."""
    keys = getattr(env.unwrapped, "obs_keys", None)
    if keys:
        return tuple(keys)
    stored = sorted(dataset.demos[0].obs)
    if stored == ["obs"]:
        return ("obs",)
    raise ValueError(f"env {dataset.env_name!r} does not name its observation keys; stored keys: {stored}")


def demo_frames(dataset: DemoDataset, keys: tuple[str, ...]) -> dict[str, np.ndarray]:
    """Per demo, observations at frames ``0..N``."""
    return {d.name: d.flat_obs(keys) for d in dataset.demos}


def expert_transitions(
    dataset: DemoDataset, frames: Mapping[str, np.ndarray], terminal_at_end: bool
) -> Transitions:
    """All demos' transitions; ``terminated`` only at demo ends and only if asked."""
    parts = []
    for d in dataset.demos:
        f = frames[d.name]
        term = np.zeros(len(d), dtype=np.float32)
        if terminal_at_end:
            term[-1] = 1.0
        parts.append(Transitions(f[:-1], d.actions.astype(np.float32), f[1:], term))
    return Transitions.concatenate(parts)


def choose_annotated(
    dataset: DemoDataset, labels: Mapping[str, DemoProgress], fraction: float, seed: int
) -> dict[str, DemoProgress]:
    """A seeded random ``fraction`` of the dataset's demos, among those that have labels.

    The subsets of one seed are nested: a larger fraction holds every demo of a smaller one.
    (:func:`annotated_choices` also chooses actively, and says why each demo was chosen.)
    """
    return {c.demo: labels[c.demo] for c in annotated_choices(dataset, labels, fraction, seed)}


def annotated_choices(
    dataset: DemoDataset,
    labels: Mapping[str, DemoProgress],
    fraction: float,
    seed: int,
    selection: str = "random",
    frames: Mapping[str, np.ndarray] | None = None,
) -> list[Choice]:
    """The demos whose labels a run uses, chosen by ``selection``, with why each was chosen, in dataset order.

    "random": :func:`choose_annotated`'s seeded share; "active": ``phirl.labels.active.choose_active``
    on the demos' ``frames``.
    """
    if not 0.0 < fraction <= 1.0:
        raise ValueError(f"annotated_fraction must be in (0, 1], got {fraction}")
    candidates = [d.name for d in dataset.demos if d.name in labels]
    if not candidates:
        raise ValueError("none of the dataset's demos has a progress label")
    k = max(1, round(fraction * len(dataset.demos)))
    if k > len(candidates):
        raise ValueError(
            f"annotated_fraction {fraction} asks for {k} demos but only {len(candidates)} have labels"
        )
    if selection not in SELECTIONS:
        raise ValueError(f"annotated_selection must be one of {SELECTIONS}, got {selection!r}")
    if selection == "active":
        if frames is None:
            raise ValueError("active selection needs the demos' frames")
        chosen = choose_active({n: frames[n] for n in candidates}, labels, k, seed)
    else:
        # One seeded order of the candidates, cut at k: every variant of a seed (ablations, and
        # larger fractions, which hold the smaller ones' demos) annotates the same demos.
        chosen = choose_random(candidates, k, seed)
    position = {name: i for i, name in enumerate(candidates)}
    return sorted(chosen, key=lambda c: position[c.demo])


def label_set_hash(labels: Mapping[str, DemoProgress]) -> str:
    """SHA-256 of the labels trained on (demo names and segment values), order-independent."""
    blob = json.dumps({k: to_payload(labels[k]) for k in sorted(labels)}, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()


def preference_set_hash(labels: list[PreferenceLabel]) -> str:
    """SHA-256 of a set of judged pairs (order-independent), to trace what a run trained on."""
    rows = sorted(json.dumps(dataclasses.asdict(lab), sort_keys=True) for lab in labels)
    return hashlib.sha256("\n".join(rows).encode()).hexdigest()


def has_checkpoint(out: str | Path) -> bool:
    """Whether ``out`` holds a checkpoint to resume from.

    A run stopped between :meth:`Trainer.save_checkpoint`'s two renames has only
    ``checkpoint.old`` (the previous, complete one): it is put back, so no stop loses the run.
    """
    final, old = Path(out) / "checkpoint", Path(out) / "checkpoint.old"
    if not final.exists() and (old / "learner.pt").exists():
        old.rename(final)
    return (final / "learner.pt").exists()


def code_version() -> str:
    """The package version plus the git commit when run from a checkout."""
    try:
        sha = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"],
            capture_output=True,
            text=True,
            timeout=5,
            cwd=Path(__file__).resolve().parent,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        sha = ""
    return f"{phirl.__version__}+{sha}" if sha else phirl.__version__


# ------------------------------------------------------------------------------------------------
# The run
# ------------------------------------------------------------------------------------------------


class Trainer:
    """Builds everything for a :class:`TrainConfig` and runs rounds until the step budget is spent."""

    #: The ``TrainConfig.learner`` this class trains with.
    learner_name = "ppo"

    @staticmethod
    def round_steps(config: TrainConfig) -> int:
        """Steps per env in one round."""
        return config.ppo.n_steps

    def __init__(self, config: TrainConfig, out: str | Path) -> None:
        if config.algo not in ALGOS:
            raise ValueError(f"unknown algo {config.algo!r}: use one of {ALGOS}")
        if not config.demos:
            raise ValueError("a demos file is required")
        if config.collector not in COLLECTORS:
            raise ValueError(f"collector must be one of {COLLECTORS}, got {config.collector!r}")
        if config.annotated_selection not in SELECTIONS:
            raise ValueError(
                f"annotated_selection must be one of {SELECTIONS}, got {config.annotated_selection!r}"
            )
        if config.eval_episodes < 0:
            raise ValueError(f"eval_episodes must be >= 0 (0: none), got {config.eval_episodes}")
        if config.learner not in LEARNERS:
            raise ValueError(f"learner must be one of {LEARNERS}, got {config.learner!r}")
        if config.learner != self.learner_name:
            raise ValueError(
                f"learner {config.learner!r} is built by phirl.train.make_trainer, not {type(self).__name__}"
            )
        check_round_size(config.n_envs, self.round_steps(config))
        self.config = config
        self.out = Path(out)
        torch.set_num_threads(max(1, config.torch_threads))
        # Before anything draws: the reward net's initial weights come from torch's global RNG.
        set_random_seed(config.seed)
        self.dataset = read_dataset(config.demos)
        self._check_seeds()
        self.env_kwargs = {**self.dataset.env_args.get("env_kwargs", {}), **config.env_kwargs}
        self.obs_keys = self._obs_keys()
        frames = demo_frames(self.dataset, self.obs_keys)
        self.frames = frames
        terminal_at_end = config.expert_terminal_at_end
        if terminal_at_end is None:
            terminal_at_end = bool(self.env_kwargs.get("terminate_on_success", False))
        expert = expert_transitions(self.dataset, frames, terminal_at_end)
        self.expert = expert

        if config.online.every and config.algo != "phirl":
            raise ValueError("online labelling (online.every > 0) is a PHIRL option")
        self.venv = TransitionRecorder(self._make_venv())
        try:
            self._build()
        except BaseException:  # a run that cannot start leaves no env processes behind
            self.venv.close()
            raise

    def _build(self) -> None:
        """Everything after the vec env: reward net, learner, online rounds, PPO, collector."""
        obs_dim = int(np.prod(self.venv.observation_space.shape))
        if self.expert.obs.shape[1] != obs_dim:
            raise ValueError(f"demos have {self.expert.obs.shape[1]}-d observations, the env {obs_dim}-d")
        self.reward_net = RewardNet(obs_dim, gamma=self.config.gamma, hidden=self.config.airl.hidden)
        self.reward_net.fit_normalizer(self.expert.obs)

        self.labels: dict[str, DemoProgress] = {}
        #: Why each annotated demo was chosen (``phirl.labels.active.Choice``), in dataset order.
        self.annotated: list[Choice] = []
        #: The preference judgements a pref / airlpref run trains on.
        self.preferences: list[PreferenceLabel] = []
        self.learner = self.make_learner()
        #: Online PHIRL's rounds (``config.online.every > 0``; :mod:`phirl.online`), else None.
        self.online: OnlineLabelling | None = self.make_online() if self.config.online.every else None

        self.model = self.make_model()
        self.round = 0
        self.elapsed = 0.0
        self.reward_stats = RunningMeanStd(shape=())
        self.best_eval: dict[str, Any] | None = None
        #: Evaluation episodes' processes (subprocess tasks), made at the first evaluation.
        self._eval_pool: EpisodePool | None = None
        self._collector = self._make_collector()
        #: The rollout collector in use: "sb3", "workers" or "async" (``TrainConfig.collector``).
        self.collector_kind = (
            "sb3" if self._collector is None else ("async" if self._collector.lag else "workers")
        )

    def make_model(self) -> Any:
        """The generator: SB3's PPO on the vec env (override for another learner)."""
        p = self.config.ppo
        return PPO(
            "MlpPolicy",
            self.venv,
            n_steps=p.n_steps,
            batch_size=p.batch_size,
            n_epochs=p.n_epochs,
            learning_rate=p.learning_rate,
            gamma=self.config.gamma,
            gae_lambda=p.gae_lambda,
            clip_range=p.clip_range,
            target_kl=p.target_kl,
            ent_coef=p.ent_coef,
            use_sde=p.use_sde,
            sde_sample_freq=p.sde_sample_freq,
            policy_kwargs={"net_arch": list(p.net_arch), "log_std_init": p.log_std_init},
            seed=self.config.seed,
            device="cpu",
            verbose=0,
        )

    def _check_seeds(self) -> None:
        """Evaluation seeds apart from the demos' scenes and from each other, before any training.

        Final (``eval_first_seed``) and selection (``selection_first_seed``, used only when the run
        evaluates during training) seeds are checked against the dataset's reset seeds (when it
        records them) and each other. Online rounds roll out on training scenes, env seeds
        ``1_000_000 + seed * 10_000 + round * trajectories + i`` (``OnlineLabelling.label_round``): below
        :data:`SELECTION_FIRST_SEED` for seeds < 99,900 while ``(rounds + 1) * trajectories`` stays
        within 10,000; checked here for the run's actual budget.
        """
        cfg = self.config
        for name in ("eval_first_seed", "selection_first_seed"):
            if getattr(cfg, name) < 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(cfg, name)}")
        in_training = bool(cfg.eval_every or cfg.bc_epochs)
        self.eval_seeds = seed_range(cfg.eval_first_seed, cfg.eval_episodes)
        during = cfg.eval_episodes_during if in_training else 0
        self.selection_seeds = seed_range(cfg.selection_first_seed, during)
        self.demo_seeds = self.dataset.reset_seeds()
        if self.demo_seeds is None:
            warnings.warn(
                f"{cfg.demos} does not record its demos' reset seeds (e.g. an imported robomimic file): "
                "cannot check that evaluation starts in scenes no demo was recorded in",
                UnrecordedSeedsWarning,
                stacklevel=2,
            )
        check_seeds(self.eval_seeds, self.demo_seeds, self.selection_seeds)
        if cfg.online.every:
            rounds = -(-cfg.total_steps // max(1, cfg.n_envs * self.round_steps(cfg)))
            first = 1_000_000 + cfg.seed * 10_000
            online = range(first, first + (rounds + 1) * cfg.online.trajectories)
            for what, seeds in (("evaluation", self.eval_seeds), ("selection", self.selection_seeds)):
                if seeds and online.start < seeds.stop and seeds.start < online.stop:
                    raise SeedOverlapError(
                        f"online rollouts' env seeds {online.start}..{online.stop - 1} reach the {what} "
                        f"seeds {seeds.start}..{seeds.stop - 1}: use a smaller seed (< 99,900) or move them"
                    )

    def _obs_keys(self) -> tuple[str, ...]:
        """The flat observation's keys: the env class's ``obs_keys`` where it declares them.

        Otherwise from a probe env. The robosuite tasks declare theirs, so the main process of a
        subprocess run never builds a robosuite env (about 450 MB it would keep).
        """
        entry = gym.spec(resolve_task(self.config.task).env_id).entry_point
        if isinstance(entry, str) and ":" in entry:
            module, name = entry.split(":")
            keys = getattr(getattr(importlib.import_module(module), name, None), "obs_keys", None)
            if keys:
                return tuple(keys)
        probe = make_env(self.config.task, **self.env_kwargs)
        try:
            return obs_keys_for(probe, self.dataset)
        finally:
            probe.close()

    def make_learner(self) -> RewardLearner:
        """The reward learner for ``config.algo`` (override to add a method)."""
        cfg, net, expert = self.config, self.reward_net, self.expert
        if cfg.algo in NEEDS_PROGRESS:
            if not cfg.labels:
                raise ValueError(f"{cfg.algo} needs progress labels (--labels)")
            all_labels, _report = read_labels(cfg.labels)
            self.annotated = annotated_choices(
                self.dataset,
                all_labels,
                cfg.annotated_fraction,
                cfg.seed,
                cfg.annotated_selection,
                self.frames,
            )
            self.labels = {c.demo: all_labels[c.demo] for c in self.annotated}
            data = AlignmentSet.build(
                self.frames, self.labels, cfg.align.granularity, cfg.align.fail_threshold
            )
            alignment = ProgressAlignment(data, cfg.align, num_dataset_demos=len(self.dataset.demos))
            return PHIRL(net, expert, cfg.airl, alignment, seed=cfg.seed)
        if cfg.algo in NEEDS_PREFERENCES:
            if not cfg.preferences:
                raise ValueError(f"{cfg.algo} needs segment preferences (--preferences)")
            self.preferences = read_preferences(cfg.preferences)
            prefs = PreferenceSet.build(self.frames, self.preferences)
            if cfg.algo == "pref":
                return Pref(net, prefs, cfg.pref, seed=cfg.seed)
            return AIRLPref(net, expert, cfg.airl, prefs, cfg.pref, seed=cfg.seed)
        if cfg.algo == "rank2reward":
            return Rank2Reward(net, self.frames, cfg.rank2reward, seed=cfg.seed)
        if cfg.algo == "ppo":
            return EnvReward(net)
        return AIRL(net, expert, cfg.airl, seed=cfg.seed)

    def make_online(self) -> OnlineLabelling:
        """Online PHIRL's rounds for this run (override to change how trajectories are labelled)."""
        assert isinstance(self.learner, PHIRL)
        cfg = self.config
        return OnlineLabelling(
            cfg.online,
            cfg.align,
            self.learner,
            task=cfg.task,
            env_kwargs=self.env_kwargs,
            dataset=self.dataset,
            obs_keys=self.obs_keys,
            frames=self.frames,
            annotated=self.labels,
            out=self.out,
            seed=cfg.seed,
        )

    def _make_venv(self) -> Any:
        kind = self.config.vec_env
        if kind == "auto":
            kind = resolve_task(self.config.task).vec_env
        cls = {"dummy": DummyVecEnv, "subproc": GroupedSubprocVecEnv}.get(kind)
        if cls is None:
            raise ValueError(f"vec_env must be 'auto', 'dummy' or 'subproc', got {self.config.vec_env!r}")
        vec_kwargs = {"processes": self.config.vec_processes or None} if kind == "subproc" else None
        task, kwargs = self.config.task, self.env_kwargs
        prob = self.config.demo_reset_prob
        states = np.concatenate([d.states for d in self.dataset.demos]) if prob > 0 else None

        def make() -> Any:
            env = make_env(task, **kwargs)
            return DemoStateReset(env, states, prob) if states is not None else env

        if cls is GroupedSubprocVecEnv:
            return subproc_vec_env(
                make, self.config.n_envs, self.config.seed, processes=self.config.vec_processes or None
            )
        return make_vec_env(
            make, n_envs=self.config.n_envs, seed=self.config.seed, vec_env_cls=cls, vec_env_kwargs=vec_kwargs
        )

    # -- pieces of a round ------------------------------------------------------------------------
    def log_pi(self, obs: torch.Tensor, acts: torch.Tensor) -> torch.Tensor:
        """Log pi(a|s) under the current policy."""
        _, log_prob, _ = self.model.policy.evaluate_actions(obs, acts)
        return log_prob

    def _relabel(self, generated: Transitions, env_rewards: np.ndarray) -> float:
        """Replace the rollout's env rewards by the learned reward; keep SB3's time-limit bootstrap."""
        buf = self.model.rollout_buffer
        bootstrap = buf.rewards - env_rewards
        learned = self.learner.policy_reward(generated, buf.log_probs.reshape(-1)).reshape(buf.rewards.shape)
        if self.config.normalize_reward:
            self.reward_stats.update(learned.reshape(-1))
            scaled = (learned - self.reward_stats.mean) / np.sqrt(self.reward_stats.var + 1e-8)
        else:
            scaled = learned
        buf.rewards[:] = scaled + bootstrap
        with torch.no_grad():
            last_values = self.model.policy.predict_values(obs_as_tensor(self.model._last_obs, "cpu"))
        buf.compute_returns_and_advantage(last_values=last_values, dones=self.model._last_episode_starts)
        return float(learned.mean())

    def _explore(self, obs: np.ndarray) -> np.ndarray:
        """The current stochastic policy's action (online rounds roll out with it)."""
        return self.model.predict(obs, deterministic=False)[0]

    def policy_fn(self) -> Callable[[np.ndarray], np.ndarray]:
        """The deterministic policy, for evaluation."""
        return lambda obs: self.model.predict(obs, deterministic=True)[0]

    def evaluate(self, episodes: int, first_seed: int | None = None) -> EvalResult:
        """Evaluate the current policy on a fresh env, env seeds ``first_seed .. + episodes - 1``.

        By default (None) the selection seeds (``selection_first_seed``), those of in-training
        evaluations; :meth:`finish` passes the final evaluation's ``eval_first_seed``.
        """
        first = self.config.selection_first_seed if first_seed is None else first_seed
        seeds = seed_range(first, episodes)
        inner = self.venv.venv
        if isinstance(inner, GroupedSubprocVecEnv) and episodes > 1:
            # The episodes run in the training envs' processes, one evaluation env each; a
            # rollout under way there finishes first (the collector keeps it for its round).
            if self._collector is not None:
                self._collector.drain()
            if self._eval_pool is None:
                self._eval_pool = EpisodePool.sharing(
                    inner, partial(make_env, self.config.task, **self.env_kwargs)
                )
            if self._collector is not None:
                # The collector's NumPy copy of the policy, which already acts in these processes,
                # plays whole episodes there: no round trip per step.
                return evaluate_in_workers(self._eval_pool, policy_params(self.model.policy), seeds)
            return evaluate_in_pool(self._eval_pool, self.policy_fn(), seeds)
        env = make_env(self.config.task, **self.env_kwargs)
        try:
            return evaluate(env, self.policy_fn(), seeds)
        finally:
            env.close()

    def _make_collector(self, kind: str | None = None) -> WorkerCollector | None:
        """The collector ``kind`` (default ``config.collector``) asks for (None: SB3's own)."""
        kind = self.config.collector if kind is None else kind
        if kind not in COLLECTORS:
            raise ValueError(f"collector must be one of {COLLECTORS}, got {kind!r}")
        if kind == "sb3":
            return None
        inner = self.venv.venv
        reason = collector_supports(self.model)
        if not isinstance(inner, GroupedSubprocVecEnv):
            reason = reason or "the vec env is not a subprocess one (vec_env 'subproc')"
        if kind == "auto":
            if reason is not None:
                return None
            kind = "workers"
        if reason is not None:
            raise ValueError(f"collector {kind!r} cannot be used here: {reason}")
        lag = 0 if kind == "workers" else 1
        return WorkerCollector(inner, self.model, self.config.ppo.n_steps, self.config.seed, lag=lag)

    def close(self) -> None:
        """Stop the env processes."""
        if self.online is not None:
            self.online.close()
        if self._collector is not None:
            self._collector.close()
        if self._eval_pool is not None:
            self._eval_pool.close()
            self._eval_pool = None
        self.venv.close()

    def reward_curves(self) -> dict[str, list[float]]:
        """The learned reward ``g`` at frames ``0..N`` of every demo (to plot beside progress)."""
        curves = {}
        with torch.no_grad():
            for demo in self.dataset.demos:
                frames = torch.as_tensor(demo.flat_obs(self.obs_keys))
                curves[demo.name] = [round(float(v), 5) for v in self.reward_net.g(frames)]
        return curves

    # -- checkpoints ----------------------------------------------------------------------------
    def save_checkpoint(self) -> None:
        """Write the checkpoint atomically (a temp folder renamed over the old one)."""
        tmp = self.out / "checkpoint.tmp"
        shutil.rmtree(tmp, ignore_errors=True)
        tmp.mkdir(parents=True)
        self.model.save(tmp / "policy.zip")
        self._save_extra(tmp)
        torch.save(
            {
                "learner": self.learner.state_dict(),
                "round": self.round,
                "num_timesteps": self.model.num_timesteps,
                "elapsed": self.elapsed,
                "reward_stats": (self.reward_stats.mean, self.reward_stats.var, self.reward_stats.count),
                "best_eval": self.best_eval,
                "collector": self.collector_kind,
                "rng": {
                    "python": random.getstate(),
                    "numpy": np.random.get_state(),
                    "torch": torch.get_rng_state(),
                },
            },
            tmp / "learner.pt",
        )
        final = self.out / "checkpoint"
        old = self.out / "checkpoint.old"
        if final.exists():
            final.rename(old)
        tmp.rename(final)
        shutil.rmtree(old, ignore_errors=True)

    def _save_extra(self, folder: Path) -> None:
        """What else a checkpoint of this learner keeps (PPO: nothing; SAC: its replay buffer)."""

    def _load_extra(self, folder: Path) -> None:
        """Restore what :meth:`_save_extra` wrote."""

    def load_checkpoint(self) -> None:
        """Restore policy, learner, RNG and counters from ``out/checkpoint``; trim metrics to match."""
        ckpt = self.out / "checkpoint"
        self.model = type(self.model).load(ckpt / "policy.zip", env=self.venv, device="cpu")
        self.model._last_obs = None  # force a fresh reset through the recorder
        self._load_extra(ckpt)
        state = torch.load(ckpt / "learner.pt", map_location="cpu", weights_only=False)
        self.learner.load_state_dict(state["learner"])
        self.round = int(state["round"])
        self.model.num_timesteps = int(state["num_timesteps"])
        self.elapsed = float(state["elapsed"])
        stats = self.reward_stats
        stats.mean, stats.var, stats.count = state.get("reward_stats", (stats.mean, stats.var, stats.count))
        self.best_eval = state.get("best_eval")
        # A run goes on with the collector it started with, whatever "auto" resolves to today
        # (checkpoints that do not say were made when "auto" meant SB3's).
        saved = state.get("collector") or (
            self.config.collector if self.config.collector != "auto" else "sb3"
        )
        if saved != self.collector_kind:
            if self._collector is not None:
                self._collector.close()
            self._collector = self._make_collector(saved)
            self.collector_kind = saved
        if self.online is not None:
            self.online.load(self.round)
        random.setstate(state["rng"]["python"])
        np.random.set_state(state["rng"]["numpy"])
        torch.set_rng_state(state["rng"]["torch"])
        metrics = self.out / "metrics.jsonl"
        if metrics.exists():
            lines = metrics.read_text().splitlines()
            kept = [ln for ln in lines if ln.strip() and json.loads(ln)["round"] <= self.round]
            metrics.write_text("".join(ln + "\n" for ln in kept))

    def _warm_start(self) -> None:
        """Behaviour cloning before round 1; logged (loss and an evaluation) as round 0."""
        cfg = self.config
        t0 = time.perf_counter()
        loss = behaviour_clone(self.model.policy, self.expert, cfg.bc_epochs, lr=cfg.bc_lr, seed=cfg.seed)
        line: dict[str, Any] = {"round": 0, "steps": 0, "bc_loss": loss}
        line.update(self.evaluate(cfg.eval_episodes_during).summary())
        self.elapsed += time.perf_counter() - t0
        line["time_s"] = round(self.elapsed, 3)
        with (self.out / "metrics.jsonl").open("a") as f:
            f.write(json.dumps(line) + "\n")

    def _keep_if_best(self, line: dict[str, Any]) -> None:
        """Save the policy as ``policy_best.zip`` when this evaluation beats every earlier one."""
        if not self.config.keep_best:
            return
        score = (line["eval_success"], line["eval_return"])
        best = self.best_eval
        if best is not None and score <= (best["eval_success"], best["eval_return"]):
            return
        self.model.save(self.out / "policy_best.zip")
        self.best_eval = {k: line[k] for k in ("round", "steps", "eval_success", "eval_return")}

    # -- main loop ------------------------------------------------------------------------------
    def run(
        self, resume: bool = False, on_round: Callable[[dict[str, Any]], None] | None = None
    ) -> dict[str, Any]:
        """Train to ``total_steps``; returns the summary (also written to ``summary.json``)."""
        cfg = self.config
        self.out.mkdir(parents=True, exist_ok=True)
        if resume and has_checkpoint(self.out):
            self.load_checkpoint()
        else:
            (self.out / "metrics.jsonl").write_text("")
            if cfg.bc_epochs > 0:
                self._warm_start()
        (self.out / "config.json").write_text(json.dumps(cfg.to_dict(), indent=2))
        model = self.model
        _, callback = model._setup_learn(cfg.total_steps, reset_num_timesteps=not resume)
        callback.on_training_start(locals(), globals())
        self._callback = callback
        rollout = cfg.n_envs * self.round_steps(cfg)
        try:
            self._rounds(on_round, rollout)
        except BaseException:
            if self._eval_pool is not None:  # a stopped run leaves no evaluation envs
                if self._collector is not None:
                    self._collector.close()
                self._eval_pool.close()
                self._eval_pool = None
            raise
        return self.finish()

    def _rounds(self, on_round: Callable[[dict[str, Any]], None] | None, rollout: int) -> None:
        cfg, model = self.config, self.model
        callback = self._callback
        collector = self._collector
        if collector is not None:
            collector.start(model, self.round)
        with (self.out / "metrics.jsonl").open("a") as metrics_file:
            while model.num_timesteps < cfg.total_steps:
                t0 = time.perf_counter()
                if collector is None:
                    model.collect_rollouts(
                        model.env, callback, model.rollout_buffer, n_rollout_steps=cfg.ppo.n_steps
                    )
                    generated, env_rewards = self.venv.pop()
                    returns, successes = self.venv.pop_episodes()
                else:
                    more = model.num_timesteps + rollout < cfg.total_steps
                    got = collector.collect(more)
                    generated, env_rewards = got.transitions, got.env_rewards
                    returns, successes = got.episode_returns, got.episode_successes
                learned_mean = self._relabel(generated, env_rewards)
                model._update_current_progress_remaining(model.num_timesteps, cfg.total_steps)
                model.train()
                learner_metrics = self.learner.update(generated, self.log_pi)
                self.round += 1
                if self.online is not None:
                    learner_metrics.update(self.online.after_round(self.round, self._explore))
                line: dict[str, Any] = {
                    "round": self.round,
                    "steps": int(model.num_timesteps),
                    "learned_reward": learned_mean,
                    "train_env_return": float(np.mean(returns)) if returns else None,
                    "train_success": float(np.mean(successes)) if successes else None,
                    **learner_metrics,
                }
                self._end_round(line, t0, rollout, metrics_file, on_round)

    def _end_round(
        self,
        line: dict[str, Any],
        t0: float,
        rollout: int,
        metrics_file: Any,
        on_round: Callable[[dict[str, Any]], None] | None,
    ) -> None:
        """A round's end, whatever the learner: evaluation when due, timing, log line, checkpoint."""
        cfg = self.config
        if cfg.eval_every and self.round % cfg.eval_every == 0:
            line.update(self.evaluate(cfg.eval_episodes_during).summary())
            self._keep_if_best(line)
        self.elapsed += time.perf_counter() - t0
        line["time_s"] = round(self.elapsed, 3)
        line["fps"] = round(rollout / (time.perf_counter() - t0), 1)
        metrics_file.write(json.dumps(line) + "\n")
        metrics_file.flush()
        if cfg.checkpoint_every and self.round % cfg.checkpoint_every == 0:
            self.save_checkpoint()
        if on_round is not None:
            on_round(line)

    def finish(self) -> dict[str, Any]:
        """Final evaluation and artefacts."""
        cfg = self.config
        train_time = self.elapsed
        if self.online is not None:
            self.online.close()
        # eval_episodes 0: no final evaluation (a tuning trial never plays the final seeds)
        result = self.evaluate(cfg.eval_episodes, cfg.eval_first_seed) if cfg.eval_episodes > 0 else None
        if self._eval_pool is not None:
            self._eval_pool.close()
            self._eval_pool = None
        self.reward_net.save(str(self.out / "reward_net.pt"))
        self.model.save(self.out / "policy.zip")
        summary = {
            "algo": cfg.algo,
            "task": cfg.task,
            "seed": cfg.seed,
            "steps": int(self.model.num_timesteps),
            "rounds": self.round,
            "train_time_s": round(train_time, 3),
            "steps_per_s": round(self.model.num_timesteps / train_time, 1) if train_time > 0 else None,
            "collector": self.collector_kind,
            "learner": cfg.learner,
            **(
                result.summary()
                if result is not None
                else {"eval_return": None, "eval_return_std": None, "eval_success": None, "eval_episodes": 0}
            ),
            "eval_returns": result.returns if result is not None else [],
            "eval_seeds": {"first": cfg.eval_first_seed, "count": cfg.eval_episodes},
            "selection_seeds": {"first": cfg.selection_first_seed, "count": len(self.selection_seeds)},
            "demo_seeds": self.demo_seeds,
            "best_eval": self.best_eval,
            "num_demos": len(self.dataset.demos),
            "annotated_demos": sorted(self.labels),
            "annotated_selection": self.config.annotated_selection if self.labels else None,
            "annotated_choices": [c.to_dict() for c in self.annotated] if self.labels else None,
            "label_hash": label_set_hash(self.labels) if self.labels else None,
            "preference_pairs": len(self.preferences) if self.preferences else None,
            "preference_hash": preference_set_hash(self.preferences) if self.preferences else None,
            "code_version": code_version(),
        }
        (self.out / "summary.json").write_text(json.dumps(summary, indent=2))
        return summary


def make_trainer(config: TrainConfig, out: str | Path) -> Trainer:
    """The trainer for ``config.learner``: :class:`Trainer` (PPO) or ``phirl.offpolicy.SACTrainer``."""
    if config.learner == "sac":
        from phirl.offpolicy import SACTrainer

        return SACTrainer(config, out)
    return Trainer(config, out)


def train(
    config: TrainConfig,
    out: str | Path,
    resume: bool = False,
    on_round: Callable[[dict[str, Any]], None] | None = None,
) -> dict[str, Any]:
    """Build a :class:`Trainer`, run it and stop its env processes.

    See the module docstring for what lands in ``out``.
    """
    trainer = make_trainer(config, out)
    try:
        return trainer.run(resume=resume, on_round=on_round)
    finally:
        trainer.close()
