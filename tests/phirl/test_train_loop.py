"""The training loop's contract: outputs, metrics, relabelled rewards, checkpoints and resume."""

import json
import shutil
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch

from phirl.demos.hdf5 import Demo, DemoDataset
from phirl.evaluate import FINAL_FIRST_SEED, SELECTION_FIRST_SEED, SeedOverlapError
from phirl.labels.progress import DemoProgress, Segment, equal_segments
from phirl.train import (
    OnlineConfig,
    PPOConfig,
    TrainConfig,
    Trainer,
    choose_annotated,
    has_checkpoint,
    label_set_hash,
)
from tests.phirl.tiny import TINY, tiny_config

config = tiny_config


def test_phirl_run_writes_every_artefact(tmp_path: Path, mh_files) -> None:
    summary = Trainer(config(mh_files), tmp_path).run()
    for name in ("config.json", "metrics.jsonl", "summary.json", "reward_net.pt", "policy.zip"):
        assert (tmp_path / name).exists(), name
    lines = [json.loads(x) for x in (tmp_path / "metrics.jsonl").read_text().splitlines()]
    assert [ln["round"] for ln in lines] == [1, 2, 3, 4]
    assert [ln["steps"] for ln in lines] == [512, 1024, 1536, 2048]
    for key in (
        "disc_loss",
        "disc_acc",
        "align_delta",
        "align_magnitude",
        "align_potential",
        "align_completion",
    ):
        assert all(np.isfinite(ln[key]) for ln in lines), key
    assert "eval_return" in lines[1] and "eval_return" not in lines[0]
    assert summary["eval_episodes"] == 3 and len(summary["eval_returns"]) == 3
    assert 0.0 <= summary["eval_success"] <= 1.0
    # 20% of 36 demos, all labelled -> 7 annotated demos, traced by name and hash
    assert len(summary["annotated_demos"]) == 7
    assert len(summary["label_hash"]) == 64
    # which scenes were evaluated: final, selection (keep_best) and demo seeds, all apart
    assert summary["eval_seeds"] == {"first": FINAL_FIRST_SEED, "count": 3}
    assert summary["selection_seeds"] == {"first": SELECTION_FIRST_SEED, "count": 2}
    assert summary["demo_seeds"] == list(range(36))  # the mh fixture: generate_fastlift(seed=0)
    final = set(range(FINAL_FIRST_SEED, FINAL_FIRST_SEED + 3))
    selection = set(range(SELECTION_FIRST_SEED, SELECTION_FIRST_SEED + 2))
    assert not final & selection and not final & set(summary["demo_seeds"])
    assert not selection & set(summary["demo_seeds"])
    assert json.loads((tmp_path / "summary.json").read_text())["eval_seeds"] == summary["eval_seeds"]


def test_airl_needs_no_labels(tmp_path: Path, mh_files) -> None:
    summary = Trainer(config(mh_files, algo="airl", labels=None), tmp_path).run()
    assert summary["label_hash"] is None
    line = json.loads((tmp_path / "metrics.jsonl").read_text().splitlines()[0])
    assert "align_delta" not in line


def test_ppo_trains_on_the_learned_reward(tmp_path: Path, mh_files) -> None:
    trainer = Trainer(
        config(mh_files, algo="airl", total_steps=512, eval_every=0, checkpoint_every=0), tmp_path
    )
    seen = {}
    original = trainer._relabel

    def spy(generated, env_rewards):
        out = original(generated, env_rewards)
        seen["buffer"] = trainer.model.rollout_buffer.rewards.copy()
        raw = trainer.learner.policy_reward(generated, trainer.model.rollout_buffer.log_probs.reshape(-1))
        stats = trainer.reward_stats  # normalize_reward (the default): scaled by running statistics
        seen["expected"] = ((raw - stats.mean) / np.sqrt(stats.var + 1e-8)).reshape(env_rewards.shape)
        seen["env"] = env_rewards
        return out

    trainer._relabel = spy
    trainer.run()
    # the buffer holds the learned reward, plus gamma * V(s_T) at each time-limit truncation
    diff = seen["buffer"] - seen["expected"]
    assert not np.allclose(seen["buffer"], seen["env"])
    ends = np.abs(diff) > 1e-5
    assert ends.sum() == 2 * (256 // 100)  # exactly the truncated steps carry the bootstrap


def test_resume_continues_from_the_checkpoint(tmp_path: Path, mh_files) -> None:
    first = Trainer(config(mh_files, total_steps=1024), tmp_path)
    first.run()
    assert (tmp_path / "checkpoint" / "policy.zip").exists()
    saved = {k: v.clone() for k, v in first.reward_net.state_dict().items()}

    again = Trainer(config(mh_files, total_steps=2048), tmp_path)
    again.load_checkpoint()
    assert again.round == 2 and again.model.num_timesteps == 1024
    for k, v in again.reward_net.state_dict().items():
        assert torch.equal(v, saved[k]), k
    summary = again.run(resume=True)
    assert summary["steps"] == 2048
    rounds = [json.loads(x)["round"] for x in (tmp_path / "metrics.jsonl").read_text().splitlines()]
    assert rounds == [1, 2, 3, 4]


def test_annotated_fraction_is_seeded_and_bounded(mh_files, mh_dataset) -> None:
    from phirl.labels.reference_json import read_labels

    labels, _ = read_labels(mh_files[1])
    a = choose_annotated(mh_dataset, labels, 0.5, seed=3)
    assert len(a) == 18
    assert a.keys() == choose_annotated(mh_dataset, labels, 0.5, seed=3).keys()
    assert a.keys() != choose_annotated(mh_dataset, labels, 0.5, seed=4).keys()
    # paired variants: a seed's smaller share is inside its larger one
    small, big = (
        choose_annotated(mh_dataset, labels, 0.2, seed=3),
        choose_annotated(mh_dataset, labels, 1.0, seed=3),
    )
    assert len(small) == 7 and set(small) < set(a) < set(big)
    assert label_set_hash(a) == label_set_hash(dict(reversed(list(a.items()))))
    few = dict(list(labels.items())[:3])
    with pytest.raises(ValueError, match="only 3 have labels"):
        choose_annotated(mh_dataset, few, 0.5, seed=0)


def test_bad_configs_are_rejected(mh_files) -> None:
    with pytest.raises(ValueError, match="unknown algo"):
        Trainer(config(mh_files, algo="nope"), "unused")
    with pytest.raises(ValueError, match="needs progress labels"):
        Trainer(config(mh_files, labels=None), "unused")
    with pytest.raises(ValueError, match=r"unknown fields \['bogus'\]"):
        TrainConfig.from_dict({"bogus": 1})


def test_evaluation_seeds_in_demos_scenes_are_refused_before_training(
    tmp_path: Path, mh_files, monkeypatch: pytest.MonkeyPatch
) -> None:
    import phirl.train

    def never(*_a, **_k):  # type: ignore[no-untyped-def]
        raise AssertionError("built an env or a learner before checking the seeds")

    monkeypatch.setattr(phirl.train, "make_env", never)
    monkeypatch.setattr(Trainer, "make_learner", never)
    out = tmp_path / "run"
    # the mh fixture's demos were reset with seeds 0..35
    with pytest.raises(SeedOverlapError, match=r"evaluation seeds 30\.\.32 overlap 3 demo reset seeds"):
        Trainer(config(mh_files, eval_first_seed=30), out)
    with pytest.raises(SeedOverlapError, match=r"selection seeds 1\.\.2 overlap 2 demo reset seeds"):
        Trainer(config(mh_files, selection_first_seed=1), out)
    with pytest.raises(SeedOverlapError, match="overlap 2 selection seeds"):
        Trainer(config(mh_files, eval_first_seed=5000, selection_first_seed=5001), out)
    # online rollouts' training scenes (1_000_000 + seed * 10_000 + ...) must not reach them either
    with pytest.raises(SeedOverlapError, match="online rollouts"):
        Trainer(config(mh_files, eval_first_seed=1_000_010, online=OnlineConfig(every=1)), out)
    with pytest.raises(ValueError, match="eval_first_seed must be >= 0"):
        Trainer(config(mh_files, eval_first_seed=-1), out)
    assert not out.exists()


def test_demos_without_reset_seeds_are_warned_about(tmp_path: Path) -> None:
    from phirl.demos.generate import generate_fastlift
    from phirl.demos.hdf5 import write_dataset
    from phirl.evaluate import UnrecordedSeedsWarning

    ds = generate_fastlift("better", 3, seed=0)
    for d in ds.demos:
        d.reset_seed = None  # as an imported robomimic file
    write_dataset(tmp_path / "d.hdf5", ds)
    with pytest.warns(UnrecordedSeedsWarning, match="does not record its demos' reset seeds"):
        trainer = Trainer(TrainConfig(algo="airl", demos=str(tmp_path / "d.hdf5"), **TINY), tmp_path / "run")
    assert trainer.demo_seeds is None


def test_config_round_trips_through_json() -> None:
    cfg = TrainConfig(demos="x.hdf5", ppo=PPOConfig(net_arch=(32, 32)))
    back = TrainConfig.from_dict(json.loads(json.dumps(cfg.to_dict())))
    assert back == cfg


def test_bc_warm_start_is_logged_as_round_zero(tmp_path: Path, mh_files) -> None:
    trainer = Trainer(config(mh_files, algo="airl", labels=None, bc_epochs=3, checkpoint_every=0), tmp_path)
    before = [p.detach().clone() for p in trainer.model.policy.action_net.parameters()]
    trainer.run()
    lines = [json.loads(x) for x in (tmp_path / "metrics.jsonl").read_text().splitlines()]
    assert lines[0]["round"] == 0 and lines[0]["steps"] == 0
    assert np.isfinite(lines[0]["bc_loss"]) and "eval_success" in lines[0]
    assert [ln["round"] for ln in lines[1:]] == list(range(1, len(lines)))
    after = list(trainer.model.policy.action_net.parameters())
    assert not all(torch.equal(a, b) for a, b in zip(before, after, strict=True))


def test_expert_terminal_follows_the_env_by_default(tmp_path: Path) -> None:
    from phirl.demos.generate import generate_fastlift
    from phirl.demos.hdf5 import write_dataset

    for term in (False, True):
        path = tmp_path / f"d{term}.hdf5"
        ds = generate_fastlift("better", 3, seed=0, terminate_on_success=term)
        write_dataset(path, ds)
        trainer = Trainer(TrainConfig(algo="airl", demos=str(path), **TINY), tmp_path / f"run{term}")
        ends = np.cumsum([len(d) for d in ds.demos]) - 1
        expected = np.zeros(len(trainer.expert))
        if term:
            expected[ends] = 1.0
        np.testing.assert_array_equal(trainer.expert.terminated, expected)
        assert trainer.venv.envs[0].unwrapped.terminate_on_success is term


def test_same_seed_same_run(tmp_path: Path, mh_files) -> None:
    """Everything random is seeded: the reward net's initial weights too (they once were not)."""
    runs = []
    for name in ("a", "b"):
        Trainer(config(mh_files, total_steps=1024, eval_every=1), tmp_path / name).run()
        lines = [json.loads(x) for x in (tmp_path / name / "metrics.jsonl").read_text().splitlines()]
        runs.append([{k: v for k, v in ln.items() if k not in ("time_s", "fps")} for ln in lines])
    assert runs[0] == runs[1]


def test_reward_normalisation_and_best_policy(tmp_path: Path, mh_files) -> None:
    trainer = Trainer(config(mh_files, algo="airl", labels=None, eval_every=1), tmp_path)
    summary = trainer.run()
    stats = trainer.reward_stats
    assert stats.count > 1024  # every relabelled reward went into the statistics
    buf = trainer.model.rollout_buffer.rewards
    assert abs(float(buf.mean())) < 3.0  # what PPO saw last round, on the normalised scale
    lines = [json.loads(x) for x in (tmp_path / "metrics.jsonl").read_text().splitlines()]
    best = max(lines, key=lambda ln: (ln["eval_success"], ln["eval_return"]))
    assert summary["best_eval"] == {k: best[k] for k in ("round", "steps", "eval_success", "eval_return")}
    assert (tmp_path / "policy_best.zip").exists()


def test_online_rounds_label_the_policy_s_trajectories_into_the_alignment_set(
    tmp_path: Path, mh_files
) -> None:
    from phirl.labels.reference_json import read_labels
    from phirl.train import OnlineConfig

    cfg = config(mh_files, online=OnlineConfig(every=2, trajectories=2))
    trainer = Trainer(cfg, tmp_path)
    seen = []
    trainer.online.on_labelled = lambda rnd, ds, labels: seen.append(
        (rnd, [d.name for d in ds.demos], labels)
    )
    trainer.run()
    names = ["online_r2_0", "online_r2_1", "online_r4_0", "online_r4_1"]
    assert [(r, n) for r, n, _ in seen] == [(2, names[:2]), (4, names[2:])]
    data = trainer.learner.alignment.data
    assert data.num_demos == 7 + 4 and data.demo_names[-4:] == names  # 7 annotated demos + 4 online
    assert len(trainer.expert) == sum(len(d) for d in trainer.dataset.demos)  # never the expert demos
    for _, _, labels in seen:
        for lab in labels:
            assert len(lab.segments) == 10 and lab.meta["source"] == "model"
            assert all(0.0 <= s.end_progress <= 100.0 for s in lab.segments)
    stored, _ = read_labels(tmp_path / "online" / "labels_round_00004")
    assert sorted(stored) == names[2:]
    lines = [json.loads(x) for x in (tmp_path / "metrics.jsonl").read_text().splitlines()]
    assert [ln.get("online_trajectories") for ln in lines] == [None, 2.0, None, 4.0]

    with pytest.raises(ValueError, match="PHIRL option"):
        Trainer(config(mh_files, algo="airl", online=OnlineConfig(every=2)), tmp_path / "airl")


def test_a_run_stopped_between_the_checkpoint_s_renames_resumes_from_the_previous_one(
    tmp_path: Path, mh_files
) -> None:
    Trainer(config(mh_files, total_steps=1024), tmp_path).run()
    (tmp_path / "checkpoint").rename(tmp_path / "checkpoint.old")  # as if stopped mid-save
    assert has_checkpoint(tmp_path) and (tmp_path / "checkpoint" / "learner.pt").exists()
    summary = Trainer(config(mh_files, total_steps=2048), tmp_path).run(resume=True)
    assert summary["steps"] == 2048 and summary["rounds"] == 4
    rounds = [json.loads(x)["round"] for x in (tmp_path / "metrics.jsonl").read_text().splitlines()]
    assert rounds == [1, 2, 3, 4]  # its rounds kept, not started over
    shutil.rmtree(tmp_path / "checkpoint")
    assert not has_checkpoint(tmp_path)  # nothing to resume: a fresh start


def test_online_labels_come_back_on_resume(tmp_path: Path, mh_files) -> None:
    from phirl.train import OnlineConfig

    online = OnlineConfig(every=2, trajectories=1)
    Trainer(config(mh_files, total_steps=1024, online=online), tmp_path).run()  # rounds 1-2, checkpoint
    resumed = Trainer(config(mh_files, total_steps=2048, online=online), tmp_path)
    resumed.run(resume=True)
    assert sorted(resumed.online.labels) == ["online_r2_0", "online_r4_0"]
    assert resumed.learner.alignment.data.num_demos == 7 + 2


class _SlowPeople:
    """A label queue whose people label one handed-out trajectory per round, after a delay."""

    def __init__(self, delay: int) -> None:
        self.delay = delay
        self.handed: list[tuple[int, list[str]]] = []
        self.calls = 0
        self.queue: list[Demo] = []
        self.done: dict[str, DemoProgress] = {}

    def submit(self, round_: int, trajectories: DemoDataset) -> None:
        self.handed.append((round_, [d.name for d in trajectories.demos]))
        self.queue += trajectories.demos

    def collect(self) -> dict[str, DemoProgress]:
        self.calls += 1
        if self.calls > self.delay and self.queue:
            demo = self.queue.pop(0)
            bounds = equal_segments(len(demo), 10)
            values = np.linspace(0, 50, len(bounds))
            self.done[demo.name] = DemoProgress(
                demo.name,
                [
                    Segment(int(a), int(b), float(u), float(v))
                    for a, b, u, v in zip(bounds[:-1], bounds[1:], values[:-1], values[1:], strict=True)
                ],
            )
        return dict(self.done)


def test_human_online_labels_join_as_they_arrive(tmp_path: Path, mh_files) -> None:
    from phirl.train import OnlineConfig

    cfg = config(mh_files, total_steps=3072, online=OnlineConfig(every=2, trajectories=2, annotator="human"))
    trainer = Trainer(cfg, tmp_path)
    people = _SlowPeople(delay=2)
    trainer.online.label_queue = people
    trainer.run()  # 6 rounds: out at 2, 4, 6; one labelled per round from round 3
    assert people.handed == [
        (2, ["online_r2_0", "online_r2_1"]),
        (4, ["online_r4_0", "online_r4_1"]),
        (6, ["online_r6_0", "online_r6_1"]),
    ]
    lines = [json.loads(x) for x in (tmp_path / "metrics.jsonl").read_text().splitlines()]
    assert [ln["online_trajectories"] for ln in lines] == [0, 0, 1, 2, 3, 4]
    assert [ln["online_pending"] for ln in lines] == [0, 2, 1, 2, 1, 2]
    assert [ln.get("online_handed_out") for ln in lines] == [None, 2.0, None, 2.0, None, 2.0]
    data = trainer.learner.alignment.data
    assert data.demo_names[-4:] == ["online_r2_0", "online_r2_1", "online_r4_0", "online_r4_1"]
    assert data.num_demos == 7 + 4
    assert len(trainer.expert) == sum(len(d) for d in trainer.dataset.demos)  # never the expert demos

    # A resume keeps the labelled ones and goes on waiting for the rest.
    resumed = Trainer(config(mh_files, total_steps=3072, online=cfg.online), tmp_path)
    resumed.load_checkpoint()
    assert sorted(resumed.online.labels) == ["online_r2_0", "online_r2_1", "online_r4_0", "online_r4_1"]
    assert sorted(resumed.online.pending) == ["online_r6_0", "online_r6_1"]

    # An edited label replaces the old one; a label that does not fit its trajectory is refused.
    people.queue = []
    old = people.done["online_r2_0"]
    people.done["online_r2_0"] = DemoProgress(
        old.demo, [*old.segments[:-1], replace(old.segments[-1], end_progress=99.0)]
    )
    too_long = people.done["online_r4_1"]
    people.done["online_r4_1"] = DemoProgress(too_long.demo, [Segment(0, 10_000, 0.0, 50.0)])
    with pytest.warns(UserWarning, match="online_r4_1 do not fit"):
        got = trainer.online.collect()
    assert got["online_new"] == 1.0 and trainer.online.labels["online_r2_0"].final_progress == 99.0


def test_folder_label_queue_reads_what_people_drop_in(tmp_path: Path, mh_files) -> None:
    from phirl.labels.queue import FolderLabelQueue
    from phirl.labels.reference_json import write_labels
    from phirl.train import OnlineConfig

    online = OnlineConfig(every=1, trajectories=1, limit=2, annotator="human")
    trainer = Trainer(config(mh_files, total_steps=1536, online=online), tmp_path)
    trainer.run()
    inbox = tmp_path / "online" / "inbox"
    assert sorted(p.name for p in inbox.glob("*.hdf5")) == ["round_00001.hdf5", "round_00002.hdf5"]  # limit
    assert trainer.online.collect() == {"online_trajectories": 0.0, "online_pending": 2.0, "online_new": 0.0}
    queue = trainer.online.annotator
    assert isinstance(queue, FolderLabelQueue)
    (inbox / "labels" / "online_r1_0.json").write_text("[{")  # half written
    n = len(trainer.online.pending["online_r2_0"])
    write_labels(inbox / "labels", [DemoProgress("online_r2_0", [Segment(0, n - 1, 0.0, 40.0)])])
    assert trainer.online.collect()["online_new"] == 1.0
    assert "not valid JSON" in queue.errors["online_r1_0.json"]
    assert sorted(trainer.online.pending) == ["online_r1_0"]


def test_subprocess_runs_evaluate_on_every_core_with_the_same_numbers(tmp_path: Path, mh_files) -> None:
    """A subprocess run's evaluations go to an episode pool (one process per core), made at the
    first evaluation and closed by ``finish``; its numbers are those of one episode after another."""
    from phirl.evaluate import evaluate, seed_range
    from phirl.tasks import make_env

    trainer = Trainer(
        config(
            mh_files,
            total_steps=512,
            eval_every=1,
            eval_episodes=4,
            vec_env="subproc",
            vec_processes=2,
            collector="sb3",
        ),
        tmp_path / "run",
    )
    pools: list[bool] = []
    original = trainer.evaluate

    def spy(episodes: int, first_seed: int | None = None) -> object:
        result = original(episodes, first_seed)
        pools.append(trainer._eval_pool is not None)
        return result

    trainer.evaluate = spy  # type: ignore[method-assign]
    try:
        summary = trainer.run()
        assert pools == [True, True]  # one in-training evaluation, then the final one
        assert trainer._eval_pool is None  # closed by finish()
        env = make_env("fastlift")
        one_by_one = evaluate(env, trainer.policy_fn(), seed_range(FINAL_FIRST_SEED, 4))
        env.close()
    finally:
        trainer.close()
    assert summary["eval_returns"] == one_by_one.returns
    assert summary["eval_success"] == one_by_one.success_rate


@pytest.mark.parametrize("kind", ["workers", "async"])
def test_rollouts_collected_in_the_env_processes_train(tmp_path: Path, mh_files, kind: str) -> None:
    """Both worker collectors fill what SB3's collect_rollouts fills: a run trains to its budget,
    logs the training episodes and learns; "workers" (no lag) is reproducible from its seed."""
    runs = []
    for name in ("a", "b"):
        trainer = Trainer(
            config(
                mh_files, total_steps=1024, eval_every=1, vec_env="subproc", vec_processes=2, collector=kind
            ),
            tmp_path / f"{kind}-{name}",
        )
        try:
            summary = trainer.run()
        finally:
            trainer.close()
        assert summary["collector"] == kind
        assert summary["steps"] == 1024
        lines = [
            json.loads(x) for x in (tmp_path / f"{kind}-{name}" / "metrics.jsonl").read_text().splitlines()
        ]
        assert [ln["steps"] for ln in lines] == [512, 1024]
        assert all(ln["train_env_return"] is not None for ln in lines)  # 100-step episodes finished
        assert all(np.isfinite(ln["disc_loss"]) for ln in lines)
        runs.append([{k: v for k, v in ln.items() if k not in ("time_s", "fps")} for ln in lines])
    if kind == "workers":
        assert runs[0] == runs[1]


def test_worker_collector_runs_evaluate_inside_the_env_processes(tmp_path: Path, mh_files) -> None:
    """With a worker collector, evaluation episodes are played in the env processes by the NumPy
    copy of the policy: the numbers of one episode after another with that copy, and within float32
    rounding of SB3's own predict."""
    from phirl.common.collector import NumpyPolicy, policy_params
    from phirl.evaluate import evaluate, seed_range
    from phirl.tasks import make_env

    trainer = Trainer(
        config(
            mh_files,
            total_steps=1024,
            eval_every=1,
            eval_episodes=4,
            vec_env="subproc",
            vec_processes=2,
            collector="workers",
        ),
        tmp_path / "run",
    )
    try:
        summary = trainer.run()
        policy = NumpyPolicy(policy_params(trainer.model.policy))
        env = make_env("fastlift")
        low, high = env.action_space.low, env.action_space.high
        seeds = seed_range(FINAL_FIRST_SEED, 4)
        numpy_one = evaluate(env, lambda o: np.clip(policy.mean(o[None])[0], low, high), seeds)
        torch_one = evaluate(env, trainer.policy_fn(), seeds)
        env.close()
    finally:
        trainer.close()
    assert summary["eval_returns"] == numpy_one.returns
    np.testing.assert_allclose(summary["eval_returns"], torch_one.returns, rtol=1e-3, atol=1e-3)
    from phirl.evaluate import evaluate_run

    assert evaluate_run(tmp_path / "run", episodes=4).returns == summary["eval_returns"]  # phirl evaluate
    lines = [json.loads(x) for x in (tmp_path / "run" / "metrics.jsonl").read_text().splitlines()]
    assert [ln["eval_episodes"] for ln in lines if "eval_episodes" in ln] == [
        trainer.config.eval_episodes_during
    ] * 2


def test_collector_choice_is_checked(tmp_path: Path, mh_files) -> None:
    with pytest.raises(ValueError, match="collector must be one of"):
        Trainer(config(mh_files, collector="fast"), tmp_path / "a")
    with pytest.raises(ValueError, match="not a subprocess one"):
        Trainer(config(mh_files, collector="async", vec_env="dummy"), tmp_path / "b")
    trainer = Trainer(config(mh_files, total_steps=512, vec_env="dummy"), tmp_path / "c")
    assert trainer.run()["collector"] == "sb3"  # "auto" on a dummy vec env: SB3's collector
    trainer.close()
    trainer = Trainer(config(mh_files, total_steps=512, vec_env="subproc", vec_processes=2), tmp_path / "d")
    try:
        assert trainer.run()["collector"] == "workers"  # "auto" on a subprocess vec env
    finally:
        trainer.close()
    sde = Trainer(
        config(mh_files, vec_env="subproc", vec_processes=2, ppo=PPOConfig(n_steps=256, use_sde=True)),
        tmp_path / "e",
    )
    try:
        assert sde.collector_kind == "sb3"  # gSDE: only SB3's collector knows it
    finally:
        sde.close()
    with pytest.raises(ValueError, match="gSDE"):
        Trainer(
            config(
                mh_files, vec_env="subproc", ppo=PPOConfig(n_steps=256, use_sde=True), collector="workers"
            ),
            tmp_path / "f",
        )


def test_async_collection_resumes_from_the_checkpoint_s_policy(tmp_path: Path, mh_files) -> None:
    """A resumed run's collector samples from the loaded policy into the loaded model's buffer,
    and its noise streams continue from the run's round."""
    kw = dict(vec_env="subproc", vec_processes=2, collector="async", eval_every=0)
    first = Trainer(config(mh_files, total_steps=1024, **kw), tmp_path)
    try:
        first.run()
    finally:
        first.close()
    again = Trainer(config(mh_files, total_steps=2048, **kw), tmp_path)
    try:
        summary = again.run(resume=True)
        assert again._collector.model is again.model and again._collector._round >= 4
    finally:
        again.close()
    assert summary["steps"] == 2048 and summary["collector"] == "async"
    rounds = [json.loads(x)["round"] for x in (tmp_path / "metrics.jsonl").read_text().splitlines()]
    assert rounds == [1, 2, 3, 4]


def test_a_resumed_run_goes_on_with_the_collector_it_started_with(tmp_path: Path, mh_files) -> None:
    """The checkpoint records the collector; one made before it did (when "auto" meant SB3's)
    resumes with SB3's collection, whatever "auto" resolves to now."""
    kw = dict(vec_env="subproc", vec_processes=2, eval_every=0)
    first = Trainer(config(mh_files, total_steps=1024, **kw), tmp_path)
    try:
        assert first.run()["collector"] == "workers"
    finally:
        first.close()
    state_file = tmp_path / "checkpoint" / "learner.pt"
    assert torch.load(state_file, weights_only=False)["collector"] == "workers"
    again = Trainer(config(mh_files, total_steps=1536, **kw), tmp_path)
    try:
        assert again.run(resume=True)["collector"] == "workers"
    finally:
        again.close()
    state = torch.load(state_file, weights_only=False)
    del state["collector"]  # as a checkpoint written before 2026-12-18
    torch.save(state, state_file)
    old = Trainer(config(mh_files, total_steps=2048, **kw), tmp_path)
    try:
        assert old.run(resume=True)["collector"] == "sb3"
        assert old._collector is None
    finally:
        old.close()


def test_worker_collection_does_not_depend_on_the_process_count(tmp_path: Path, mh_files) -> None:
    """Each env's action noise has its own seeded stream: 1 or 2 env processes, the same run."""
    runs = []
    for processes in (1, 2):
        trainer = Trainer(
            config(
                mh_files,
                total_steps=1024,
                eval_every=0,
                vec_env="subproc",
                vec_processes=processes,
                collector="workers",
            ),
            tmp_path / str(processes),
        )
        try:
            trainer.run()
        finally:
            trainer.close()
        lines = [
            json.loads(x) for x in (tmp_path / str(processes) / "metrics.jsonl").read_text().splitlines()
        ]
        runs.append([{k: v for k, v in ln.items() if k not in ("time_s", "fps")} for ln in lines])
    assert runs[0] == runs[1]


def test_target_kl_stops_an_update_s_epochs_early(tmp_path: Path, mh_files) -> None:
    # 512 transitions a round in minibatches of 128: the first minibatch of the first epoch is at
    # the collecting policy (KL 0); any step after it passes a KL of 1e-9, so one epoch runs.
    counts = {}
    for target_kl in (None, 1e-9):
        ppo = PPOConfig(n_steps=256, batch_size=128, n_epochs=4, target_kl=target_kl)
        trainer = Trainer(
            config(mh_files, algo="airl", labels=None, total_steps=1024, ppo=ppo, eval_every=0),
            tmp_path / str(target_kl),
        )
        trainer.run()
        counts[target_kl] = trainer.model._n_updates
    assert counts == {None: 2 * 4, 1e-9: 2 * 1}
