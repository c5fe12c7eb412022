"""Reference-state initialisation wrapper."""

from __future__ import annotations

import numpy as np
import pytest

from phirl.common.demo_reset import DemoStateReset
from phirl.demos.hdf5 import DemoDataset
from phirl.tasks.fastlift import FastLiftEnv, obs_from_state


def test_resets_to_demo_states_at_the_given_rate(mh_dataset: DemoDataset) -> None:
    states = np.concatenate([d.states for d in mh_dataset.demos[:3]])
    env = DemoStateReset(FastLiftEnv(), states, prob=0.5)
    hits = 0
    for seed in range(400):
        obs, info = env.reset(seed=seed)
        if info.get("demo_reset"):
            hits += 1
            # The observation is the demo state's, and stepping goes on from there.
            assert any(np.allclose(obs, obs_from_state(s)) for s in states)
            env.step(np.zeros(4, dtype=np.float32))
    assert 160 < hits < 240
    again = [env.reset(seed=s)[1].get("demo_reset", False) for s in range(20)]
    assert again == [env.reset(seed=s)[1].get("demo_reset", False) for s in range(20)]  # seeded


def test_probability_zero_and_bad_arguments(mh_dataset: DemoDataset) -> None:
    states = mh_dataset.demos[0].states
    plain = FastLiftEnv()
    env = DemoStateReset(FastLiftEnv(), states, prob=0.0)
    np.testing.assert_array_equal(env.reset(seed=3)[0], plain.reset(seed=3)[0])
    with pytest.raises(ValueError, match="probability"):
        DemoStateReset(FastLiftEnv(), states, prob=1.5)
    with pytest.raises(ValueError, match="no demo states"):
        DemoStateReset(FastLiftEnv(), states[:0], prob=0.5)
