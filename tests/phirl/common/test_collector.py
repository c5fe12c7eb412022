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
