"""robosuite Lift and PickPlaceCan as gymnasium envs: spaces, seeding, truncation, success, state."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("robosuite")

from phirl.tasks import make_env
from phirl.tasks.robosuite_tasks import POLICY_OBS_KEYS, normalise_controller_config


@pytest.mark.parametrize(("task", "obs_dim"), [("lift", 19), ("can", 23)])
def test_spaces_seeding_and_truncation(task: str, obs_dim: int) -> None:
    env = make_env(task, horizon=5)
    try:
        assert env.observation_space.shape == (obs_dim,)
        assert env.action_space.shape == (7,)
        a, _ = env.reset(seed=3)
        b, _ = env.reset(seed=3)
        c, _ = env.reset(seed=4)
        np.testing.assert_array_equal(a, b)
        assert np.abs(a - c).max() > 1e-3  # another seed places the object elsewhere
        flags = []
        for _ in range(5):
            obs, reward, terminated, truncated, info = env.step(np.zeros(7, dtype=np.float32))
            flags.append((terminated, truncated))
            assert "is_success" in info and not info["is_success"]
            assert obs.shape == (obs_dim,) and np.isfinite(reward)
        # Time limits truncate; a robomimic task never terminates.
        assert flags == [(False, False)] * 4 + [(False, True)]
    finally:
        env.close()


@pytest.mark.parametrize("fast", [True, False])
@pytest.mark.parametrize("task", ["lift", "can"])
def test_observation_is_a_function_of_the_state(task: str, fast: bool) -> None:
    env = make_env(task, fast=fast).unwrapped
    try:
        env.reset(seed=0)
        start = env.get_state()
        rng = np.random.default_rng(0)
        for _ in range(5):
            env.step(rng.uniform(-1, 1, 7))
        state, stored = env.get_state(), env.obs_dict()
        seen = env.step(rng.uniform(-1, 1, 7))[0]
        after = env.get_state()
        env.set_state(state)
        again = env.obs_dict()
        assert set(stored) >= {"object", *[k for k in POLICY_OBS_KEYS if k != "object"]}
        assert max(float(np.abs(stored[k] - again[k]).max()) for k in stored) < 1e-9
        # the observation a step returns is the one its state gives when set again (replays), even
        # after another state was observed in between
        env.set_state(start)
        assert float(np.abs(env.set_state(after) - seen).max()) < 1e-6
    finally:
        env.close()


def test_lift_success_and_progress_from_privileged_state() -> None:
    env = make_env("lift").unwrapped
    try:
        env.reset(seed=0)
        start = env.progress()
        assert 0.0 <= start < 40.0 and not env.is_success()
        # Teleport the cube 10 cm up: robosuite's own check says lifted, the oracle says 100.
        qpos_index = env.sim.model.get_joint_qpos_addr(env.robosuite_env.cube.joints[0])[0]
        env.sim.data.qpos[qpos_index + 2] += 0.10
        env.sim.forward()
        assert env.is_success() and env.progress() == 100.0
    finally:
        env.close()


def test_old_controller_configs_are_converted() -> None:
    old = {
        "type": "OSC_POSE",
        "input_max": 1,
        "input_min": -1,
        "kp": 150,
        "damping_ratio": 1,
        "output_max": [0.05] * 3 + [0.5] * 3,
        "output_min": [-0.05] * 3 + [-0.5] * 3,
        "impedance_mode": "fixed",
        "control_delta": True,
        "interpolation": None,
    }
    new = normalise_controller_config(old, ["Panda"])
    assert new["body_parts"]["right"]["type"] == "OSC_POSE"
    assert new["body_parts"]["right"]["gripper"] == {"type": "GRIP"}


def test_robosuite_s_repeated_warnings_show_once() -> None:
    import logging

    from phirl.tasks.robosuite_tasks import ONCE_EACH

    ONCE_EACH.seen.clear()  # as in a fresh process
    records: list[logging.LogRecord] = []

    class Keep(logging.Handler):
        def emit(self, record: logging.LogRecord) -> None:
            records.append(record)

    logger = logging.getLogger("robosuite_logs")
    keep = Keep()
    logger.addHandler(keep)
    try:
        for _ in range(3):
            make_env("lift", horizon=5).close()
    finally:
        logger.removeHandler(keep)
    controller = [r.getMessage() for r in records if "does not have this component" in r.getMessage()]
    assert controller and len(controller) == len(set(controller))  # each part's warning, once
    # a message robosuite gives once per env would have come three times
    assert len(controller) == len({m.split('"')[1] for m in controller})
