"""Each baseline trains end to end on the fast task (CI size), and its reward learns what it should."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch
from scipy.stats import spearmanr

from phirl.algos.preference import Pref, PrefConfig, PreferenceSet
from phirl.algos.rank2reward import Rank2Reward, Rank2RewardConfig
from phirl.labels.preferences import read_preferences
from phirl.rewards.net import RewardNet
from phirl.tasks import make_env
from phirl.train import Trainer, demo_frames, obs_keys_for
from tests.phirl.tiny import tiny_config

KEYS = {
    "pref": ("pref_loss", "pref_accuracy"),
    "airlpref": ("disc_loss", "disc_acc", "pref_loss", "pref_accuracy"),
    "rank2reward": ("rank_loss", "disc_loss", "disc_acc"),
    "ppo": (),
}


@pytest.mark.parametrize("algo", sorted(KEYS))
def test_baseline_trains_end_to_end(algo: str, tmp_path: Path, mh_files, mh_preferences: Path) -> None:
    cfg = tiny_config(mh_files, algo=algo, total_steps=1024, preferences=str(mh_preferences))
    summary = Trainer(cfg, tmp_path).run()
    for name in ("config.json", "metrics.jsonl", "summary.json", "reward_net.pt", "policy.zip"):
        assert (tmp_path / name).exists(), name
    lines = [json.loads(x) for x in (tmp_path / "metrics.jsonl").read_text().splitlines()]
    assert [ln["round"] for ln in lines] == [1, 2]
    for key in KEYS[algo]:
        assert all(np.isfinite(ln[key]) for ln in lines), key
    if algo == "ppo":  # PPO sees the env's own reward: the learned-reward column is its mean
        assert all(ln["learned_reward"] > 0 for ln in lines)
    assert summary["algo"] == algo and summary["eval_episodes"] == 3
    if algo in ("pref", "airlpref"):
        assert summary["preference_pairs"] == 300 and len(summary["preference_hash"]) == 64
    resumed = Trainer(
        tiny_config(mh_files, algo=algo, total_steps=1536, preferences=str(mh_preferences)), tmp_path
    )
    resumed.run(resume=True)  # every learner's state round-trips through the checkpoint
    assert resumed.round == 3


def test_preference_baselines_need_preferences(tmp_path: Path, mh_files) -> None:
    for algo in ("pref", "airlpref"):
        with pytest.raises(ValueError, match="needs segment preferences"):
            Trainer(tiny_config(mh_files, algo=algo), tmp_path / algo)


def _frames_and_net(dataset):  # type: ignore[no-untyped-def]
    torch.manual_seed(0)  # the net's initial weights: the same whatever ran before
    env = make_env("fastlift")
    frames = demo_frames(dataset, obs_keys_for(env, dataset))
    env.close()
    net = RewardNet(next(iter(frames.values())).shape[1], 0.99)
    net.fit_normalizer(np.concatenate(list(frames.values())))
    return frames, net


def test_pref_reward_learns_the_judgements(mh_dataset, mh_preferences: Path) -> None:
    frames, net = _frames_and_net(mh_dataset)
    prefs = PreferenceSet.build(frames, read_preferences(mh_preferences))
    learner = Pref(net, prefs, PrefConfig(pref_steps=300, lr=1e-3), seed=0)
    before = prefs.accuracy(net)
    metrics = learner.steps.run()
    # 10% of the answers were flipped, so about 0.9 is the ceiling (measured: 0.855-0.875 over five
    # initialisations); chance is 0.5
    assert metrics["pref_accuracy"] >= 0.8 > before


def test_pref_reward_fits_its_judge_on_held_out_pairs_and_scenes(mh_dataset, mh_preferences: Path) -> None:
    """The model compares what the judge compares (progress made), so it generalises.

    ``bench/pref_consistency.py`` (5 initialisations): the increment score reaches 0.83 held-out pair
    accuracy and Spearman 0.80-0.87 with true progress on demos from disjoint scenes; the segment
    sum (Christiano et al.'s score, for a judge of summed reward) 0.62-0.69 and 0.10-0.19.
    """
    from phirl.demos.generate import generate_fastlift
    from phirl.tasks.fastlift import OBS_KEYS, progress_from_state

    frames, net = _frames_and_net(mh_dataset)
    labels = read_preferences(mh_preferences)
    fit, held = PreferenceSet.build(frames, labels[:240]), PreferenceSet.build(frames, labels[240:])
    Pref(net, fit, PrefConfig(pref_steps=300, lr=1e-3), seed=0).steps.run()
    assert held.accuracy(net) >= 0.75
    other = generate_fastlift("mh", 12, seed=10_000)  # scenes no training demo started in
    assert not set(mh_dataset.reset_seeds() or []) & set(other.reset_seeds() or [])
    obs = np.concatenate([d.flat_obs(OBS_KEYS) for d in other.demos])
    truth = np.concatenate([[progress_from_state(s) for s in [*d.states, d.states[-1]]] for d in other.demos])
    with torch.no_grad():
        g = net.g(torch.as_tensor(obs)).numpy()
    assert spearmanr(g, truth).statistic >= 0.7


def test_rank2reward_progress_rises_along_the_demos(mh_dataset) -> None:
    frames, net = _frames_and_net(mh_dataset)
    learner = Rank2Reward(net, frames, Rank2RewardConfig(rank_lr=1e-3), seed=0)
    for _ in range(300):
        learner._rank_step()
    with torch.no_grad():
        rho = [
            spearmanr(np.arange(len(f)), net.g(torch.as_tensor(f)).numpy()).statistic for f in frames.values()
        ]
        first = torch.sigmoid(net.g(torch.as_tensor(np.stack([f[0] for f in frames.values()])))).mean()
        last = torch.sigmoid(net.g(torch.as_tensor(np.stack([f[-1] for f in frames.values()])))).mean()
    assert np.median(rho) >= 0.8
    assert first < 0.3 and last > 0.7  # p(s) reads as progress ~ normalised time
