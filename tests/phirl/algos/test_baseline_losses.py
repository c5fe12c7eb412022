"""The baselines' losses against hand-computed values, and their data plumbing."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from phirl.algos.env_reward import EnvReward
from phirl.algos.preference import (
    PreferenceSet,
    preference_loss,
    preference_probability,
)
from phirl.algos.rank2reward import (
    Rank2Reward,
    Rank2RewardConfig,
    anchor_loss,
    rank2reward_reward,
    ranking_loss,
)
from phirl.common.types import Transitions
from phirl.labels.preferences import PreferenceLabel, SegmentRef
from phirl.rewards.net import RewardNet


def _sigmoid(x: float) -> float:
    return 1.0 / (1.0 + math.exp(-x))


def test_preference_probability_and_loss_by_hand() -> None:
    r_left = torch.tensor([2.0, 0.0, 1.0])
    r_right = torch.tensor([0.0, 1.0, 1.0])
    p = preference_probability(r_left, r_right, assumed_error=0.1)
    expected = [0.05 + 0.9 * _sigmoid(2.0), 0.05 + 0.9 * _sigmoid(-1.0), 0.05 + 0.9 * 0.5]
    np.testing.assert_allclose(p.numpy(), expected, rtol=1e-6)
    # targets: left, right, equal
    target = torch.tensor([1.0, 0.0, 0.5])
    by_hand = (
        -(
            math.log(expected[0])
            + math.log(1 - expected[1])
            + 0.5 * math.log(expected[2])
            + 0.5 * math.log(1 - expected[2])
        )
        / 3
    )
    assert preference_loss(r_left, r_right, target, 0.1).item() == pytest.approx(by_hand, rel=1e-6)
    # without the random-answer term it is Bradley-Terry's plain log-likelihood
    assert preference_loss(torch.tensor([1.0]), torch.tensor([0.0]), torch.tensor([1.0]), 0.0).item() == (
        pytest.approx(math.log(1 + math.exp(-1.0)), rel=1e-6)
    )
    assert preference_loss(torch.zeros(0), torch.zeros(0), torch.zeros(0), 0.1).item() == 0.0


def _linear_net(weights: list[float]) -> RewardNet:
    """A reward net whose g(s) = w . s exactly (no hidden layer, unit normalisation)."""
    net = RewardNet(len(weights), gamma=0.99, hidden=())
    with torch.no_grad():
        net.g_net[0].weight.copy_(torch.tensor([weights]))
        net.g_net[0].bias.zero_()
    return net


def test_segment_returns_sum_g_over_the_frames_a_segment_reaches() -> None:
    frames = {"a": np.arange(6, dtype=np.float32).reshape(6, 1), "b": np.full((4, 1), 10.0, np.float32)}
    net = _linear_net([1.0])  # g(s) = s
    labels = [
        PreferenceLabel(SegmentRef("a", 0, 2), SegmentRef("b", 1, 3), "right"),  # 1+2 = 3 vs 20
        PreferenceLabel(SegmentRef("a", 2, 5), SegmentRef("a", 0, 2), "left"),  # 3+4+5 = 12 vs 3
        PreferenceLabel(SegmentRef("a", 0, 1), SegmentRef("b", 0, 1), "skip"),  # dropped
        PreferenceLabel(SegmentRef("b", 0, 1), SegmentRef("a", 4, 5), "equal"),  # 10 vs 5
    ]
    prefs = PreferenceSet.build(frames, labels)
    assert prefs.num_pairs == 3
    returns = prefs.segment_returns(net)
    assert returns[prefs.left].tolist() == [3.0, 12.0, 10.0]
    assert returns[prefs.right].tolist() == [20.0, 3.0, 5.0]
    assert prefs.target.tolist() == [0.0, 1.0, 0.5]
    assert prefs.accuracy(net, "sum") == 1.0  # both strict judgements agree with g's sums
    p = [0.05 + 0.9 * _sigmoid(3 - 20), 0.05 + 0.9 * _sigmoid(12 - 3), 0.05 + 0.9 * _sigmoid(10 - 5)]
    by_hand = -(math.log(1 - p[0]) + math.log(p[1]) + 0.5 * math.log(p[2]) + 0.5 * math.log(1 - p[2])) / 3
    assert prefs.loss(net, torch.arange(3), 0.1, "sum").item() == pytest.approx(by_hand, rel=1e-5)
    # the default score: what g gained over the segment, g(end) - g(start)
    inc = prefs.segment_scores(net)
    assert inc[prefs.left].tolist() == [2.0, 3.0, 0.0]  # a 0->2, a 2->5, b 0->1
    assert inc[prefs.right].tolist() == [0.0, 2.0, 1.0]  # b 1->3, a 0->2, a 4->5
    assert prefs.accuracy(net) == 0.5  # "right" for a's +2 against b's 0 disagrees; "left" agrees
    q = [0.05 + 0.9 * _sigmoid(2 - 0), 0.05 + 0.9 * _sigmoid(3 - 2), 0.05 + 0.9 * _sigmoid(0 - 1)]
    by_hand = -(math.log(1 - q[0]) + math.log(q[1]) + 0.5 * math.log(q[2]) + 0.5 * math.log(1 - q[2])) / 3
    assert prefs.loss(net, torch.arange(3), 0.1).item() == pytest.approx(by_hand, rel=1e-5)
    with pytest.raises(ValueError, match="not in the dataset"):
        PreferenceSet.build(frames, [PreferenceLabel(SegmentRef("z", 0, 1), SegmentRef("a", 0, 1), "left")])
    with pytest.raises(ValueError, match="outside its 4 frames"):
        PreferenceSet.build(frames, [PreferenceLabel(SegmentRef("b", 0, 4), SegmentRef("a", 0, 1), "left")])


def test_ranking_anchor_and_reward_by_hand() -> None:
    loss = ranking_loss(torch.tensor([0.0, 1.0]), torch.tensor([1.0, 0.0]))
    assert loss.item() == pytest.approx(
        (math.log(1 + math.exp(-1)) + math.log(1 + math.exp(1))) / 2, rel=1e-6
    )
    assert anchor_loss(torch.tensor([0.0]), torch.tensor([0.0])).item() == pytest.approx(
        math.log(2), rel=1e-6
    )
    # p = sigmoid(u): anchors push first-frame p to 0 and last-frame p to 1
    assert anchor_loss(torch.tensor([-20.0]), torch.tensor([20.0])).item() < 1e-8
    got = rank2reward_reward(torch.tensor([0.0, 2.0]), torch.tensor([1.0, -1.0]), alpha=0.5)
    np.testing.assert_allclose(got.numpy(), [math.log(0.5) + 0.5, math.log(_sigmoid(2.0)) - 0.5], rtol=1e-6)


def test_rank2reward_pairs_are_ordered_frames_of_one_demo() -> None:
    # frame value = 100 * demo + t, so a pair's demo and order can be read off
    frames = {
        f"d{k}": (100.0 * k + np.arange(n, dtype=np.float32)).reshape(n, 1) for k, n in [(0, 5), (1, 9)]
    }
    learner = Rank2Reward(RewardNet(1, 0.99), frames, Rank2RewardConfig(), seed=0)
    early, late = learner._pairs(2000)
    assert bool(((early // 100) == (late // 100)).all())  # same demo
    assert bool((early < late).all())  # strictly earlier
    assert set((early // 100).ravel().tolist()) == {0.0, 1.0}
    assert learner.reward(torch.tensor([[0.0], [108.0]])).shape == (2,)


def test_env_reward_hands_ppo_the_env_s_rewards() -> None:
    batch = Transitions(
        np.zeros((3, 2)), np.zeros((3, 1)), np.zeros((3, 2)), np.zeros(3), np.array([1.0, -2.0, 0.5])
    )
    learner = EnvReward(RewardNet(2, 0.99))
    assert learner.policy_reward(batch, np.zeros(3)).tolist() == [1.0, -2.0, 0.5]
    assert learner.update(batch, lambda o, a: torch.zeros(len(o))) == {}
    assert batch.take(np.array([2, 0])).env_rewards.tolist() == [0.5, 1.0]
    with pytest.raises(ValueError, match="env rewards"):
        learner.policy_reward(
            Transitions(batch.obs, batch.acts, batch.next_obs, batch.terminated), np.zeros(3)
        )
