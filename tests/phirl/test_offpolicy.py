"""The off-policy generator (``learner: sac``): relabelled replay samples, log pi, rounds, resume."""

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from phirl.offpolicy import SACTrainer
from phirl.train import OnlineConfig, SACConfig, TrainConfig, Trainer, make_trainer
from tests.phirl.tiny import tiny_config

#: 2 envs x 64 steps a round, updates from the second round on.
SMALL = SACConfig(steps_per_round=64, learning_starts=128, batch_size=64, gradient_steps=1, net_arch=(32, 32))


def sac_config(files: tuple[Path, Path], algo: str = "airl", **kw: object) -> TrainConfig:
    return tiny_config(files, algo=algo, **{"learner": "sac", "sac": SMALL, "total_steps": 512, **kw})


def test_make_trainer_builds_the_learner_the_config_names(tmp_path: Path, mh_files) -> None:
    trainer = make_trainer(sac_config(mh_files), tmp_path)
    try:
        assert isinstance(trainer, SACTrainer) and type(trainer.model).__name__ == "SAC"
    finally:
        trainer.close()
    with pytest.raises(ValueError, match="make_trainer"):
        Trainer(sac_config(mh_files), tmp_path / "b")
    with pytest.raises(ValueError, match="learner must be one of"):
        make_trainer(sac_config(mh_files, learner="td3"), tmp_path / "c")


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"collector": "workers"}, "cannot be used with learner 'sac'"),
        ({"online": OnlineConfig(every=1)}, "online labelling is a PPO option"),
        ({"bc_epochs": 2}, "bc_epochs"),
        ({"sac": SACConfig(steps_per_round=0)}, "steps_per_round"),
    ],
)
def test_what_sac_cannot_do_is_refused_clearly(tmp_path: Path, mh_files, change: dict, message: str) -> None:
    algo = "phirl" if "online" in change else "airl"
    with pytest.raises(ValueError, match=message):
        make_trainer(sac_config(mh_files, algo=algo, **change), tmp_path)


def test_log_pi_is_the_squashed_gaussian_s_own(tmp_path: Path, mh_files) -> None:
    trainer = make_trainer(sac_config(mh_files), tmp_path)
    try:
        obs = torch.as_tensor(trainer.expert.obs[:32], dtype=torch.float32)
        with torch.no_grad():
            acts, sb3_log_prob = trainer.model.policy.actor.action_log_prob(obs)
        ours = trainer.log_pi(obs, acts)  # the env's action space is [-1, 1]: scaling is the identity
        assert torch.allclose(ours, sb3_log_prob, atol=1e-4)
        # a demo's action on the bound (|a| = 1) still has a finite log-probability
        edge = torch.ones((4, acts.shape[1]))
        assert torch.isfinite(trainer.log_pi(obs[:4], edge)).all()
    finally:
        trainer.close()


def test_replay_samples_carry_the_learner_s_reward_at_sampling_time(tmp_path: Path, mh_files) -> None:
    trainer = make_trainer(sac_config(mh_files, total_steps=256, eval_every=0, eval_episodes=0), tmp_path)
    try:
        trainer.run()
        buf = trainer.model.replay_buffer
        trainer.reward_stats.mean, trainer.reward_stats.var = 2.0, 4.0  # scale: (r - 2) / 2
        np.random.seed(0)
        first = buf.sample(64)
        obs, nxt = first.observations, first.next_observations
        with torch.no_grad():
            f = trainer.reward_net.f(obs, nxt, first.dones.reshape(-1)).numpy()
        assert not trainer.config.airl.entropy_in_reward  # AIRL's reward is f alone
        np.testing.assert_allclose(first.rewards.numpy().reshape(-1), (f - 2.0) / 2.0, rtol=1e-5, atol=1e-5)
        # the reward net changes: the same transitions are judged by the new reward
        with torch.no_grad():
            for p in trainer.reward_net.parameters():
                p.add_(0.5)
        np.random.seed(0)
        again = buf.sample(64)
        assert torch.equal(again.observations, obs)
        with torch.no_grad():
            f2 = trainer.reward_net.f(obs, nxt, first.dones.reshape(-1)).numpy()
        assert not np.allclose(f2, f)
        np.testing.assert_allclose(again.rewards.numpy().reshape(-1), (f2 - 2.0) / 2.0, rtol=1e-5, atol=1e-5)
    finally:
        trainer.close()


def test_the_entropy_term_is_computed_only_for_a_reward_that_reads_it(tmp_path: Path, mh_files) -> None:
    from phirl.algos.airl import AIRLConfig

    cfg = sac_config(mh_files, total_steps=256, eval_every=0, eval_episodes=0, normalize_reward=False)
    cfg.airl = AIRLConfig(disc_batch_size=64, entropy_in_reward=True)
    trainer = make_trainer(cfg, tmp_path)
    try:
        trainer.run()
        np.random.seed(2)
        got = trainer.model.replay_buffer.sample(32)
        with torch.no_grad():
            f = trainer.reward_net.f(got.observations, got.next_observations, got.dones.reshape(-1))
        acts = torch.as_tensor(trainer.model.policy.unscale_action(got.actions.numpy()))
        log_pi = trainer.log_pi(got.observations, acts)
        want = (f - log_pi).numpy()  # f - log pi, log pi of the stored action under today's actor
        np.testing.assert_allclose(got.rewards.numpy().reshape(-1), want, rtol=1e-4, atol=1e-4)
        # AIRL's plain f (the default), Pref, Rank2Reward, the env's: no actor pass per minibatch
        trainer.learner.config.entropy_in_reward = False

        def never(*_: object) -> torch.Tensor:
            raise AssertionError("log pi computed for a reward that does not read it")

        trainer.log_pi = never  # type: ignore[method-assign]
        trainer.model.replay_buffer.sample(32)
    finally:
        trainer.close()


def test_sac_on_the_env_reward_samples_the_env_s_rewards(tmp_path: Path, mh_files) -> None:
    cfg = sac_config(
        mh_files, algo="ppo", total_steps=256, eval_every=0, eval_episodes=0, normalize_reward=False
    )
    trainer = make_trainer(cfg, tmp_path)
    try:
        trainer.run()
        buf = trainer.model.replay_buffer
        np.random.seed(1)
        got = buf.sample(32)
        np.random.seed(1)
        buf.reward_fn = None  # SB3's own buffer: the stored env rewards
        stored = buf.sample(32)
        assert torch.equal(got.observations, stored.observations)
        np.testing.assert_allclose(got.rewards.numpy(), stored.rewards.numpy(), rtol=1e-6)
    finally:
        trainer.close()


def test_a_sac_run_logs_its_rounds_and_resumes_with_its_replay_buffer(tmp_path: Path, mh_files) -> None:
    cfg = sac_config(mh_files, total_steps=512, checkpoint_every=2)
    trainer = make_trainer(cfg, tmp_path)
    try:
        summary = trainer.run()
    finally:
        trainer.close()
    assert summary["learner"] == "sac" and summary["steps"] == 512 and summary["rounds"] == 4
    lines = [json.loads(x) for x in (tmp_path / "metrics.jsonl").read_text().splitlines()]
    assert [x["round"] for x in lines] == [1, 2, 3, 4]
    # 128 steps a round (2 envs x 64); updates after each vec step once past learning_starts (128)
    assert [x["sac_updates"] for x in lines] == [0, 64, 64, 64]
    assert all(np.isfinite(x["disc_loss"]) for x in lines)
    assert lines[1]["eval_success"] is not None  # eval_every 2
    assert (tmp_path / "checkpoint" / "replay_buffer.pkl").exists()

    again = make_trainer(sac_config(mh_files, total_steps=768, checkpoint_every=2), tmp_path)
    try:
        again.load_checkpoint()
        assert again.round == 4 and again.model.num_timesteps == 512
        assert again.model.replay_buffer.size() * 2 == 512  # every transition of the first run
        assert again.model.replay_buffer.reward_fn is not None
        resumed = again.run(resume=True)
    finally:
        again.close()
    assert resumed["steps"] == 768
    rounds = [json.loads(x)["round"] for x in (tmp_path / "metrics.jsonl").read_text().splitlines()]
    assert rounds == [1, 2, 3, 4, 5, 6]
