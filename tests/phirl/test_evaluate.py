"""Evaluation: success at any step, statistics."""

import json
from pathlib import Path

import numpy as np
import pytest

from phirl.common.stats import welch_t_test
from phirl.evaluate import evaluate
from phirl.tasks.fastlift import FastLiftEnv


def test_evaluate_counts_a_success_reached_at_any_step() -> None:
    env = FastLiftEnv(horizon=40)

    def lift_then_drop(obs: np.ndarray) -> np.ndarray:
        s = env.get_state()
        if s[6] > 0.06:  # lifted well above the success height: let go
            return np.array([0, 0, 0, -1.0], dtype=np.float32)
        delta = s[4:7] - s[0:3]
        if s[8] < 0.5 and np.linalg.norm(delta) > 0.004:
            return np.r_[np.clip(delta / 0.02, -1, 1), -1.0].astype(np.float32)
        if s[8] < 0.5:  # at the cube: close in place
            return np.array([0, 0, 0, 1.0], dtype=np.float32)
        return np.array([0, 0, 1.0, 1.0], dtype=np.float32)

    result = evaluate(env, lift_then_drop, [1, 2])
    assert result.successes == [True, True]
    assert not env.is_success()  # it ended with the cube back on the table
    t, p = welch_t_test([1.0, 2.0, 3.0], [1.5, 2.5, 3.5])
    assert t < 0 and 0 < p < 1


def test_std_return_is_the_sample_std() -> None:
    from phirl.evaluate import EvalResult

    assert EvalResult([1.0, 2.0, 3.0], [False] * 3).std_return == pytest.approx(1.0)  # ddof=1
    assert EvalResult([4.0], [True]).std_return == 0.0


def test_check_seeds_names_the_overlap() -> None:
    from phirl.evaluate import FINAL_FIRST_SEED, SELECTION_FIRST_SEED, SeedOverlapError, check_seeds

    # phirl demos generate --seed 1 --num 50 resets demo i with seed 1 + i; seeds 1..100 hit 49 demos'
    lift_grid = range(1, 50)
    with pytest.raises(SeedOverlapError) as caught:
        check_seeds(range(1, 101), lift_grid)
    assert str(caught.value) == (
        "evaluation seeds 1..100 overlap 49 demo reset seeds (1, 2, 3, ...): evaluation would start "
        "in demonstrations' scenes; choose seeds from 2000000000 (the default)"
    )
    with pytest.raises(SeedOverlapError, match=r"selection seeds 1\.\.20 overlap 20 demo reset seeds"):
        check_seeds(range(FINAL_FIRST_SEED, FINAL_FIRST_SEED + 100), lift_grid, range(1, 21))
    with pytest.raises(SeedOverlapError, match=r"overlap 2 selection seeds \(1000000018, 1000000019\)"):
        check_seeds(
            range(SELECTION_FIRST_SEED + 18, SELECTION_FIRST_SEED + 30),
            None,
            range(SELECTION_FIRST_SEED, SELECTION_FIRST_SEED + 20),
        )
    with pytest.raises(SeedOverlapError, match=r"3\.\.9 \(3 seeds\) overlap 1 demo"):
        check_seeds([3, 5, 9], [9, 10])
    # the defaults, unknown demo seeds, an empty selection: nothing to refuse
    check_seeds(
        range(FINAL_FIRST_SEED, FINAL_FIRST_SEED + 100),
        lift_grid,
        range(SELECTION_FIRST_SEED, SELECTION_FIRST_SEED + 20),
    )
    check_seeds(range(1, 101), None)
    check_seeds(range(1, 101), [0, 500], range(5, 5))


def test_evaluate_run_scores_a_finished_run_as_its_policy_would(tmp_path, mh_files) -> None:
    from stable_baselines3 import PPO

    from phirl.evaluate import FINAL_FIRST_SEED, evaluate_run
    from phirl.train import Trainer
    from tests.phirl.tiny import tiny_config

    cfg = tiny_config(mh_files, algo="airl", labels=None, total_steps=512, eval_every=1, checkpoint_every=0)
    Trainer(cfg, tmp_path).run()
    seen = []
    result = evaluate_run(tmp_path, episodes=3, first_seed=500, on_episode=seen.append)
    model = PPO.load(tmp_path / "policy.zip", device="cpu")
    direct = evaluate(FastLiftEnv(), lambda o: model.predict(o, deterministic=True)[0], [500, 501, 502])
    assert result.returns == direct.returns and seen == [1, 2, 3] and result.seeds == [500, 501, 502]
    assert len(evaluate_run(tmp_path, episodes=2, policy="best").returns) == 2
    # by default the run's own final seeds: those its summary reports
    summary = json.loads((tmp_path / "summary.json").read_text())
    again = evaluate_run(tmp_path, episodes=3)
    assert again.seeds == list(range(FINAL_FIRST_SEED, FINAL_FIRST_SEED + 3))
    assert again.returns == summary["eval_returns"]

    (tmp_path / "policy_best.zip").unlink()
    # a finished run that kept no best policy: said why, and what to use instead
    config = json.loads((tmp_path / "config.json").read_text())
    for change, said in (
        ({"eval_every": 5}, r"ended after 1 round\(s\), before its first in-training evaluation \(every 5"),
        ({"eval_every": 0}, r"kept no best policy \(eval_every is 0\); use --policy final"),
        ({"keep_best": False}, r"kept no best policy \(keep_best is off\)"),
    ):
        (tmp_path / "config.json").write_text(json.dumps({**config, **change}))
        with pytest.raises(FileNotFoundError, match=said):
            evaluate_run(tmp_path, policy="best")
    (tmp_path / "config.json").write_text(json.dumps(config))
    (tmp_path / "summary.json").unlink()
    with pytest.raises(FileNotFoundError, match=r"policy_best\.zip \(not a finished training run\?\)"):
        evaluate_run(tmp_path, policy="best")
    with pytest.raises(ValueError, match="policy must be"):
        evaluate_run(tmp_path, policy="latest")


def test_evaluate_run_refuses_seeds_of_the_demos_or_of_selection(tmp_path, mh_files) -> None:
    import h5py

    from phirl.evaluate import FINAL_FIRST_SEED, SELECTION_FIRST_SEED, SeedOverlapError, evaluate_run
    from phirl.train import Trainer
    from tests.phirl.tiny import tiny_config

    run = tmp_path / "run"
    cfg = tiny_config(mh_files, algo="airl", labels=None, total_steps=512, eval_every=1, checkpoint_every=0)
    Trainer(cfg, run).run()
    # the mh fixture's 36 demos were reset with seeds 0..35
    with pytest.raises(SeedOverlapError, match=r"evaluation seeds 30\.\.39 overlap 6 demo reset seeds"):
        evaluate_run(run, episodes=10, first_seed=30)
    with pytest.raises(SeedOverlapError, match="selection seeds"):
        evaluate_run(run, episodes=10, first_seed=SELECTION_FIRST_SEED - 5)

    # a run written before the seed fields existed: final seeds from FINAL_FIRST_SEED, and its
    # in-training evaluations were on seeds 1..eval_episodes_during
    config = json.loads((run / "config.json").read_text())
    old = {k: v for k, v in config.items() if k not in ("eval_first_seed", "selection_first_seed")}
    (run / "config.json").write_text(json.dumps(old))
    assert evaluate_run(run, episodes=1).seeds == [FINAL_FIRST_SEED]

    # demos that do not record their reset seeds (imported robomimic files): a warning, no refusal
    blind = tmp_path / "blind.hdf5"
    blind.write_bytes(Path(config["demos"]).read_bytes())
    with h5py.File(blind, "a") as f:
        for name in f["data"]:
            del f["data"][name].attrs["reset_seed"]
    (run / "config.json").write_text(json.dumps({**config, "demos": str(blind)}))
    with pytest.warns(UserWarning, match="does not record its demos' reset seeds"):
        assert evaluate_run(run, episodes=1, first_seed=30).seeds == [30]
