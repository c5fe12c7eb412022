"""AIRL's discriminator, policy reward and gradient penalty on hand-checkable nets."""

import numpy as np
import pytest
import torch

from phirl.algos.airl import AIRL, AIRLConfig
from phirl.common.types import Transitions
from phirl.rewards.net import RewardNet


def linear_net(gamma: float) -> RewardNet:
    """g(s) = s0 + 2 s1, h(s) = s1."""
    net = RewardNet(obs_dim=2, gamma=gamma, hidden=())
    with torch.no_grad():
        net.g_net[0].weight.copy_(torch.tensor([[1.0, 2.0]]))
        net.g_net[0].bias.zero_()
        net.h_net[0].weight.copy_(torch.tensor([[0.0, 1.0]]))
        net.h_net[0].bias.zero_()
    return net


def batch(terminated: float = 0.0) -> Transitions:
    obs = np.array([[1.0, 1.0]], dtype=np.float32)
    nxt = np.array([[0.0, 3.0]], dtype=np.float32)
    return Transitions(obs, np.zeros((1, 1), dtype=np.float32), nxt, np.array([terminated], dtype=np.float32))


def test_f_and_discriminator_logit() -> None:
    net = linear_net(gamma=0.5)
    airl = AIRL(net, batch(), AIRLConfig(disc_policy_term=True))
    # f = g(s) + gamma h(s') - h(s) = 3 + 0.5 * 3 - 1 = 3.5 ; logit = f - log pi (Fu et al.)
    logit = airl.disc_logits(batch(), torch.tensor([-2.0]))
    assert logit.item() == pytest.approx(5.5)
    # terminated drops the next potential: 3 - 1 = 2
    assert airl.disc_logits(batch(1.0), torch.tensor([0.0])).item() == pytest.approx(2.0)
    # without the policy term (the default) the logit is f whatever log pi is
    gail_style = AIRL(net, batch(), AIRLConfig())
    assert gail_style.disc_logits(batch(), torch.tensor([-2.0])).item() == pytest.approx(3.5)


def test_policy_reward_with_and_without_entropy() -> None:
    net = linear_net(gamma=0.5)
    with_entropy = AIRL(net, batch(), AIRLConfig(entropy_in_reward=True))
    assert with_entropy.policy_reward(batch(), np.array([-2.0]))[0] == pytest.approx(5.5)  # log D - log(1-D)
    plain = AIRL(net, batch(), AIRLConfig(entropy_in_reward=False))
    assert plain.policy_reward(batch(), np.array([-2.0]))[0] == pytest.approx(3.5)  # f
    assert with_entropy.reward_uses_log_pi and not plain.reward_uses_log_pi


def test_gradient_penalty_by_hand() -> None:
    net = linear_net(gamma=0.5)
    airl = AIRL(net, batch(), AIRLConfig())
    # df/ds = w_g - w_h = (1, 1); df/ds' = gamma w_h = (0, 0.5) ; |.|^2 = 2 + 0.25
    assert airl._grad_penalty(batch()).item() == pytest.approx(2.25)


def test_discriminator_steps_separate_expert_from_generator() -> None:
    rng = np.random.default_rng(0)
    torch.manual_seed(0)
    expert_obs = rng.normal(1.0, 0.3, size=(256, 2)).astype(np.float32)
    gen_obs = rng.normal(-1.0, 0.3, size=(256, 2)).astype(np.float32)

    def tr(o: np.ndarray) -> Transitions:
        return Transitions(o, np.zeros((len(o), 1), np.float32), o, np.zeros(len(o), np.float32))

    net = RewardNet(2, gamma=0.9, hidden=(16,))
    net.fit_normalizer(np.concatenate([expert_obs, gen_obs]))
    airl = AIRL(net, tr(expert_obs), AIRLConfig(disc_updates_per_round=50, disc_batch_size=128, disc_lr=1e-2))
    metrics = airl.update(tr(gen_obs), lambda o, a: torch.zeros(len(o)))
    assert metrics["disc_acc"] > 0.9
    with torch.no_grad():
        assert net.g(torch.as_tensor(expert_obs)).mean() > net.g(torch.as_tensor(gen_obs)).mean()


def test_state_dict_round_trip() -> None:
    net = linear_net(gamma=0.9)
    a = AIRL(net, batch(), AIRLConfig(), seed=1)
    b = AIRL(linear_net(gamma=0.9), batch(), AIRLConfig(), seed=2)
    b.load_state_dict(a.state_dict())
    assert a.rng.integers(0, 1000) == b.rng.integers(0, 1000)


def test_phirl_and_airl_of_one_seed_draw_the_same_discriminator_batches() -> None:
    """Paired runs: PHIRL's alignment and AIRL+Pref's preference steps sample from their own streams."""
    from phirl.algos.phirl import PHIRL, AlignmentConfig, AlignmentSet, ProgressAlignment
    from phirl.algos.preference import AIRLPref, PrefConfig, PreferenceSet
    from phirl.labels.preferences import PreferenceLabel, SegmentRef
    from phirl.labels.progress import DemoProgress, Segment

    rng = np.random.default_rng(0)
    obs = rng.normal(size=(64, 2)).astype(np.float32)
    expert = Transitions(obs[:-1], np.zeros((63, 1), np.float32), obs[1:], np.zeros(63, np.float32))
    gen = Transitions(obs[1:], np.zeros((63, 1), np.float32), obs[:-1], np.zeros(63, np.float32))
    frames = {f"d{i}": obs[8 * i : 8 * i + 8] for i in range(8)}
    labels = {n: DemoProgress(n, [Segment(0, 3, 0, 30), Segment(3, 7, 30, 90)]) for n in frames}
    align = ProgressAlignment(AlignmentSet.build(frames, labels), AlignmentConfig(align_batch_demos=3), 8)
    prefs = PreferenceSet.build(
        frames, [PreferenceLabel(SegmentRef("d0", 0, 3), SegmentRef("d1", 3, 7), "right")]
    )

    def log_pi(o: torch.Tensor, a: torch.Tensor) -> torch.Tensor:
        return torch.zeros(len(o))

    learners = [
        AIRL(linear_net(0.9), expert, AIRLConfig(disc_batch_size=16), seed=5),
        PHIRL(linear_net(0.9), expert, AIRLConfig(disc_batch_size=16), align, seed=5),
        AIRLPref(linear_net(0.9), expert, AIRLConfig(disc_batch_size=16), prefs, PrefConfig(), seed=5),
    ]
    for _ in range(3):
        for learner in learners:
            learner.update(gen, log_pi)
    states = [learner.rng.bit_generator.state for learner in learners]
    assert states[0] == states[1] == states[2]
