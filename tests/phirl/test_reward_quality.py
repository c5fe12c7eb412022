"""Reward quality: Spearman correlation of a learned reward with the oracle's progress, and the CLI."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch
from scipy import stats
from typer.testing import CliRunner

from phirl.cli import app
from phirl.demos.hdf5 import read_dataset
from phirl.reward_quality import progress_correlation, true_progress
from phirl.rewards.net import RewardNet
from phirl.tasks.fastlift import progress_from_state

#: The fast task's observation keys; feature 7 is the cube's height.
KEYS = ("robot0_eef_pos", "robot0_gripper_qpos", "cube_pos", "gripper_to_cube_pos")
CUBE_Z = 7


def _linear_run(folder: Path, demos: Path, weights: dict[int, float], dim: int) -> None:
    """A run folder whose reward is g(s) = sum of weight * s[feature]."""
    net = RewardNet(dim, 0.99, hidden=())
    with torch.no_grad():
        net.g_net[0].weight.zero_()
        for feature, w in weights.items():
            net.g_net[0].weight[0, feature] = w
        net.g_net[0].bias.zero_()
    folder.mkdir(parents=True)
    net.save(str(folder / "reward_net.pt"))
    (folder / "config.json").write_text(
        json.dumps({"task": "fastlift", "demos": str(demos), "env_kwargs": {}})
    )
    (folder / "summary.json").write_text("{}")


def test_correlations_are_spearman_of_g_against_the_oracle(tmp_path: Path, mh_files) -> None:
    demos, _labels = mh_files
    data = read_dataset(demos)
    dim = data.demos[0].flat_obs(KEYS).shape[1]
    truth = true_progress(data, "fastlift")
    for demo in data.demos:
        assert truth[demo.name].tolist() == [progress_from_state(s) for s in demo.states[: len(demo)]]
    _linear_run(tmp_path / "up", demos, {CUBE_Z: 1.0}, dim)
    _linear_run(tmp_path / "down", demos, {CUBE_Z: -1.0}, dim)
    up, down = progress_correlation(tmp_path / "up"), progress_correlation(tmp_path / "down")
    heights = np.concatenate([d.flat_obs(KEYS)[: len(d), CUBE_Z] for d in data.demos])
    expected = stats.spearmanr(heights, np.concatenate(list(truth.values()))).statistic
    assert expected > 0.2  # a real correlation, not a degenerate one
    assert up["pooled"] == pytest.approx(expected, abs=1e-6) and down["pooled"] == pytest.approx(
        -expected, abs=1e-6
    )
    assert up["per_demo_median"] == pytest.approx(-down["per_demo_median"], abs=1e-6)
    assert up["demos"] == len(data.demos)


def test_progress_cli_over_runs_and_an_experiment(tmp_path: Path, mh_files) -> None:
    demos, _labels = mh_files
    dim = read_dataset(demos).demos[0].flat_obs(KEYS).shape[1]
    for name, w in (("a0", 1.0), ("a1", 2.0), ("b0", -1.0)):
        _linear_run(tmp_path / "exp" / "mh" / name[0] / f"seed{name[1]}", demos, {CUBE_Z: w}, dim)
    runs = [{"path": f"mh/{v}/seed{s}", "variant": v} for v, s in (("a", 0), ("a", 1), ("b", 0), ("c", 0))]
    (tmp_path / "exp" / "experiment.json").write_text(json.dumps({"spec": {}, "runs": runs}))
    result = CliRunner().invoke(
        app, ["analyse", "progress", "--experiment", str(tmp_path / "exp"), "--out", str(tmp_path / "q")]
    )
    assert result.exit_code == 0, result.output
    report = json.loads((tmp_path / "q.json").read_text())["labels"]
    assert set(report) == {"mh/a", "mh/b"}  # mh/c never finished
    a, b = report["mh/a"], report["mh/b"]
    # scaling g does not change a rank correlation: both seeds agree, no spread
    assert (
        a["pooled_std"] == 0.0
        and a["pooled_mean"] == pytest.approx(-b["pooled_mean"])
        and len(a["runs"]) == 2
    )
    assert "| mh/a | 2 |" in (tmp_path / "q.md").read_text()
    bad = CliRunner().invoke(app, ["analyse", "progress", "--out", str(tmp_path / "x")])
    assert bad.exit_code == 2 and "--experiment" in " ".join(bad.output.split())


def test_dense_reward_correlation_pairs_a_step_s_reward_with_the_frame_it_reached(
    tmp_path: Path, mh_files
) -> None:
    demos, _labels = mh_files
    data = read_dataset(demos)
    dim = data.demos[0].flat_obs(KEYS).shape[1]
    _linear_run(tmp_path / "up", demos, {CUBE_Z: 1.0}, dim)
    got = progress_correlation(tmp_path / "up")
    reached = np.concatenate([d.flat_obs(KEYS)[1 : len(d) + 1, CUBE_Z] for d in data.demos])
    rewards = np.concatenate([d.rewards for d in data.demos])
    expected = stats.spearmanr(reached, rewards).statistic
    assert expected > 0.2
    assert got["dense_pooled"] == pytest.approx(expected, abs=1e-6)
    assert np.isfinite(got["dense_per_demo_median"])


def test_held_out_demos_from_training_scenes_are_refused(tmp_path: Path, mh_files) -> None:
    from phirl.demos.generate import generate_fastlift
    from phirl.demos.hdf5 import write_dataset

    demos, _labels = mh_files  # reset seeds 0..35
    dim = read_dataset(demos).demos[0].flat_obs(KEYS).shape[1]
    _linear_run(tmp_path / "run", demos, {CUBE_Z: 1.0}, dim)
    same = tmp_path / "same.hdf5"
    write_dataset(same, generate_fastlift("mh", 6, seed=30))  # seeds 30..35: training scenes
    other = tmp_path / "other.hdf5"
    write_dataset(other, generate_fastlift("mh", 6, seed=50_000))
    runner = CliRunner()
    args = ["analyse", "progress", "--run", f"a={tmp_path / 'run'}", "--out", str(tmp_path / "q")]
    refused = runner.invoke(app, [*args, "--demos", str(same)])
    assert refused.exit_code == 2
    assert "6 held-out demos start in the scenes of training demos" in " ".join(refused.output.split())
    ok = runner.invoke(app, [*args, "--demos", str(other)])
    assert ok.exit_code == 0, ok.output
    row = json.loads((tmp_path / "q.json").read_text())["labels"]["a"]
    assert row["per_run"][0]["demos"] == 6 and np.isfinite(row["dense_pooled_mean"])
