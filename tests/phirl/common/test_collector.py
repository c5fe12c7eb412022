"""Rollouts collected in the env processes: the same transitions, values and log-probabilities
that SB3's policy gives, and what the trainer's buffer needs."""

import numpy as np
import torch
from stable_baselines3 import PPO

from phirl.common.collector import NumpyPolicy, policy_params, rollout, supports
from phirl.tasks import make_env


def _model() -> PPO:
    return PPO(
        "MlpPolicy",
        make_env("fastlift"),
        policy_kwargs={"net_arch": [64, 64], "log_std_init": -0.5},
        device="cpu",
        seed=0,
    )


def test_numpy_policy_matches_sb3_s() -> None:
    model = _model()
    assert supports(model) is None
    policy = NumpyPolicy(policy_params(model.policy))
    obs = np.random.default_rng(0).normal(size=(6, 11)).astype(np.float32)
    actions, log_prob = policy.sample(obs, np.random.default_rng(1))
    with torch.no_grad():
        t = torch.as_tensor(obs)
        mean = model.policy.get_distribution(t).distribution.mean.numpy()
        values = model.policy.predict_values(t).numpy()[:, 0]
        _, sb3_log_prob, _ = model.policy.evaluate_actions(t, torch.as_tensor(actions))
    np.testing.assert_allclose(policy.mean(obs), mean, atol=1e-6)
    np.testing.assert_allclose(policy.value(obs), values, atol=1e-5)
    np.testing.assert_allclose(log_prob, sb3_log_prob.numpy(), atol=1e-5)
    assert np.abs(actions - mean).max() > 0.1  # sampled, not the mean


def test_rollout_replays_step_for_step_and_bootstraps_truncations() -> None:
    """Stepping fresh envs with the rollout's (clipped) actions reproduces its observations,
    rewards and ends; at a time-limit end the reward's bootstrap is gamma * V(terminal obs)."""
    model = _model()
    params = policy_params(model.policy)
    policy = NumpyPolicy(params)
    envs = [make_env("fastlift") for _ in range(2)]
    first = np.stack([env.reset(seed=10 + i)[0] for i, env in enumerate(envs)])
    state = {"obs": first.astype(np.float32), "starts": np.ones(2, dtype=np.float32), "returns": np.zeros(2)}
    # past the 100-step horizon
    out = rollout(envs, state, params, 130, seeds=[(0, 0, 0), (0, 0, 1)], gamma=0.9)
    replay = [make_env("fastlift") for _ in range(2)]
    obs = np.stack([env.reset(seed=10 + i)[0] for i, env in enumerate(replay)])
    ended = 0
    starts = [1.0, 1.0]  # an episode starts at each env's first step and after each end
    for t in range(130):
        np.testing.assert_array_equal(out["obs"][t], obs)
        assert list(out["starts"][t]) == starts
        starts = [0.0, 0.0]
        np.testing.assert_allclose(out["values"][t], policy.value(obs), atol=1e-6)
        clipped = np.clip(out["actions"][t], -1, 1)
        for i, env in enumerate(replay):
            o, r, term, trunc, _ = env.step(clipped[i])
            assert out["rewards"][t, i] == r
            np.testing.assert_array_equal(out["next_obs"][t, i], o)
            assert out["terminated"][t, i] == float(term)
            if term or trunc:
                ended += 1
                expected = (
                    0.9 * policy.value(np.asarray(o, dtype=np.float32)[None])[0]
                    if trunc and not term
                    else 0.0
                )
                assert abs(out["bootstrap"][t, i] - expected) < 1e-6
                o, _ = env.reset()
                starts[i] = 1.0
            else:
                assert out["bootstrap"][t, i] == 0.0
            obs[i] = o
    assert ended >= 2 and len(out["episodes"]) == ended
    assert list(out["last_starts"]) == starts
    np.testing.assert_array_equal(out["last_obs"], obs)
    np.testing.assert_array_equal(state["obs"], obs)  # the next rollout continues from here


def test_worker_rollouts_fill_the_buffer_as_sb3_s_collect_rollouts_does() -> None:
    """The "workers" collector is SB3's collection moved into the env processes: with the action
    noise made negligible (std e^-12), both fill PPO's buffer with the same observations, actions,
    rewards (time-limit bootstrap included), episode starts and values, log-probabilities of the
    same law, and leave the same last observations: only the noise draws differ between them."""
    from phirl.common.collector import WorkerCollector
    from phirl.common.vec_env import subproc_vec_env

    def model(venv: object) -> PPO:
        return PPO(
            "MlpPolicy",
            venv,
            n_steps=130,  # past fastlift's 100-step horizon: truncations and resets
            batch_size=130,
            policy_kwargs={"net_arch": [64, 64], "log_std_init": -12.0},
            device="cpu",
            seed=0,
        )

    def fastlift() -> object:
        return make_env("fastlift")

    venvs = [subproc_vec_env(fastlift, 4, seed=3, processes=2) for _ in range(2)]
    try:
        sb3, ours = model(venvs[0]), model(venvs[1])
        ours.policy.load_state_dict(sb3.policy.state_dict())
        _, callback = sb3._setup_learn(130 * 4, callback=None)
        sb3.collect_rollouts(sb3.env, callback, sb3.rollout_buffer, n_rollout_steps=130)
        ours._setup_learn(130 * 4, callback=None)
        collector = WorkerCollector(venvs[1], ours, n_steps=130, seed=0, lag=0)
        collector.start(ours, 0)
        got = collector.collect(more=False)
    finally:
        for venv in venvs:
            venv.close()
    a, b = sb3.rollout_buffer, ours.rollout_buffer
    np.testing.assert_allclose(b.observations, a.observations, atol=1e-4)
    np.testing.assert_allclose(b.actions, a.actions, atol=1e-4)
    np.testing.assert_allclose(b.rewards, a.rewards, atol=1e-4)
    np.testing.assert_array_equal(b.episode_starts, a.episode_starts)
    assert b.episode_starts[1:].sum() == 4  # each env's episode ended once, at step 100
    np.testing.assert_allclose(b.values, a.values, atol=1e-4)
    # A log-probability holds its own noise draw: -0.5 |z|^2 - sum(log std) - k/2 log(2 pi) for
    # k action dimensions, whose mean over draws is k (12 - 0.5 log(2 pi)) - k/2 (|z|^2 is
    # chi-squared with k degrees).
    k = a.actions.shape[-1]
    top = k * (12.0 - 0.5 * np.log(2 * np.pi))
    for log_probs in (a.log_probs, b.log_probs):
        assert log_probs.max() <= top + 1e-3
        assert abs(log_probs.mean() - (top - k / 2)) < 0.3
    np.testing.assert_allclose(ours._last_obs, sb3._last_obs, atol=1e-4)
    np.testing.assert_array_equal(ours._last_episode_starts, sb3._last_episode_starts)
    assert ours.num_timesteps == sb3.num_timesteps == 520
    assert len(got.episode_returns) == 4
    bootstrap = b.rewards.reshape(-1) - got.transitions.env_rewards
    assert np.count_nonzero(np.abs(bootstrap) > 1e-4) == 4  # gamma V(terminal obs), at the 4 truncations
