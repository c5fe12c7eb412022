"""Reward learning from segment preferences: the Pref and AIRL+Pref baselines.

**Pref** (Christiano et al., 2017, "Deep reinforcement learning from human preferences"): a reward
``r(s)`` (the reward net's ``g``) is fit to pairwise judgements of segments with the
Bradley-Terry model over a score ``R(sigma)`` of each segment::

    P(left > right) = e / 2 + (1 - e) * sigmoid(R(left) - R(right))

The model must be able to represent its judge. Our annotators (the app's preference mode, and the
simulated judge in ``phirl.labels.preferences``) answer "which segment made more progress", a
judgement of the progress *change* over the segment, so the default score is the change of ``g``
over it, ``R = g(s_end) - g(s_start)`` (``segment_score="increment"``), the same quantity PHIRL's
temporal-delta term aligns. Christiano et al.'s ``R = sum of r over the states the segment reaches``
(``"sum"``) fits a judge of summed reward; against a progress-change judge it cannot fit
(``bench/pref_consistency.py``, fast task, 240/60 pairs of 36 MH demos, 5 initialisations:
0.62-0.69 held-out pair accuracy and Spearman 0.09-0.19 with true progress on demos from disjoint
scenes, against 0.83 and 0.80-0.87 for the increment; docs/BENCHMARKS.md, "Protocol decisions")
since a sum of a state-only quantity grows with where the segment sits and how long it is, not
with what it achieved.

where ``e`` (``assumed_error``, 0.1 as in the paper) is the chance the judge answered at random.
The loss is the cross-entropy with target 1 (``left``), 0 (``right``) or 1/2 (``equal``);
``skip`` answers are dropped. PPO trains on ``r(s')``; no demonstrations are used as expert data.

Deviations from the paper: the pairs are the labelled segments of the dataset's demos (what an
annotator sees in the app's preference mode), collected before training, not queries chosen from
the agent's own rollouts by ensemble disagreement; one reward net, not an ensemble; the reward is
a function of the state, as PHIRL's ``g`` is.

**AIRL+Pref** (after Palan et al., 2019, "Learning reward functions by integrating human
demonstrations and preferences"): AIRL's discriminator steps on the demos, then ``pref_steps``
steps of ``pref_weight`` x the same preference loss on ``g``, as PHIRL adds its alignment terms.
Deviation: Palan et al. update a Bayesian posterior over a linear reward from demos and actively
chosen queries; here the demonstration part is AIRL and the queries are the collected pairs.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from torch.nn import functional as F  # noqa: N812

from phirl.algos.airl import AIRL, AIRLConfig
from phirl.algos.base import LogPiFn
from phirl.common import streams
from phirl.common.types import Transitions
from phirl.labels.preferences import PreferenceLabel
from phirl.rewards.net import RewardNet

#: Target probability that ``left`` is preferred, by answer (``skip`` is not used).
TARGETS = {"left": 1.0, "right": 0.0, "equal": 0.5}


def preference_probability(r_left: torch.Tensor, r_right: torch.Tensor, assumed_error: float) -> torch.Tensor:
    """``e / 2 + (1 - e) sigmoid(R_left - R_right)``: the judge prefers left (Bradley-Terry)."""
    return 0.5 * assumed_error + (1.0 - assumed_error) * torch.sigmoid(r_left - r_right)


def preference_loss(
    r_left: torch.Tensor, r_right: torch.Tensor, target: torch.Tensor, assumed_error: float
) -> torch.Tensor:
    """Mean cross-entropy of the judgements ``target`` (1 left, 0 right, 0.5 equal)."""
    if r_left.numel() == 0:
        return r_left.new_zeros(())
    p = preference_probability(r_left, r_right, assumed_error)
    return F.binary_cross_entropy(p, target)


@dataclass
class PrefConfig:
    """Preference learning's hyperparameters (Pref's and AIRL+Pref's preference term)."""

    #: Adam learning rate of the preference steps.
    lr: float = 3e-4
    #: Preference gradient steps per round.
    pref_steps: int = 4
    #: Pairs per preference step (all of them when fewer).
    batch_pairs: int = 64
    #: Chance the judge answered at random, in the Bradley-Terry likelihood (Christiano et al.: 0.1).
    assumed_error: float = 0.1
    #: Weight of the preference loss (AIRL+Pref; Pref's only loss is unweighted).
    pref_weight: float = 1.0
    #: A segment's score in the Bradley-Terry model: "increment" (``g(end) - g(start)``, matching a
    #: judge of progress made) or "sum" (sum of ``g`` over the frames it reaches, Christiano et al.'s
    #: form for a judge of summed reward).
    segment_score: str = "increment"


@dataclass
class PreferenceSet:
    """Judged segment pairs as tensors: each segment's frames, and their segment ids."""

    #: Frames reached by every segment, concatenated.
    obs: torch.Tensor
    #: Segment id of each frame in ``obs``.
    segment: torch.Tensor
    #: Per pair: the left and right segment ids and the target probability that left is preferred.
    left: torch.Tensor
    right: torch.Tensor
    target: torch.Tensor
    #: Per segment: the frame it starts at and the frame it ends at.
    start_obs: torch.Tensor | None = None
    end_obs: torch.Tensor | None = None

    @property
    def num_pairs(self) -> int:
        """Usable pairs (``skip`` answers are not kept)."""
        return int(self.left.numel())

    @classmethod
    def build(cls, frames: Mapping[str, np.ndarray], labels: Sequence[PreferenceLabel]) -> PreferenceSet:
        """From per-demo frame observations ``(N + 1, obs_dim)`` and judged pairs.

        A segment ``start..end`` reaches frames ``start + 1..end``. Raises ``ValueError`` for a pair
        naming a demo that is not in ``frames`` or frames past a demo's end.
        """
        index: dict[tuple[str, int, int], int] = {}
        parts: list[np.ndarray] = []
        seg_ids: list[np.ndarray] = []
        starts: list[np.ndarray] = []
        ends: list[np.ndarray] = []
        left, right, target = [], [], []

        def segment_id(ref: Any) -> int:
            key = (ref.demo, ref.start_step, ref.end_step)
            if key not in index:
                if ref.demo not in frames:
                    raise ValueError(f"a preference names demo {ref.demo!r}, which is not in the dataset")
                obs = frames[ref.demo]
                if ref.end_step >= len(obs) or ref.start_step < 0 or ref.end_step <= ref.start_step:
                    span = f"{ref.start_step}-{ref.end_step}"
                    raise ValueError(f"{ref.demo}: segment {span} is outside its {len(obs)} frames")
                index[key] = len(index)
                parts.append(obs[ref.start_step + 1 : ref.end_step + 1])
                starts.append(obs[ref.start_step])
                ends.append(obs[ref.end_step])
                seg_ids.append(np.full(ref.end_step - ref.start_step, index[key]))
            return index[key]

        for lab in labels:
            if lab.label not in TARGETS:
                continue
            left.append(segment_id(lab.left))
            right.append(segment_id(lab.right))
            target.append(TARGETS[lab.label])
        dim = next(iter(frames.values())).shape[1] if frames else 0

        def stack(rows: list[np.ndarray]) -> torch.Tensor:
            return torch.as_tensor(np.stack(rows) if rows else np.zeros((0, dim)), dtype=torch.float32)

        return cls(
            torch.as_tensor(np.concatenate(parts) if parts else np.zeros((0, dim)), dtype=torch.float32),
            torch.as_tensor(np.concatenate(seg_ids) if seg_ids else np.zeros(0), dtype=torch.int64),
            torch.as_tensor(left, dtype=torch.int64),
            torch.as_tensor(right, dtype=torch.int64),
            torch.as_tensor(target, dtype=torch.float32),
            stack(starts),
            stack(ends),
        )

    def segment_returns(self, reward_net: RewardNet) -> torch.Tensor:
        """Christiano et al.'s ``R`` of every segment: the sum of ``g`` over the frames it reaches."""
        g = reward_net.g(self.obs)
        num = int(self.segment.max()) + 1 if self.segment.numel() else 0
        return torch.zeros(num, dtype=g.dtype).index_add(0, self.segment, g)

    def segment_increments(self, reward_net: RewardNet) -> torch.Tensor:
        """``g(end) - g(start)`` of every segment: the progress it made, in the reward's units."""
        if self.start_obs is None or self.end_obs is None:
            raise ValueError("this PreferenceSet was built without segment start and end frames")
        return reward_net.g(self.end_obs) - reward_net.g(self.start_obs)

    def segment_scores(self, reward_net: RewardNet, score: str = "increment") -> torch.Tensor:
        """Every segment's score for the Bradley-Terry model: ``"increment"`` or ``"sum"``."""
        if score == "increment":
            return self.segment_increments(reward_net)
        if score == "sum":
            return self.segment_returns(reward_net)
        raise ValueError(f"segment_score must be 'increment' or 'sum', got {score!r}")

    def loss(
        self, reward_net: RewardNet, pairs: torch.Tensor, assumed_error: float, score: str = "increment"
    ) -> torch.Tensor:
        """The preference loss over the pairs at indices ``pairs``."""
        returns = self.segment_scores(reward_net, score)
        return preference_loss(
            returns[self.left[pairs]], returns[self.right[pairs]], self.target[pairs], assumed_error
        )

    def accuracy(self, reward_net: RewardNet, score: str = "increment") -> float:
        """Share of strict (left/right) judgements the reward agrees with."""
        with torch.no_grad():
            returns = self.segment_scores(reward_net, score)
        strict = self.target != 0.5
        if not bool(strict.any()):
            return float("nan")
        says_left = returns[self.left] > returns[self.right]
        return float((says_left == (self.target > 0.5))[strict].float().mean())


class _PreferenceSteps:
    """The preference optimiser and its steps, shared by Pref and AIRL+Pref."""

    def __init__(
        self, reward_net: RewardNet, prefs: PreferenceSet, config: PrefConfig, rng: np.random.Generator
    ):
        if config.segment_score not in ("increment", "sum"):
            raise ValueError(f"segment_score must be 'increment' or 'sum', got {config.segment_score!r}")
        if prefs.num_pairs == 0:
            raise ValueError("preference learning needs at least one left/right/equal judgement")
        self.reward_net, self.prefs, self.config, self.rng = reward_net, prefs, config, rng
        self.opt = torch.optim.Adam(reward_net.g_net.parameters(), lr=config.lr)

    def step(self, weight: float = 1.0) -> float:
        n = self.prefs.num_pairs
        pairs = torch.as_tensor(self.rng.choice(n, size=min(n, self.config.batch_pairs), replace=False))
        loss = self.prefs.loss(self.reward_net, pairs, self.config.assumed_error, self.config.segment_score)
        self.opt.zero_grad()
        (weight * loss).backward()
        self.opt.step()
        return float(loss.item())

    def run(self, weight: float = 1.0) -> dict[str, float]:
        losses = [self.step(weight) for _ in range(self.config.pref_steps)]
        out = {"pref_loss": float(np.mean(losses))} if losses else {}
        out["pref_accuracy"] = self.prefs.accuracy(self.reward_net, self.config.segment_score)
        return out


class Pref:
    """Christiano et al.'s preference-based reward (module docstring); PPO trains on ``g(s')``."""

    def __init__(
        self, reward_net: RewardNet, prefs: PreferenceSet, config: PrefConfig, seed: int = 0
    ) -> None:
        self.reward_net = reward_net
        self.config = config
        self.rng = streams.stream(seed, streams.PREF)
        self.steps = _PreferenceSteps(reward_net, prefs, config, self.rng)

    #: The reward is the net's alone; the policy's log-probabilities are never read.
    reward_uses_log_pi = False

    def policy_reward(self, batch: Transitions, log_pi: np.ndarray) -> np.ndarray:
        """``g`` of the state each transition reaches."""
        with torch.no_grad():
            return (
                self.reward_net.g(torch.as_tensor(batch.next_obs, dtype=torch.float32))
                .numpy()
                .astype(np.float64)
            )

    def update(self, generated: Transitions, log_pi_fn: LogPiFn) -> dict[str, float]:
        """``pref_steps`` preference steps (the rollout itself is not used)."""
        return self.steps.run()

    def state_dict(self) -> dict[str, Any]:
        """Reward net, optimiser and sampling RNG."""
        return {
            "reward_net": self.reward_net.state_dict(),
            "pref_opt": self.steps.opt.state_dict(),
            "rng": self.rng.bit_generator.state,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore from :meth:`state_dict`."""
        self.reward_net.load_state_dict(state["reward_net"])
        self.steps.opt.load_state_dict(state["pref_opt"])
        self.rng.bit_generator.state = state["rng"]


class AIRLPref(AIRL):
    """AIRL plus a preference cross-entropy term on ``g`` after each round's discriminator steps."""

    def __init__(
        self,
        reward_net: RewardNet,
        expert: Transitions,
        config: AIRLConfig,
        prefs: PreferenceSet,
        pref_config: PrefConfig,
        seed: int = 0,
    ) -> None:
        super().__init__(reward_net, expert, config, seed=seed)
        self.pref_config = pref_config
        # Its own stream, so the discriminator's batches are AIRL's with the same seed (paired runs).
        self.pref_rng = streams.stream(seed, streams.PREF)
        self.pref = _PreferenceSteps(reward_net, prefs, pref_config, self.pref_rng)

    def update(self, generated: Transitions, log_pi_fn: LogPiFn) -> dict[str, float]:
        """AIRL's discriminator steps, then the weighted preference steps."""
        metrics = super().update(generated, log_pi_fn)
        metrics.update(self.pref.run(self.pref_config.pref_weight))
        return metrics

    def state_dict(self) -> dict[str, Any]:
        """AIRL's state plus the preference optimiser and sampling RNG."""
        return {
            **super().state_dict(),
            "pref_opt": self.pref.opt.state_dict(),
            "pref_rng": self.pref_rng.bit_generator.state,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore from :meth:`state_dict`."""
        super().load_state_dict(state)
        self.pref.opt.load_state_dict(state["pref_opt"])
        if "pref_rng" in state:
            self.pref_rng.bit_generator.state = state["pref_rng"]
