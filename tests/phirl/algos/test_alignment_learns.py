"""Alignment alone (no AIRL) makes a fresh reward net agree with progress labels."""

import numpy as np
import pytest
import torch
from scipy.stats import spearmanr

from phirl.algos.phirl import AlignmentConfig, AlignmentSet, ProgressAlignment
from phirl.demos.generate import generate_fastlift
from phirl.labels.simulated import SimulatedAnnotator
from phirl.rewards.net import RewardNet
from phirl.tasks.fastlift import OBS_KEYS, progress_from_state


def sign_agreement(net: RewardNet, data: AlignmentSet) -> float:
    with torch.no_grad():
        g = net.g(data.obs)
    dr = g[data.trans_j] - g[data.trans_i]
    moving = data.dp != 0
    return (torch.sign(dr[moving]) == torch.sign(data.dp[moving])).float().mean().item()


def held_out_spearman(net: RewardNet, frames, labels, names) -> float:
    progress, rewards = [], []
    for name in names:
        f, p = labels[name].boundaries()
        with torch.no_grad():
            rewards += net.g(torch.as_tensor(frames[name][f])).tolist()
        progress += p.tolist()
    return float(spearmanr(progress, rewards).statistic)


@pytest.mark.parametrize("seed", [0, 1])
def test_alignment_steps_align_a_fresh_reward_net(seed: int) -> None:
    torch.manual_seed(seed)
    ds = generate_fastlift("mh", 48, seed=seed)
    rng = np.random.default_rng(seed)
    annotator = SimulatedAnnotator(noise=3.0, rounding=5.0)
    labels = {d.name: annotator.annotate(d, progress_from_state, rng) for d in ds.demos}
    frames = {d.name: d.flat_obs(OBS_KEYS) for d in ds.demos}
    names = [d.name for d in ds.demos]
    held = names[2::3]
    train = [n for n in names if n not in held]

    net = RewardNet(frames[names[0]].shape[1], gamma=0.99)
    net.fit_normalizer(np.concatenate(list(frames.values())))
    data = AlignmentSet.build({n: frames[n] for n in train}, {n: labels[n] for n in train})
    alignment = ProgressAlignment(data, AlignmentConfig(), num_dataset_demos=len(names))

    before = sign_agreement(net, data)
    assert 0.25 < before < 0.75  # a fresh net is about chance
    opt = torch.optim.Adam(net.parameters(), lr=3e-4)
    for _ in range(300):
        loss, _ = alignment.loss(net)
        opt.zero_grad()
        loss.backward()
        opt.step()

    # Measured over seeds 0-4 with the default completion return (sum of g over a demo's frames):
    # sign agreement 0.854-0.947, held-out Spearman 0.800-0.879; with "increments" 0.904-0.947 and
    # 0.761-0.879 (the total-reward term pulls on g beside the per-segment signs).
    assert sign_agreement(net, data) >= 0.85
    assert held_out_spearman(net, frames, labels, held) >= 0.8
