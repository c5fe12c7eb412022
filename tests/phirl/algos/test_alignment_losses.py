"""Each PHIRL alignment term against values computed by hand on tiny tensors."""

import numpy as np
import pytest
import torch

from phirl.algos.phirl import (
    AlignmentConfig,
    AlignmentSet,
    ProgressAlignment,
    completion_loss,
    hinge,
    magnitude_loss,
    potential_loss,
    same_demo_pairs,
    temporal_delta_loss,
)
from phirl.labels.progress import DemoProgress, Segment
from phirl.rewards.net import RewardNet


def t(*xs: float) -> torch.Tensor:
    return torch.tensor(xs, dtype=torch.float32)


def test_hinge_elementwise_with_sign_zero_and_margin() -> None:
    # a > 0: max(0, m - b); a < 0: max(0, m + b); a == 0: sign 0 -> max(0, m) = m
    out = hinge(t(2.0, -3.0, 0.0, 5.0), t(0.3, 0.3, -7.0, 2.0), margin=0.5)
    assert torch.allclose(out, t(0.2, 0.8, 0.5, 0.0))


def test_hinge_margin_zero_only_penalises_wrong_signs() -> None:
    out = hinge(t(1.0, 1.0, -1.0, 0.0), t(0.1, -0.4, -0.2, 3.0), margin=0.0)
    assert torch.allclose(out, t(0.0, 0.4, 0.0, 0.0))


def test_temporal_delta_is_mean_hinge() -> None:
    # dp = [10, -5, 0], r = [0.05, 0.2, 1.0], m = 0.1 -> [0.05, 0.3, 0.1] -> mean 0.15
    loss = temporal_delta_loss(t(10.0, -5.0, 0.0), t(0.05, 0.2, 1.0), margin=0.1)
    assert loss.item() == pytest.approx(0.15, abs=1e-6)


def test_temporal_delta_of_nothing_is_zero() -> None:
    assert temporal_delta_loss(t(), t(), 0.1).item() == 0.0


def test_magnitude_uses_only_given_pairs() -> None:
    dp = t(10.0, 2.0, 5.0)
    dr = t(0.3, 0.5, 0.0)
    # pair (0,1): l(8, -0.2) = 1 + 0.2 = 1.2 ; pair (0,2): l(5, 0.3) = 0.7 -> mean 0.95 (m = 1)
    loss = magnitude_loss(dp, dr, torch.tensor([0, 0]), torch.tensor([1, 2]), margin=1.0)
    assert loss.item() == pytest.approx(0.95, abs=1e-6)


def test_magnitude_equal_progress_changes_contribute_the_margin() -> None:
    loss = magnitude_loss(t(3.0, 3.0), t(0.0, 9.0), torch.tensor([0]), torch.tensor([1]), margin=0.25)
    assert loss.item() == pytest.approx(0.25)


def test_same_demo_pairs_never_cross_demos() -> None:
    pa, pb = same_demo_pairs(np.array([0, 0, 1, 0, 1]))
    pairs = set(zip(pa.tolist(), pb.tolist(), strict=True))
    assert pairs == {(0, 1), (0, 3), (1, 3), (2, 4)}


def test_potential_is_mean_hinge_of_shaping() -> None:
    # F = [-0.2, 0.4]; dp = [1, -1]; m = 0.1 -> [0.3, 0.5] -> 0.4
    assert potential_loss(t(1.0, -1.0), t(-0.2, 0.4), 0.1).item() == pytest.approx(0.4, abs=1e-6)


def test_completion_sums_failed_excess_over_mean_success() -> None:
    returns = t(1.0, 3.0, 4.0, 0.5, 2.5)
    failed = torch.tensor([False, False, True, True, True])
    # mean success = 2; failed: 4 -> 2, 0.5 -> 0, 2.5 -> 0.5 ; sum 2.5
    assert completion_loss(returns, failed).item() == pytest.approx(2.5)


def test_completion_without_failed_or_successful_demos_is_zero() -> None:
    assert completion_loss(t(1.0, 2.0), torch.tensor([False, False])).item() == 0.0
    assert completion_loss(t(1.0, 2.0), torch.tensor([True, True])).item() == 0.0


class LinearNet(RewardNet):
    """g(s) = s[0], h(s) = s[1], for hand-checkable end-to-end values."""

    def __init__(self, gamma: float) -> None:
        super().__init__(obs_dim=2, gamma=gamma, hidden=())
        with torch.no_grad():
            self.g_net[0].weight.copy_(torch.tensor([[1.0, 0.0]]))
            self.g_net[0].bias.zero_()
            self.h_net[0].weight.copy_(torch.tensor([[0.0, 1.0]]))
            self.h_net[0].bias.zero_()


def two_demo_set(granularity: str = "segment") -> AlignmentSet:
    # demo a: 3 frames, g = [0, 1, 0.5], h = [0, 2, 2]; labels 0 -> 50 -> 95 at frames 0, 1, 2
    # demo b: 3 frames, g = [0, 2, 3], h = [1, 1, 0]; labels 0 -> 20 (one segment 0..2), final 20 < 90
    frames = {
        "a": np.array([[0.0, 0.0], [1.0, 2.0], [0.5, 2.0]], dtype=np.float32),
        "b": np.array([[0.0, 1.0], [2.0, 1.0], [3.0, 0.0]], dtype=np.float32),
    }
    labels = {
        "a": DemoProgress("a", [Segment(0, 1, 0, 50), Segment(1, 2, 50, 95)]),
        "b": DemoProgress("b", [Segment(0, 2, 0, 20)]),
    }
    return AlignmentSet.build(frames, labels, granularity=granularity)


def test_alignment_set_segment_transitions() -> None:
    data = two_demo_set()
    assert data.trans_i.tolist() == [0, 1, 3]
    assert data.trans_j.tolist() == [1, 2, 5]
    assert data.dp.tolist() == [50.0, 45.0, 20.0]
    assert data.failed.tolist() == [False, True]


def test_alignment_set_step_granularity_spreads_progress() -> None:
    data = two_demo_set("step")
    assert data.trans_i.tolist() == [0, 1, 3, 4]
    assert data.dp.tolist() == [50.0, 45.0, 10.0, 10.0]


def test_full_alignment_loss_by_hand() -> None:
    gamma = 0.5
    net = LinearNet(gamma)
    cfg = AlignmentConfig(margin=1.0, completion_return="increments")
    align = ProgressAlignment(two_demo_set(), cfg, num_dataset_demos=4)
    total, terms = align.loss(net)
    # r = g_j - g_i: a: 1, -0.5 ; b: 3.   dp all positive
    # delta: [max(0,1-1), 1+0.5, max(0,1-3)] = [0, 1.5, 0] -> 0.5
    assert terms["align_delta"] == pytest.approx(0.5)
    # magnitude: only pair (0,1) of demo a: l(50-45=5, 1-(-0.5)=1.5) = 0 -> 0
    assert terms["align_magnitude"] == pytest.approx(0.0)
    # F = 0.5 h_j - h_i: a: 0.5*2-0 = 1, 0.5*2-2 = -1 ; b: 0.5*0-1 = -1
    # potential: [0, 2, 2] -> 4/3
    assert terms["align_potential"] == pytest.approx(4 / 3, abs=1e-6)
    # completion over increments: R(a) = 0.5 (success), R(b) = 3 (failed) -> 2.5; lambda4 = 1/4
    assert terms["align_completion"] == pytest.approx(2.5)
    assert total.item() == pytest.approx(0.5 + 0 + 4 / 3 + 2.5 / 4, abs=1e-5)


def test_completion_sums_g_over_the_frames_by_default() -> None:
    net = LinearNet(0.5)
    assert AlignmentConfig().completion_return == "sum_g"
    cfg = AlignmentConfig(margin=1.0, lambda_completion=1.0)
    _, terms = ProgressAlignment(two_demo_set(), cfg, num_dataset_demos=2).loss(net)
    # sum g: a = 1.5 (success), b = 5 (failed) -> 3.5
    assert terms["align_completion"] == pytest.approx(3.5)


def test_alignment_loss_over_a_demo_subset() -> None:
    net = LinearNet(0.5)
    align = ProgressAlignment(two_demo_set(), AlignmentConfig(margin=1.0), num_dataset_demos=2)
    _, terms = align.loss(net, demos=torch.tensor([1]))
    # only demo b: delta l(20, 3) = 0 ; potential l(20, -1) = 2 ; completion: no successful demo -> 0
    assert terms["align_delta"] == pytest.approx(0.0)
    assert terms["align_potential"] == pytest.approx(2.0)
    assert terms["align_completion"] == 0.0
    assert terms["align_magnitude"] == 0.0


def test_ablation_weights_zero_a_term_out() -> None:
    net = LinearNet(0.5)
    cfg = AlignmentConfig(margin=1.0, lambda_potential=0.0, lambda_completion=0.0)
    total, terms = ProgressAlignment(two_demo_set(), cfg, num_dataset_demos=2).loss(net)
    assert total.item() == pytest.approx(terms["align_delta"] + terms["align_magnitude"])


def test_labels_beyond_the_demo_are_rejected() -> None:
    frames = {"a": np.zeros((3, 2), dtype=np.float32)}
    labels = {"a": DemoProgress("a", [Segment(0, 5, 0, 50)])}
    with pytest.raises(ValueError, match="frame 5"):
        AlignmentSet.build(frames, labels)
