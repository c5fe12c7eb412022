import gymnasium as gym
import numpy as np
import pytest

import phirl.tasks  # noqa: F401  (registers the envs)
from phirl.tasks import FASTLIFT_ID, make_env, resolve_task
from phirl.tasks import fastlift as fl


def test_registered_and_resolvable() -> None:
    env = gym.make(FASTLIFT_ID)
    assert env.observation_space.shape == (fl.OBS_DIM,)
    assert env.action_space.shape == (4,)
    assert resolve_task("fastlift").env_id == FASTLIFT_ID
    with pytest.raises(ValueError, match="unknown task"):
        resolve_task("no-such-task")


def test_reset_with_seed_is_deterministic() -> None:
    a, b = make_env("fastlift"), make_env("fastlift")
    oa, _ = a.reset(seed=7)
    ob, _ = b.reset(seed=7)
    np.testing.assert_array_equal(oa, ob)
    oc, _ = a.reset(seed=8)
    assert not np.array_equal(oa, oc)


def test_time_limit_is_truncation_not_termination() -> None:
    env = fl.FastLiftEnv(horizon=5)
    env.reset(seed=0)
    flags = [env.step(np.zeros(4, dtype=np.float32))[2:4] for _ in range(5)]
    assert flags[:4] == [(False, False)] * 4
    assert flags[4] == (False, True)


def grasp_and_lift(env: fl.FastLiftEnv) -> list[dict]:
    """Drive straight to the cube with privileged state, close, lift (until terminated, if ever).

    Each step's info also carries ``terminated``.
    """
    infos = []
    for _ in range(60):
        s = env.get_state()
        delta = s[4:7] - s[0:3]
        if s[8] < 0.5 and np.linalg.norm(delta) > 0.004:
            a = np.r_[np.clip(delta / fl.MAX_STEP, -1, 1), -1.0]
        elif s[8] < 0.5:
            a = np.array([0, 0, 0, 1.0])
        else:
            a = np.array([0, 0, 1.0, 1.0])
        _, _, terminated, _, info = env.step(a.astype(np.float32))
        infos.append({**info, "terminated": terminated})
        if terminated:
            break
    return infos


def test_grasp_lift_succeeds_and_release_drops_the_cube() -> None:
    env = fl.FastLiftEnv(horizon=200)
    env.reset(seed=3)
    infos = grasp_and_lift(env)
    assert any(i["grasped"] for i in infos)
    assert infos[-1]["is_success"]
    assert env.progress() == 100.0
    # fingers stop at the cube's width while holding it
    assert env.get_state()[3] == pytest.approx(fl.CUBE_APERTURE)
    for _ in range(15):
        env.step(np.array([0, 0, 0, -1.0], dtype=np.float32))
    s = env.get_state()
    assert s[8] == 0.0 and s[6] == pytest.approx(fl.CUBE_HALF)
    assert not env.is_success()


def test_terminate_on_success_ends_on_the_first_successful_step() -> None:
    default = fl.FastLiftEnv(horizon=200)
    default.reset(seed=3)
    assert all(not default.step(a)[2] for a in [np.zeros(4, dtype=np.float32)] * 3)

    env = fl.FastLiftEnv(horizon=200, terminate_on_success=True)
    env.reset(seed=3)
    flags = [(i["terminated"], i["is_success"]) for i in grasp_and_lift(env)]
    assert flags[-1] == (True, True) and len(flags) < 60
    assert all(not t and not ok for t, ok in flags[:-1])


def test_empty_close_does_not_grasp() -> None:
    env = fl.FastLiftEnv()
    env.reset(seed=0)
    for _ in range(5):
        _, _, _, _, info = env.step(np.array([0, 0, 0, 1.0], dtype=np.float32))
    assert not info["grasped"]
    assert env.get_state()[3] == 0.0


def test_progress_oracle_stages() -> None:
    s = np.zeros(fl.STATE_DIM)
    s[0:3] = [0.3, 0.0, fl.CUBE_HALF]  # 0.3 m away: no reach progress yet
    s[4:7] = [0.0, 0.0, fl.CUBE_HALF]
    assert fl.progress_from_state(s) == pytest.approx(0.0)
    s[0] = 0.15
    assert fl.progress_from_state(s) == pytest.approx(20.0)
    s[0], s[8] = 0.0, 1.0
    assert fl.progress_from_state(s) == pytest.approx(60.0)
    s[6] = 0.03
    assert fl.progress_from_state(s) == pytest.approx(80.0)
    s[6] = 0.05
    assert fl.progress_from_state(s) == 100.0


def test_state_round_trip_reproduces_observation() -> None:
    env = fl.FastLiftEnv()
    env.reset(seed=1)
    for _ in range(7):
        obs, *_ = env.step(env.action_space.sample())
    state = env.get_state()
    other = fl.FastLiftEnv()
    other.reset(seed=99)
    np.testing.assert_array_equal(other.set_state(state), obs)


def test_shaped_reward_matches_robosuite_formula() -> None:
    env = fl.FastLiftEnv()
    env.reset(seed=0)
    _, r, *_ = env.step(np.zeros(4, dtype=np.float32))
    s = env.get_state()
    d = np.linalg.norm(s[0:3] - s[4:7])
    assert r == pytest.approx((1 - np.tanh(10 * d)) / 2.25)


def test_render_state_draws_cube_and_fingers() -> None:
    env = fl.FastLiftEnv(horizon=200)
    env.reset(seed=3)
    start = env.render_frame(size=128)
    assert start.shape == (128, 128, 3) and start.dtype == np.uint8
    red = (start[..., 0] > 180) & (start[..., 1] < 80)
    assert red.sum() > 50  # the cube, red while on the table
    grasp_and_lift(env)
    held = env.get_state()
    held[2], held[6] = 0.10, 0.10  # held 10 cm up (the helper lifts to the workspace's top)
    lifted = fl.render_state(held, 128)
    green = (lifted[..., 1] > 150) & (lifted[..., 0] < 100)
    assert green.sum() > 50 and ((lifted[..., 0] > 180) & (lifted[..., 1] < 80)).sum() == 0
    assert not np.array_equal(start, lifted)
