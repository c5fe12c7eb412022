"""The `phirl` command line end to end, at toy size."""

import json
from pathlib import Path

from typer.testing import CliRunner

from phirl.cli import app
from phirl.demos.hdf5 import read_dataset

runner = CliRunner()


def invoke(*args: str):
    result = runner.invoke(app, list(args))
    assert result.exit_code == 0, result.output
    return result


def test_generate_simulate_train_evaluate(tmp_path: Path) -> None:
    demos, labels, run = tmp_path / "mh.hdf5", tmp_path / "labels", tmp_path / "run"
    out = invoke("demos", "generate", "--profile", "mh", "--num", "12", "--out", str(demos)).output
    assert "wrote 12 demos" in out
    assert "12 demos" in invoke("demos", "info", str(demos)).output
    invoke("labels", "simulate", "--demos", str(demos), "--out", str(labels))
    assert len(list(labels.glob("demo_*.json"))) == 12
    assert "12 demos, 120 segments" in invoke("labels", "check", str(labels)).output
    config = tmp_path / "tiny.json"
    config.write_text(json.dumps({"ppo": {"n_steps": 128, "batch_size": 64, "n_epochs": 1}, "eval_every": 0}))
    invoke(
        "train",
        "--algo",
        "phirl",
        "--demos",
        str(demos),
        "--labels",
        str(labels),
        "--out",
        str(run),
        "--steps",
        "512",
        "--n-envs",
        "2",
        "--eval-episodes",
        "2",
        "--config",
        str(config),
    )
    summary = json.loads((run / "summary.json").read_text())
    assert summary["steps"] == 512 and summary["algo"] == "phirl"
    out = " ".join(invoke("evaluate", str(run), "--episodes", "2").output.split())
    assert "return" in out and "env seeds 2000000000..2000000001" in out  # the run's own final seeds
    evaluated = json.loads((run / "eval.json").read_text())
    assert evaluated["eval_episodes"] == 2 and evaluated["seeds"] == [2_000_000_000, 2_000_000_001]
    assert evaluated["returns"] == summary["eval_returns"]
    # demo i of `demos generate` (seed 0) was reset with seed i: evaluating from seed 1 is refused
    refused = runner.invoke(app, ["evaluate", str(run), "--episodes", "20", "--first-seed", "1"])
    message = " ".join(refused.output.split())
    assert refused.exit_code == 2, refused.output
    assert "evaluation seeds 1..20 overlap 11 demo reset seeds (1, 2, 3, ...)" in message
    assert "choose seeds from 2000000000" in message
    invoke("evaluate", str(run), "--episodes", "1", "--first-seed", "12")  # past the 12 demos' seeds


def test_errors_are_messages_not_tracebacks(tmp_path: Path) -> None:
    bad = tmp_path / "not.hdf5"
    bad.write_text("nope")
    result = runner.invoke(app, ["demos", "info", str(bad)])
    assert result.exit_code == 2 and "not an HDF5 file" in result.output
    result = runner.invoke(app, ["train", "--demos", str(bad), "--out", str(tmp_path / "r")])
    assert result.exit_code == 2 and "not an HDF5 file" in result.output
    (tmp_path / "labels").mkdir()
    (tmp_path / "labels" / "demo_0.json").write_text("[]")
    result = runner.invoke(app, ["labels", "check", str(tmp_path / "labels")])
    assert result.exit_code == 2 and "non-empty JSON list" in result.output
    result = runner.invoke(app, ["evaluate", str(tmp_path)])
    assert result.exit_code == 2 and "not a finished" in result.output


def test_train_refuses_evaluation_seeds_in_the_demos_scenes(tmp_path: Path) -> None:
    demos, run = tmp_path / "d.hdf5", tmp_path / "run"
    invoke("demos", "generate", "--num", "3", "--seed", "4", "--out", str(demos))  # reset seeds 4, 5, 6
    args = ["train", "--algo", "airl", "--demos", str(demos), "--out", str(run)]
    refused = runner.invoke(app, [*args, "--eval-first-seed", "1", "--eval-episodes", "10"])
    message = " ".join(refused.output.split())
    assert refused.exit_code == 2, refused.output
    assert "evaluation seeds 1..10 overlap 3 demo reset seeds (4, 5, 6)" in message
    config = tmp_path / "c.json"
    config.write_text(json.dumps({"selection_first_seed": 0}))
    refused = runner.invoke(app, [*args, "--config", str(config)])
    assert refused.exit_code == 2 and "selection seeds 0..19 overlap 3 demo" in " ".join(
        refused.output.split()
    )
    refused = runner.invoke(app, [*args, "--eval-first-seed", "100", "--selection-first-seed", "90"])
    assert refused.exit_code == 2 and "selection seeds" in refused.output
    refused = runner.invoke(app, [*args, "--collector", "fast"])
    assert refused.exit_code == 2 and "collector must be one of" in refused.output
    refused = runner.invoke(app, [*args, "--collector", "async"])  # fastlift: one process
    assert refused.exit_code == 2 and "not a subprocess one" in " ".join(refused.output.split())
    assert not run.exists()  # refused before anything was written


def test_train_keeps_the_config_s_settings_unless_a_flag_says_otherwise(tmp_path: Path) -> None:
    """--config and --resume: the flags given override, the flags not given leave the file's."""
    demos, run = tmp_path / "d.hdf5", tmp_path / "run"
    invoke("demos", "generate", "--num", "3", "--out", str(demos))
    config = tmp_path / "c.json"
    tiny = {"ppo": {"n_steps": 128, "batch_size": 64, "n_epochs": 1}, "eval_every": 0, "n_envs": 2}
    config.write_text(json.dumps({**tiny, "algo": "airl", "demos": str(demos), "eval_episodes": 2}))
    invoke("train", "--config", str(config), "--out", str(run), "--steps", "256")  # no --demos: the file's
    used = json.loads((run / "config.json").read_text())
    assert (used["n_envs"], used["eval_episodes"], used["total_steps"], used["algo"]) == (2, 2, 256, "airl")
    invoke("train", "--out", str(run), "--resume", "--steps", "512")
    resumed = json.loads((run / "config.json").read_text())
    assert resumed["total_steps"] == 512 and resumed["n_envs"] == 2  # not the flags' old defaults
    assert json.loads((run / "summary.json").read_text())["steps"] == 512
    refused = runner.invoke(app, ["train", "--out", str(tmp_path / "none")])
    assert refused.exit_code == 2 and "a demos file is required" in refused.output
    config.write_text("[1, 2]")
    refused = runner.invoke(app, ["train", "--config", str(config), "--out", str(tmp_path / "none")])
    assert refused.exit_code == 2 and "a JSON object" in " ".join(refused.output.split())


def test_terminating_demos_and_bc_warm_start(tmp_path: Path) -> None:
    from phirl.demos.hdf5 import read_dataset

    demos, run = tmp_path / "term.hdf5", tmp_path / "run"
    invoke("demos", "generate", "--num", "3", "--terminate-on-success", "--out", str(demos))
    assert read_dataset(demos, load_obs=False).env_args["env_kwargs"]["terminate_on_success"] is True
    refused = runner.invoke(
        app, ["demos", "generate", "--task", "lift", "--terminate-on-success", "--out", str(tmp_path / "x")]
    )
    assert refused.exit_code == 2 and "fastlift option" in refused.output
    assert not (tmp_path / "x").exists()
    config = tmp_path / "tiny.json"
    config.write_text(json.dumps({"ppo": {"n_steps": 128, "batch_size": 64, "n_epochs": 1}, "eval_every": 0}))
    invoke(
        "train", "--algo", "airl", "--demos", str(demos), "--out", str(run), "--steps", "256",
        "--n-envs", "2", "--eval-episodes", "2", "--bc-epochs", "2", "--config", str(config),
    )  # fmt: skip
    first = json.loads((run / "metrics.jsonl").read_text().splitlines()[0])
    assert first["round"] == 0 and "bc_loss" in first
    assert json.loads((run / "config.json").read_text())["bc_epochs"] == 2


def test_demos_expert_trains_and_records_full_horizon_demos(tmp_path: Path) -> None:
    out = tmp_path / "expert.hdf5"
    result = invoke(
        "demos",
        "expert",
        "--steps",
        "2048",
        "--num",
        "2",
        "--out",
        str(out),
        "--save-policy",
        str(tmp_path / "p"),
    )
    assert "wrote 2 demos" in result.output
    ds = read_dataset(out)
    assert [len(d) for d in ds.demos] == [100, 100]  # full horizon: the env's 100 steps
    assert {d.operator for d in ds.demos} == {"ppo_expert"}
    assert ds.env_args["env_kwargs"] == {"horizon": 100, "cube_range": 0.03}
    assert (tmp_path / "p.zip").exists()
    bad = CliRunner().invoke(app, ["demos", "expert", "--num", "0", "--out", str(tmp_path / "x.hdf5")])
    assert bad.exit_code == 2 and not (tmp_path / "x.hdf5").exists()


def test_a_preference_baseline_from_simulated_preferences(tmp_path: Path) -> None:
    demos, prefs, run = tmp_path / "mh.hdf5", tmp_path / "prefs.json", tmp_path / "run"
    invoke("demos", "generate", "--profile", "mh", "--num", "6", "--out", str(demos))
    invoke("labels", "simulate-preferences", "--demos", str(demos), "--out", str(prefs), "--pairs", "40")
    config = tmp_path / "tiny.json"
    config.write_text(json.dumps({"ppo": {"n_steps": 128, "batch_size": 64, "n_epochs": 1}, "eval_every": 0}))
    base = ["train", "--demos", str(demos), "--out", str(run), "--steps", "256", "--n-envs", "2"]
    base += ["--eval-episodes", "1", "--config", str(config)]
    result = runner.invoke(app, [*base, "--algo", "pref"])
    assert result.exit_code == 2 and "needs segment preferences" in result.output
    result = runner.invoke(app, [*base, "--algo", "gail"])
    assert result.exit_code == 2 and "unknown algo 'gail'" in result.output
    invoke(*base, "--algo", "airlpref", "--preferences", str(prefs))
    summary = json.loads((run / "summary.json").read_text())
    assert summary["algo"] == "airlpref" and summary["preference_pairs"] == 40


def test_simulate_a_panel_of_annotators_who_differ(tmp_path: Path) -> None:
    from phirl.labels.reference_json import read_labels
    from phirl.labels.simulated import SimulatedPanel
    from phirl.tasks.fastlift import progress_from_state

    demos, labels = tmp_path / "mh.hdf5", tmp_path / "labels"
    invoke("demos", "generate", "--profile", "mh", "--num", "8", "--out", str(demos))
    out = invoke("labels", "simulate", "--demos", str(demos), "--out", str(labels), "--panel", "4").output
    assert "panel of 4" in out
    record = json.loads((tmp_path / "labels.panel.json").read_text())
    members = SimulatedPanel(size=4, seed=0).annotators()
    assert [m["name"] for m in record["members"]] == ["sim-0", "sim-1", "sim-2", "sim-3"]
    assert len({m["scale"] for m in record["members"]}) == 4  # they differ
    got, _ = read_labels(labels)
    ds = read_dataset(demos)
    for i, demo in enumerate(ds.demos):  # demo i by member i mod 4, without its noise: within 3 sd + rounding
        m = members[i % 4]
        seg = got[demo.name].segments[-1]
        expected = min(100.0, max(0.0, m.scale * progress_from_state(demo.states[seg.end_step]) + m.offset))
        assert abs(seg.end_progress - expected) <= 3 * m.noise + m.rounding / 2 + 1e-9
    bad = runner.invoke(
        app, ["labels", "simulate", "--demos", str(demos), "--out", str(labels), "--panel", "-1"]
    )
    assert bad.exit_code == 2


def test_the_demo_says_what_it_shows(tmp_path: Path) -> None:
    # issue 19, 5: `make demo` ended at 0% success and said nothing of what to expect
    from phirl.demos.generate import generate_fastlift
    from phirl.reward_quality import progress_correlation, true_progress

    r = CliRunner().invoke(app, ["demo", "--out", str(tmp_path), "--steps", "2048"])
    assert r.exit_code == 0, r.output
    said = " ".join(r.output.split())
    assert "What this shows" in said and "smoke run" in said
    held = generate_fastlift("mh", 20, seed=5000)
    got = progress_correlation(tmp_path / "phirl", held, true_progress(held, "fastlift"))
    assert f"true progress {got['pooled']:.2f} over all frames, {got['per_demo_median']:.2f} within" in said
    summary = json.loads((tmp_path / "phirl" / "summary.json").read_text())
    assert f"{summary['eval_success']:.0%} success, return {summary['eval_return']:.1f}" in said
