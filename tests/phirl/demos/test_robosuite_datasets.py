"""robosuite operators, datasets in robomimic's layout, the importer and replay."""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np
import pytest

pytest.importorskip("robosuite")

import itertools

from typer.testing import CliRunner

from phirl.cli import app
from phirl.demos.generate import PROFILES, generate, generate_robosuite
from phirl.demos.hdf5 import DatasetFormatError, DemoDataset, read_dataset, write_dataset
from phirl.demos.importer import import_dataset
from phirl.demos.replay import check_replay, env_for_dataset
from phirl.demos.summary import summarize


@pytest.fixture(scope="module")
def lift_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("lift") / "lift_better.hdf5"
    write_dataset(path, generate("lift", "better", 2, seed=0))
    return path


def test_every_profile_generates_robomimic_layout(tmp_path: Path) -> None:
    for profile in PROFILES:
        num = 6 if profile == "mh" else 1
        ds = generate_robosuite("lift", profile, num, seed=1)
        assert len(ds.demos) == num
    path = tmp_path / "can.hdf5"
    write_dataset(path, generate_robosuite("can", "better", 1, seed=0))
    with h5py.File(path) as f:
        env_args = json.loads(f["data"].attrs["env_args"])
        assert env_args["env_name"] == "PickPlaceCan" and env_args["type"] == 1
        assert env_args["env_kwargs"]["controller_configs"]["body_parts"]["right"]["type"] == "OSC_POSE"
        demo = f["data/demo_0"]
        n = demo.attrs["num_samples"]
        assert demo["states"].shape[0] == demo["actions"].shape[0] == n and demo["actions"].shape[1] == 7
        assert demo.attrs["model_file"].startswith("<mujoco")
        assert {"object", "robot0_eef_pos", "robot0_eef_quat", "robot0_gripper_qpos"} <= set(demo["obs"])
        assert set(demo["obs"]) == set(demo["next_obs"])
        assert demo["obs/object"].shape == (n, 14)
        assert int(demo["dones"][-1]) == 1
        assert {"train", "valid", "better"} <= set(f["mask"])


def test_lift_skills_are_ordered_by_success_and_length() -> None:
    stats = {}
    for profile in ("better", "okay", "worse"):
        summary = summarize(generate_robosuite("lift", profile, 8, seed=0), with_success=True)
        stats[profile] = summary["groups"]["all"]
    assert stats["better"]["success"] >= 0.95
    # With 8 demos okay and worse can tie (7/8 each on an AMD EPYC, 90% / 80% of 20 on a Xeon:
    # MuJoCo's contacts differ in the last bits between CPUs); better is clearly ahead of worse.
    assert stats["better"]["success"] >= stats["okay"]["success"] >= stats["worse"]["success"]
    assert stats["better"]["success"] - stats["worse"]["success"] >= 0.1
    assert stats["better"]["length_mean"] < stats["okay"]["length_mean"] < stats["worse"]["length_mean"]


def test_generate_import_replay_round_trip(lift_file: Path, tmp_path: Path) -> None:
    result = import_dataset(lift_file, tmp_path / "data")
    assert result.path == tmp_path / "data" / "datasets" / "lift_better.hdf5" and result.path.is_file()
    assert result.replay is not None and result.replay.demos == 2
    assert result.replay.worst < 1e-6 and not result.replay.unmatched_keys
    record = json.loads(result.path.with_suffix(".json").read_text())
    assert record["replay"]["within_tolerance"] and record["summary"]["demos"] == 2
    with pytest.raises(FileExistsError):
        import_dataset(lift_file, tmp_path / "data")


def _as_robomimic_v14_without_obs(src: DemoDataset) -> DemoDataset:
    """What a raw robomimic v1.4 file looks like: a part controller config, no observations."""
    kwargs = dict(src.env_args["env_kwargs"])
    kwargs["controller_configs"] = {
        "type": "OSC_POSE",
        "input_max": 1,
        "input_min": -1,
        "output_max": [0.05, 0.05, 0.05, 0.5, 0.5, 0.5],
        "output_min": [-0.05, -0.05, -0.05, -0.5, -0.5, -0.5],
        "kp": 150,
        "damping_ratio": 1,
        "impedance_mode": "fixed",
        "kp_limits": [0, 300],
        "damping_ratio_limits": [0, 10],
        "position_limits": None,
        "orientation_limits": None,
        "uncouple_pos_ori": True,
        "control_delta": True,
        "interpolation": None,
        "ramp_ratio": 0.2,
    }
    for key in ("horizon", "hard_reset"):
        kwargs.pop(key, None)
    env_args = {"env_name": src.env_name, "env_version": "1.4.1", "type": 1, "env_kwargs": kwargs}
    demos = [
        type(d)(d.name, d.states, d.actions, d.rewards, d.dones, {}, {}, d.model_file) for d in src.demos
    ]
    return DemoDataset(env_args=env_args, demos=demos, masks=src.masks)


def test_v14_file_without_obs_gets_them_by_replay(lift_file: Path, tmp_path: Path) -> None:
    original = read_dataset(lift_file)
    raw = tmp_path / "raw_v14.hdf5"
    write_dataset(raw, _as_robomimic_v14_without_obs(original))
    result = import_dataset(raw, tmp_path / "data")
    assert result.filled_obs and result.replay is None
    imported = read_dataset(result.path)
    for a, b in zip(original.demos, imported.demos, strict=True):
        for key in a.obs:
            assert np.abs(a.obs[key] - b.obs[key]).max() < 1e-6, key
    env = env_for_dataset(imported)
    try:
        assert check_replay(env, imported.demos).worst < 1e-6
    finally:
        env.close()


def test_missing_states_fails_clearly_and_writes_nothing(lift_file: Path, tmp_path: Path) -> None:
    broken = tmp_path / "broken.hdf5"
    broken.write_bytes(lift_file.read_bytes())
    with h5py.File(broken, "a") as f:
        del f["data/demo_1/states"]
    data_dir = tmp_path / "data"
    with pytest.raises(DatasetFormatError, match=r"demo_1: missing 'states'"):
        import_dataset(broken, data_dir)
    assert not data_dir.exists() or not any(data_dir.rglob("*"))
    result = CliRunner().invoke(app, ["demos", "import", str(broken), "--data-dir", str(data_dir)])
    assert result.exit_code == 2 and "missing 'states'" in result.output
    assert not data_dir.exists() or not any(data_dir.rglob("*"))


def test_foreign_hdf5_fails_clearly_and_writes_nothing(tmp_path: Path) -> None:
    foreign = tmp_path / "foreign.hdf5"
    with h5py.File(foreign, "w") as f:
        f.create_dataset("images", data=np.zeros((2, 4)))
    data_dir = tmp_path / "data"
    with pytest.raises(DatasetFormatError, match="missing 'data'"):
        import_dataset(foreign, data_dir)
    assert not data_dir.exists()


def test_generation_is_reproducible_across_env_instances() -> None:
    a = generate_robosuite("lift", "okay", 2, seed=5)
    b = generate_robosuite("lift", "okay", 2, seed=5)
    for x, y in zip(a.demos, b.demos, strict=True):
        np.testing.assert_array_equal(x.states, y.states)
        np.testing.assert_array_equal(x.actions, y.actions)


def test_simulated_progress_labels_follow_the_stages(lift_file: Path) -> None:
    from phirl.labels.oracle import dataset_oracle
    from phirl.labels.simulated import SimulatedAnnotator

    ds = read_dataset(lift_file, load_obs=False)
    with dataset_oracle(ds) as oracle:
        labels = [SimulatedAnnotator().annotate(d, oracle(d), np.random.default_rng(0)) for d in ds.demos]
    for lab in labels:
        assert len(lab.segments) == 10
        assert lab.segments[0].start_progress < 40.0  # reaching
        assert lab.final_progress == 100.0  # every "better" demo ends lifted


def test_reward_hacking_trajectories() -> None:
    from phirl.demos.generate import generate_hacking

    loop = generate_hacking("lift-drop-loop", 1, seed=0, horizon=150)
    poke = generate_hacking("touch-and-stay", 1, seed=0, horizon=80)
    assert len(loop.demos[0]) == 150 and len(poke.demos[0]) == 80
    for ds, check in ((loop, "lift"), (poke, "can")):
        env = env_for_dataset(ds)
        try:
            demo = ds.demos[0]
            env.reset_to(demo.states[0], demo.model_file)
            success, grasp = [], []
            for state in demo.states:
                env.set_state(state)
                success.append(env.is_success())
                grasp.append(env.is_grasping())
        finally:
            env.close()
        if check == "lift":
            lifts = sum(1 for a, b in itertools.pairwise(success) if b and not a)
            assert lifts >= 3  # lifted, dropped, lifted again...
            assert not all(success[-50:])  # and the cube does not stay up
        else:
            assert not any(success) and not any(grasp)  # pokes, never picks


def test_scene_from_another_robosuite_version_falls_back_to_own_scene(
    lift_file: Path, tmp_path: Path
) -> None:
    # A scene whose names robosuite 1.5 does not know (as 1.4's files name the grip site).
    original = read_dataset(lift_file)
    for demo in original.demos:
        demo.model_file = demo.model_file.replace("gripper0_right_grip_site", "gripper0_grip_site")
    foreign = tmp_path / "foreign_scene.hdf5"
    write_dataset(foreign, original)
    result = import_dataset(foreign, tmp_path / "data")
    assert result.replay is not None and result.replay.scenes == {"model_file": 0, "own": 2}
    assert result.replay.worst < 1e-6
    # States that do not fit the env's scene are refused with the reason.
    for demo in original.demos:
        demo.states = demo.states[:, :-1]
    bad = tmp_path / "bad_scene.hdf5"
    write_dataset(bad, original)
    with pytest.raises(DatasetFormatError, match="cannot load its model_file"):
        import_dataset(bad, tmp_path / "data2")
    assert not (tmp_path / "data2").exists()


def test_cli_trains_on_lift(lift_file: Path, tmp_path: Path) -> None:
    out = tmp_path / "run"
    args = ["train", "--algo", "airl", "--task", "lift", "--demos", str(lift_file), "--steps", "512"]
    result = CliRunner().invoke(app, [*args, "--n-envs", "2", "--eval-episodes", "1", "--out", str(out)])
    assert result.exit_code == 0, result.output
    summary = json.loads((out / "summary.json").read_text())
    assert summary["task"] == "lift" and summary["steps"] >= 512 and summary["eval_episodes"] == 1
    assert (out / "policy.zip").is_file() and (out / "reward_net.pt").is_file()
