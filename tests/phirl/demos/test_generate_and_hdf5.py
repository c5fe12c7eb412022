from pathlib import Path

import h5py
import numpy as np
import pytest

from phirl.demos.generate import demo_succeeded, generate_fastlift
from phirl.demos.hdf5 import DatasetFormatError, read_dataset, write_dataset
from phirl.tasks.fastlift import OBS_KEYS, FastLiftEnv


def test_skill_profiles_are_ordered_by_success_and_length() -> None:
    rates, lengths = {}, {}
    for profile in ("better", "okay", "worse"):
        ds = generate_fastlift(profile, 40, seed=0)
        rates[profile] = np.mean([demo_succeeded(d) for d in ds.demos])
        lengths[profile] = np.mean([len(d) for d in ds.demos])
    assert rates["better"] >= 0.95
    assert rates["better"] > rates["okay"] > rates["worse"]
    assert lengths["better"] < lengths["okay"] < lengths["worse"]


def test_mh_has_six_operators_and_robomimic_masks(mh_dataset) -> None:
    ops = {d.operator for d in mh_dataset.demos}
    assert len(ops) == 6
    assert {len(mh_dataset.masks[k]) for k in ("better", "okay", "worse")} == {12}
    assert sorted(mh_dataset.masks["train"] + mh_dataset.masks["valid"]) == sorted(
        d.name for d in mh_dataset.demos
    )


def test_terminating_demos_end_on_success_and_name_the_variant() -> None:
    ds = generate_fastlift("better", 4, seed=0, terminate_on_success=True)
    assert ds.env_args["env_kwargs"]["terminate_on_success"] is True
    plain = generate_fastlift("better", 4, seed=0)
    assert "terminate_on_success" not in plain.env_args["env_kwargs"]
    for d, p in zip(ds.demos, plain.demos, strict=True):
        assert demo_succeeded(d)
        # the last transition lands on the first lifted state; no state before it is lifted
        assert d.next_obs["cube_pos"][-1, 2] > 0.04
        assert np.all(d.states[:, 6] <= 0.04)
        assert len(d) < len(p)


def test_generation_is_reproducible() -> None:
    a = generate_fastlift("okay", 3, seed=5)
    b = generate_fastlift("okay", 3, seed=5)
    for da, db in zip(a.demos, b.demos, strict=True):
        np.testing.assert_array_equal(da.actions, db.actions)


def test_generated_demos_record_their_reset_seeds_and_they_round_trip(tmp_path: Path) -> None:
    from phirl.demos.hdf5 import read_reset_seeds

    ds = generate_fastlift("mh", 4, seed=7)
    assert ds.reset_seeds() == [7, 8, 9, 10]
    path = tmp_path / "d.hdf5"
    write_dataset(path, ds)
    assert read_dataset(path, load_obs=False).reset_seeds() == [7, 8, 9, 10]
    assert sorted(read_reset_seeds(path) or []) == [7, 8, 9, 10]
    # demo i really starts in reset(seed=7 + i)'s scene
    env = FastLiftEnv(**ds.env_args["env_kwargs"])
    for demo in ds.demos:
        env.reset(seed=demo.reset_seed)
        np.testing.assert_array_equal(env.get_state(), demo.states[0])
    # a file that does not record them (an imported robomimic file): unknown, not partial
    with h5py.File(path, "a") as f:
        del f["data/demo_2"].attrs["reset_seed"]
    assert read_reset_seeds(path) is None and read_dataset(path, load_obs=False).reset_seeds() is None


def test_round_trip_and_replay_matches_stored_obs(tmp_path: Path, mh_dataset) -> None:
    path = tmp_path / "d.hdf5"
    write_dataset(path, mh_dataset)
    back = read_dataset(path)
    assert back.env_args == mh_dataset.env_args
    assert back.masks == mh_dataset.masks
    with h5py.File(path) as f:
        assert f["data"].attrs["total"] == sum(len(d) for d in mh_dataset.demos)
        assert f["data/demo_0"].attrs["num_samples"] == len(mh_dataset.demos[0])
    env = FastLiftEnv(**back.env_args["env_kwargs"])
    env.reset(seed=0)
    worst = 0.0
    for demo in back.demos:
        stored = demo.flat_obs(OBS_KEYS)[:-1]
        replayed = np.stack([env.set_state(s) for s in demo.states])
        worst = max(worst, float(np.abs(stored - replayed).max()))
    assert worst < 1e-6


def test_missing_states_is_a_clear_error(tmp_path: Path, mh_dataset) -> None:
    path = tmp_path / "d.hdf5"
    write_dataset(path, mh_dataset)
    with h5py.File(path, "a") as f:
        del f["data/demo_3/states"]
    with pytest.raises(DatasetFormatError, match="data/demo_3: missing 'states'"):
        read_dataset(path)


def test_foreign_hdf5_and_non_hdf5_are_rejected(tmp_path: Path) -> None:
    foreign = tmp_path / "foreign.h5"
    with h5py.File(foreign, "w") as f:
        f.create_dataset("x", data=np.zeros(3))
    with pytest.raises(DatasetFormatError, match="missing 'data'"):
        read_dataset(foreign)
    text = tmp_path / "notes.hdf5"
    text.write_text("hello")
    with pytest.raises(DatasetFormatError, match="not an HDF5 file"):
        read_dataset(text)


def test_failed_write_leaves_no_file(tmp_path: Path, mh_dataset) -> None:
    bad = generate_fastlift("better", 1, seed=0)
    bad.demos[0].obs = {"x": object()}  # type: ignore[dict-item]
    with pytest.raises(TypeError):
        write_dataset(tmp_path / "bad.hdf5", bad)
    assert list(tmp_path.iterdir()) == []
