"""Grouped subprocess envs: the same numbers as one process per env, on fewer processes."""

from functools import partial
from pathlib import Path

import numpy as np
import pytest
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import SubprocVecEnv

from phirl.common.vec_env import GroupedSubprocVecEnv, _groups, available_cores
from phirl.tasks import make_env

# A partial of a library function: the subprocesses can import phirl, not this test module.
_fastlift = partial(make_env, "fastlift")


def _roll(venv, steps: int, seed: int) -> list[tuple]:  # type: ignore[no-untyped-def]
    """Obs, rewards, dones and the episodes' terminal observations for seeded random actions."""
    rng = np.random.default_rng(seed)
    out = [(venv.reset(), None, None, None)]
    for _ in range(steps):
        actions = rng.uniform(-1, 1, size=(venv.num_envs, *venv.action_space.shape))
        obs, rews, dones, infos = venv.step(actions)
        terminal = [info.get("terminal_observation") for info in infos]
        out.append((obs, rews, dones, terminal))
    return out


@pytest.mark.parametrize("processes", [2, 3])
def test_grouped_envs_give_one_process_per_env_s_numbers(processes: int) -> None:
    reference = make_vec_env(_fastlift, n_envs=5, seed=7, vec_env_cls=SubprocVecEnv)
    grouped = make_vec_env(
        _fastlift, n_envs=5, seed=7, vec_env_cls=GroupedSubprocVecEnv, vec_env_kwargs={"processes": processes}
    )
    try:
        assert [len(g) for g in grouped.groups] == [len(g) for g in _groups(5, processes)]
        a, b = _roll(reference, 130, seed=1), _roll(grouped, 130, seed=1)  # past the 100-step episode end
        for (oa, ra, da, ta), (ob, rb, db, tb) in zip(a, b, strict=True):
            np.testing.assert_array_equal(oa, ob)
            if ra is not None:
                np.testing.assert_array_equal(ra, rb)
                np.testing.assert_array_equal(da, db)
                for x, y in zip(ta, tb, strict=True):
                    assert (x is None) == (y is None)
                    if x is not None:
                        np.testing.assert_array_equal(x, y)
        assert any(d.any() for _, _, d, _ in a[1:])  # episodes did end (and auto-reset) on the way
        assert grouped.get_attr("spec", indices=[4, 0])[0].id == reference.get_attr("spec")[0].id
        assert grouped.env_is_wrapped(Monitor) == reference.env_is_wrapped(Monitor) == [True] * 5
        grouped.set_attr("probe", 3, indices=[1, 4])
        assert grouped.get_attr("probe", indices=[4, 1]) == [3, 3] and grouped.has_attr("probe") is False
        assert grouped.env_method("get_wrapper_attr", "probe", indices=[1]) == [3]
    finally:
        reference.close()
        grouped.close()


def test_subproc_vec_env_seeds_as_make_vec_env_without_torch_in_the_env_processes() -> None:
    from phirl.common.vec_env import subproc_vec_env

    reference = make_vec_env(_fastlift, n_envs=4, seed=7, vec_env_cls=SubprocVecEnv)
    ours = subproc_vec_env(_fastlift, 4, seed=7, processes=2)
    try:
        for (oa, ra, da, _), (ob, rb, db, _) in zip(
            _roll(reference, 120, 1), _roll(ours, 120, 1), strict=True
        ):
            np.testing.assert_array_equal(oa, ob)
            if ra is not None:
                np.testing.assert_array_equal(ra, rb)
                np.testing.assert_array_equal(da, db)
        samples = ours.env_method("get_wrapper_attr", "action_space")
        assert [s.sample().tolist() for s in samples] == [
            s.sample().tolist() for s in reference.env_method("get_wrapper_attr", "action_space")
        ]  # action spaces seeded seed + i, as SB3 seeds them
        for process in ours.processes:  # nothing in an env process loaded torch (about 180 MB)
            maps = Path(f"/proc/{process.pid}/maps")
            if maps.exists():
                assert "libtorch" not in maps.read_text()
    finally:
        reference.close()
        ours.close()


def test_groups_are_contiguous_and_even() -> None:
    assert _groups(8, 3) == [[0, 1], [2, 3, 4], [5, 6, 7]]
    assert _groups(2, 2) == [[0], [1]]


def test_available_cores_reads_the_cgroup_quota(tmp_path: Path) -> None:
    affinity = available_cores(tmp_path / "none")
    assert affinity >= 1
    (tmp_path / "cpu.max").write_text("150000 100000\n")  # --cpus=1.5
    assert available_cores(tmp_path) == min(affinity, 2)
    (tmp_path / "cpu.max").write_text("max 100000\n")
    assert available_cores(tmp_path) == affinity
    (tmp_path / "cpu.max").write_text("50000 100000\n")
    assert available_cores(tmp_path) == 1


def _tilted_policy(obs: np.ndarray) -> np.ndarray:
    """A deterministic policy whose episodes differ from seed to seed."""
    return np.tanh(obs[:4] * 3.0 - 0.5).astype(np.float32)


def test_episode_pool_plays_the_same_episodes_as_one_env() -> None:
    from phirl.common.vec_env import EpisodePool
    from phirl.evaluate import evaluate, evaluate_in_pool

    seeds = [2_000_000_000 + i for i in range(7)]
    env = _fastlift()
    one = evaluate(env, _tilted_policy, seeds)
    env.close()
    pool = EpisodePool(_fastlift, processes=3)
    finished: list[int] = []
    try:
        spread = evaluate_in_pool(pool, _tilted_policy, seeds, on_episode=finished.append)
        again = evaluate_in_pool(pool, _tilted_policy, seeds[:2])  # the pool is reusable
    finally:
        pool.close()
    assert spread.returns == one.returns  # exactly: the same episodes, in seed order
    assert spread.successes == one.successes
    assert spread.seeds == seeds
    assert len(set(one.returns)) > 1  # the seeds give different episodes
    assert finished == list(range(1, 8))
    assert again.returns == one.returns[:2]
    with pytest.raises(RuntimeError, match="closed"):
        pool.run(_tilted_policy, seeds)


def test_episode_pool_stays_in_step_after_a_failing_policy() -> None:
    from phirl.common.vec_env import EpisodePool

    seeds = [2_000_000_000 + i for i in range(4)]
    calls = {"n": 0}

    def failing(obs: np.ndarray) -> np.ndarray:
        calls["n"] += 1
        if calls["n"] == 30:
            raise RuntimeError("policy failed")
        return _tilted_policy(obs)

    pool = EpisodePool(_fastlift, processes=2)
    try:
        with pytest.raises(RuntimeError, match="policy failed"):
            pool.run(failing, seeds)
        again = pool.run(_tilted_policy, seeds)  # every owed answer was read: no stale replies
    finally:
        pool.close()
    env = _fastlift()
    from phirl.evaluate import evaluate

    assert [r for r, _ in again] == evaluate(env, _tilted_policy, seeds).returns
    env.close()


@pytest.mark.parametrize("processes", [1, 3])
def test_episodes_played_inside_the_pool_are_one_env_s_episodes(processes: int) -> None:
    """``run_in_workers``: each process plays whole episodes with the NumPy policy's mean action;
    the per-seed numbers are a sequential evaluation's with that policy, for any process count."""
    from phirl.common.collector import NumpyPolicy
    from phirl.common.vec_env import EpisodePool
    from phirl.evaluate import evaluate, evaluate_in_workers

    env = _fastlift()
    low, high = env.action_space.low, env.action_space.high
    params = NumpyPolicy.random_params(env.observation_space.shape[0], low.shape[0], seed=3)
    policy = NumpyPolicy(params)
    seeds = [2_000_000_000 + i for i in range(5)]

    def act(obs: np.ndarray) -> np.ndarray:
        return np.clip(policy.mean(np.asarray(obs, np.float32)[None])[0], low, high)

    one = evaluate(env, act, seeds)
    env.close()
    pool = EpisodePool(_fastlift, processes=processes)
    finished: list[int] = []
    try:
        inside = evaluate_in_workers(pool, params, seeds, on_episode=finished.append)
        stepped = pool.run(act, seeds)
    finally:
        pool.close()
    assert inside.returns == one.returns and inside.successes == one.successes
    assert inside.seeds == seeds
    assert [r for r, _ in stepped] == one.returns  # the pool is in step after in-process episodes
    assert len(set(one.returns)) > 1
    assert finished == [1, 2, 3, 4, 5]
    with pytest.raises(RuntimeError, match="closed"):
        pool.run_in_workers(params, seeds)


def test_an_env_that_cannot_be_built_is_a_clear_error() -> None:
    bad = partial(make_env, "fastlift", no_such_option=1)
    with pytest.raises(ValueError, match=r"could not build its envs: TypeError: .*no_such_option"):
        GroupedSubprocVecEnv([_fastlift, bad, _fastlift], processes=3)
