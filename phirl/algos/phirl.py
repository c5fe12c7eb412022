"""PHIRL: AIRL whose reward is aligned with progress labels (the paper's Algorithm 1).

With the hinge ``l(a, b) = max(0, m - sign(a) b)`` and labelled transitions ``(s_i -> s_j, dp)``:

1. temporal delta  ``L1 = mean l(dp, r)`` with ``r = g(s_j) - g(s_i)``;
2. magnitude       ``L2 = mean over pairs (k, l) of one demo of l(dp_k - dp_l, r_k - r_l)``;
3. potential       ``L3 = mean l(dp, F)`` with ``F = gamma h(s_j) - h(s_i)`` (Phi = h);
4. completion      ``L4 = sum over failed demos of max(0, R(d_f) - mean R(d_s))``, ``R(d)`` its total.

``L_align = l1 L1 + l2 L2 + l3 L3 + l4 L4`` with l1 = l2 = l3 = 1 and l4 = 1 / |D| by default.
Each round: AIRL's discriminator steps, then ``align_steps`` steps on ``L_align`` over a sample of
labelled demos.

Choices where the paper is ambiguous (see docs/ARCHITECTURE.md, "PHIRL as implemented"):

* A labelled transition is a pair of consecutive labelled frames, i.e. one segment
  (``granularity="segment"``, default): progress is only known at segment ends, so that is the
  transition it speaks about. ``granularity="step"`` instead uses every step inside a segment with
  the segment's progress change spread evenly over its steps (linear interpolation).
* ``R(d)`` is the sum of ``g`` over every frame of the demo (``completion_return="sum_g"``,
  default): the total a policy collects when ``g`` is its reward, so a failed demo must earn less in
  all than the successful ones. ``"increments"`` sums the labelled increments ``r`` instead, which
  telescopes to ``g(s_last) - g(s_first)`` and so says nothing of what is collected on the way.
  Measured (docs/BENCHMARKS.md, "Protocol decisions"; fast task, 5 paired seeds): ``sum_g`` 73.9 +-
  16.0 final return, 72% success, held-out AUC of a demo's total g for success vs failure 0.82;
  ``increments`` 65.7 +- 20.7, 47%, 0.80 (paired p = 0.20: not separated, a choice).
* ``|D|`` in ``l4 = 1/|D|`` is the size of the whole demo dataset, as written.
* sign(0) = 0, so a zero progress change contributes the constant ``m`` and no gradient.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from phirl.algos.airl import AIRL, AIRLConfig
from phirl.algos.base import LogPiFn
from phirl.common import streams
from phirl.common.types import Transitions
from phirl.labels.progress import DemoProgress
from phirl.rewards.net import RewardNet

# --------------------------------------------------------------------------------------------
# The four alignment terms, as pure functions of tensors (unit-tested against hand computation).
# --------------------------------------------------------------------------------------------


def hinge(a: torch.Tensor, b: torch.Tensor, margin: float) -> torch.Tensor:
    """``l(a, b) = max(0, m - sign(a) * b)`` elementwise."""
    return torch.relu(margin - torch.sign(a) * b)


def temporal_delta_loss(dp: torch.Tensor, dr: torch.Tensor, margin: float) -> torch.Tensor:
    """``mean l(dp, r)``: reward increments take the sign of the progress change."""
    return hinge(dp, dr, margin).mean() if dp.numel() else dp.new_zeros(())


def magnitude_loss(
    dp: torch.Tensor, dr: torch.Tensor, pair_a: torch.Tensor, pair_b: torch.Tensor, margin: float
) -> torch.Tensor:
    """``mean l(dp_a - dp_b, r_a - r_b)`` over the given (same-demo) transition pairs."""
    if pair_a.numel() == 0:
        return dp.new_zeros(())
    return hinge(dp[pair_a] - dp[pair_b], dr[pair_a] - dr[pair_b], margin).mean()


def potential_loss(dp: torch.Tensor, shaping: torch.Tensor, margin: float) -> torch.Tensor:
    """``mean l(dp, F)`` with ``F = gamma Phi(s') - Phi(s)``: potential rises with progress."""
    return hinge(dp, shaping, margin).mean() if dp.numel() else dp.new_zeros(())


def completion_loss(returns: torch.Tensor, failed: torch.Tensor) -> torch.Tensor:
    """``sum over failed d of max(0, R(d) - mean over successful d of R(d))``.

    Zero when there are no failed or no successful demos.
    """
    failed = failed.bool()
    if not failed.any() or failed.all():
        return returns.new_zeros(())
    return torch.relu(returns[failed] - returns[~failed].mean()).sum()


def same_demo_pairs(trans_demo: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """All index pairs ``a < b`` of transitions that belong to the same demo."""
    pa, pb = [], []
    for d in np.unique(trans_demo):
        idx = np.flatnonzero(trans_demo == d)
        a, b = np.triu_indices(len(idx), k=1)
        pa.append(idx[a])
        pb.append(idx[b])
    if not pa:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    return np.concatenate(pa).astype(np.int64), np.concatenate(pb).astype(np.int64)


# --------------------------------------------------------------------------------------------
# Labelled demos as tensors
# --------------------------------------------------------------------------------------------


@dataclass
class AlignmentSet:
    """Annotated demos flattened into index arrays the losses can gather from.

    ``obs`` holds every frame of every annotated demo; transitions and frames refer to rows of it.
    """

    obs: torch.Tensor
    frame_demo: torch.Tensor
    trans_i: torch.Tensor
    trans_j: torch.Tensor
    dp: torch.Tensor
    trans_demo: torch.Tensor
    failed: torch.Tensor
    demo_names: list[str]

    @property
    def num_demos(self) -> int:
        """How many annotated demos."""
        return len(self.demo_names)

    @classmethod
    def build(
        cls,
        frames: Mapping[str, np.ndarray],
        labels: Mapping[str, DemoProgress],
        granularity: str = "segment",
        fail_threshold: float = 90.0,
    ) -> AlignmentSet:
        """Build from per-demo frame observations ``(N + 1, obs_dim)`` and their progress labels.

        A demo is failed when its final labelled progress is below ``fail_threshold``.
        """
        if granularity not in ("segment", "step"):
            raise ValueError(f"granularity must be 'segment' or 'step', got {granularity!r}")
        names = [n for n in labels if n in frames]
        missing = [n for n in labels if n not in frames]
        if missing:
            raise ValueError(f"labels name demos that are not in the dataset: {missing[:5]}")
        obs_parts, frame_demo, ti, tj, dps, tdemo, failed = [], [], [], [], [], [], []
        offset = 0
        for d, name in enumerate(names):
            obs = frames[name]
            bf, bp = labels[name].boundaries()
            if len(bf) and bf.max() >= len(obs):
                raise ValueError(
                    f"{name}: labels reach frame {int(bf.max())} but the demo has {len(obs)} frames"
                )
            for k in range(len(bf) - 1):
                a, b, dp = int(bf[k]), int(bf[k + 1]), float(bp[k + 1] - bp[k])
                if b <= a:
                    continue
                if granularity == "segment":
                    ti.append(offset + a)
                    tj.append(offset + b)
                    dps.append(dp)
                    tdemo.append(d)
                else:
                    steps = np.arange(a, b)
                    ti.extend(offset + steps)
                    tj.extend(offset + steps + 1)
                    dps.extend([dp / (b - a)] * len(steps))
                    tdemo.extend([d] * len(steps))
            obs_parts.append(obs)
            frame_demo.extend([d] * len(obs))
            failed.append(labels[name].final_progress < fail_threshold)
            offset += len(obs)
        if not names:
            raise ValueError("no annotated demo is in the dataset")

        def t(x: Sequence[Any], dtype: torch.dtype) -> torch.Tensor:
            return torch.as_tensor(np.asarray(x), dtype=dtype)

        return cls(
            obs=torch.as_tensor(np.concatenate(obs_parts), dtype=torch.float32),
            frame_demo=t(frame_demo, torch.long),
            trans_i=t(ti, torch.long),
            trans_j=t(tj, torch.long),
            dp=t(dps, torch.float32),
            trans_demo=t(tdemo, torch.long),
            failed=t(failed, torch.bool),
            demo_names=names,
        )


@dataclass
class AlignmentConfig:
    """PHIRL's alignment hyperparameters; set a lambda to 0 to ablate its term."""

    #: Hinge margin m, in reward units (or, with ``margin_relative``, as a fraction of g's span).
    margin: float = 0.1
    #: Read ``margin`` as a fraction of the span of ``g`` over the sampled demos' frames (max - min,
    #: no gradient through it), so the margin keeps its meaning while g's scale drifts; False: the
    #: paper's absolute margin (docs/ARCHITECTURE.md, "PHIRL as implemented").
    margin_relative: bool = False
    #: Weight of the temporal-delta term (lambda1).
    lambda_delta: float = 1.0
    #: Weight of the magnitude term (lambda2).
    lambda_magnitude: float = 1.0
    #: Weight of the potential term (lambda3).
    lambda_potential: float = 1.0
    #: Weight of the completion term (lambda4); None means 1 / |D| (|D| = demos in the dataset).
    lambda_completion: float | None = None
    #: Final progress below which an annotated demo counts as failed.
    fail_threshold: float = 90.0
    #: "segment" (consecutive labelled frames) or "step" (interpolated per-step progress).
    granularity: str = "segment"
    #: "sum_g" (sum of g over the demo's frames, what a policy on g collects) or "increments"
    #: (sum of the labelled increments of g, which telescopes to g(last) - g(first)).
    completion_return: str = "sum_g"
    #: Alignment gradient steps per round, after the discriminator steps.
    align_steps: int = 4
    #: Annotated demos sampled per alignment step (all of them when fewer).
    align_batch_demos: int = 32
    #: Adam learning rate of the alignment steps.
    align_lr: float = 3e-4


class ProgressAlignment:
    """Computes ``L_align`` for a reward net over (a sample of) an :class:`AlignmentSet`."""

    def __init__(self, data: AlignmentSet, config: AlignmentConfig, num_dataset_demos: int) -> None:
        if config.completion_return not in ("increments", "sum_g"):
            raise ValueError("completion_return must be 'increments' or 'sum_g'")
        self.data = data
        self.config = config
        self.lambda_completion = (
            1.0 / max(1, num_dataset_demos) if config.lambda_completion is None else config.lambda_completion
        )
        pa, pb = same_demo_pairs(data.trans_demo.numpy())
        self.pair_a = torch.as_tensor(pa)
        self.pair_b = torch.as_tensor(pb)

    def loss(
        self, net: RewardNet, demos: torch.Tensor | None = None
    ) -> tuple[torch.Tensor, dict[str, float]]:
        """``L_align`` (a scalar with gradient) and each term's value, over ``demos`` (default all)."""
        d, c = self.data, self.config
        if demos is None:
            t_mask = torch.ones_like(d.trans_demo, dtype=torch.bool)
            p_mask = torch.ones_like(self.pair_a, dtype=torch.bool)
            demo_mask = torch.ones(d.num_demos, dtype=torch.bool)
        else:
            demo_mask = torch.zeros(d.num_demos, dtype=torch.bool)
            demo_mask[demos] = True
            t_mask = demo_mask[d.trans_demo]
            p_mask = t_mask[self.pair_a]
        g = net.g(d.obs)
        h = net.h(d.obs)
        dr = g[d.trans_j] - g[d.trans_i]
        shaping = net.gamma * h[d.trans_j] - h[d.trans_i]
        margin = c.margin
        if c.margin_relative:
            span = g.detach()[demo_mask[d.frame_demo]]
            margin = c.margin * float(span.max() - span.min()) if span.numel() else 0.0
        # Keep pair indices global (they index dr), restricted to the sampled demos.
        l_delta = temporal_delta_loss(d.dp[t_mask], dr[t_mask], margin)
        l_mag = magnitude_loss(d.dp, dr, self.pair_a[p_mask], self.pair_b[p_mask], margin)
        l_pot = potential_loss(d.dp[t_mask], shaping[t_mask], margin)
        if c.completion_return == "increments":
            returns = torch.zeros(d.num_demos).index_add(0, d.trans_demo, dr)
        else:
            returns = torch.zeros(d.num_demos).index_add(0, d.frame_demo, g)
        l_comp = completion_loss(returns[demo_mask], d.failed[demo_mask])
        total = (
            c.lambda_delta * l_delta
            + c.lambda_magnitude * l_mag
            + c.lambda_potential * l_pot
            + self.lambda_completion * l_comp
        )
        terms = {
            "align_loss": total.item(),
            "align_delta": l_delta.item(),
            "align_magnitude": l_mag.item(),
            "align_potential": l_pot.item(),
            "align_completion": l_comp.item(),
            "align_margin": float(margin),
        }
        return total, terms


class PHIRL(AIRL):
    """AIRL plus progress alignment after each round's discriminator steps (Algorithm 1)."""

    def __init__(
        self,
        reward_net: RewardNet,
        expert: Transitions,
        config: AIRLConfig,
        alignment: ProgressAlignment,
        seed: int = 0,
    ) -> None:
        super().__init__(reward_net, expert, config, seed=seed)
        self.alignment = alignment
        self.align_opt = torch.optim.Adam(reward_net.parameters(), lr=alignment.config.align_lr)
        # Its own stream: the discriminator's batches are then AIRL's with the same seed (paired runs).
        self.align_rng = streams.stream(seed, streams.ALIGN)

    def align_step(self) -> dict[str, float]:
        """One gradient step on ``L_align`` over a random sample of annotated demos."""
        n = self.alignment.data.num_demos
        k = min(n, self.alignment.config.align_batch_demos)
        demos = torch.as_tensor(self.align_rng.choice(n, size=k, replace=False))
        loss, terms = self.alignment.loss(self.reward_net, demos)
        self.align_opt.zero_grad()
        loss.backward()
        self.align_opt.step()
        return terms

    def update(self, generated: Transitions, log_pi_fn: LogPiFn) -> dict[str, float]:
        """AIRL's discriminator steps, then ``align_steps`` alignment steps."""
        metrics = super().update(generated, log_pi_fn)
        steps = [self.align_step() for _ in range(self.alignment.config.align_steps)]
        if steps:
            metrics.update({k: float(np.mean([s[k] for s in steps])) for k in steps[0]})
        return metrics

    def state_dict(self) -> dict[str, Any]:
        """AIRL's state plus the alignment optimiser and sampling RNG."""
        return {
            **super().state_dict(),
            "align_opt": self.align_opt.state_dict(),
            "align_rng": self.align_rng.bit_generator.state,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore from :meth:`state_dict`."""
        super().load_state_dict(state)
        self.align_opt.load_state_dict(state["align_opt"])
        if "align_rng" in state:
            self.align_rng.bit_generator.state = state["align_rng"]
