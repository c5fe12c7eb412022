"""Experiment grids: expansion, parallel runs, resume after an interruption, the report."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from scipy import stats
from typer.testing import CliRunner

from phirl.cli import app
from phirl.experiment import SpecError, expand, report, run_experiment

TINY = {
    "total_steps": 512,
    "n_envs": 2,
    "eval_every": 0,
    "eval_episodes": 3,
    "checkpoint_every": 1,
    "ppo": {"n_steps": 128, "batch_size": 64, "n_epochs": 1},
    "airl": {"disc_batch_size": 64},
}


def _spec(mh_files, mh_preferences: Path, **kw) -> dict:  # type: ignore[no-untyped-def]
    demos, labels = mh_files
    spec = {
        "name": "tiny-grid",
        "task": "fastlift",
        "datasets": {"mh": {"demos": str(demos), "labels": str(labels), "preferences": str(mh_preferences)}},
        "methods": ["phirl", "airl"],
        "seeds": [0, 1],
        "annotated_fractions": [0.2],
        "ablations": ["none", "delta"],
        "base": TINY,
    }
    return {**spec, **kw}


def test_a_spec_expands_into_the_runs_that_mean_something(mh_files, mh_preferences: Path) -> None:
    spec = _spec(mh_files, mh_preferences, methods=["phirl", "pref", "ppo"], annotated_fractions=[0.2, 0.5])
    runs = expand(spec)
    paths = [r.path for r in runs]
    # phirl: the ablations at the first fraction, the other fraction without ablation (the
    # paper's ablation and sensitivity rows), x 2 seeds; pref and ppo once per seed
    assert len(runs) == 6 + 2 + 2 and len(set(paths)) == len(paths)
    assert {r.variant for r in runs if r.method == "phirl"} == {"phirl", "phirl-no-delta", "phirl-f0.5"}
    assert "mh/phirl/seed0" in paths and "mh/phirl-f0.5/seed1" in paths and "mh/ppo/seed1" in paths
    ablated = next(r for r in runs if r.variant == "phirl-no-delta")
    assert ablated.config["align"]["lambda_delta"] == 0.0 and ablated.config["annotated_fraction"] == 0.2
    pref = next(r for r in runs if r.method == "pref")
    assert pref.config["preferences"] and pref.config["labels"] is None
    bad = [
        ({"methods": ["gail"]}, "unknown methods"),
        ({"ablations": ["shaping"]}, "unknown ablations"),
        ({"base": {**TINY, "stepz": 5}}, "stepz"),
        ({"datasets": {"mh": {"demos": str(mh_files[0])}}}, "phirl needs labels"),
        ({"datasets": {"mh": {"demos": "nowhere.hdf5"}}}, "does not exist"),
        ({"sedes": [1]}, "unknown spec keys"),
        # the mh fixture's demos were reset with seeds 0..35
        ({"base": {**TINY, "eval_first_seed": 10}}, r"dataset 'mh', run mh/phirl/seed0: evaluation seeds"),
        ({"per_method": {"ppo": {"selection_first_seed": 0, "eval_every": 1}}}, r"mh/ppo/seed0: selection"),
        (
            {"base": {**TINY, "eval_every": 1, "eval_first_seed": 99, "selection_first_seed": 100}},
            "2 selection",
        ),
        ({"base": {**TINY, "eval_episodes": 0}}, "eval_episodes must be at least 1"),  # nothing to report
    ]
    for change, message in bad:
        with pytest.raises(SpecError, match=message):
            expand({**spec, **change})


def test_seeds_by_variant_and_the_headline_runs_first(mh_files, mh_preferences: Path) -> None:
    spec = _spec(
        mh_files,
        mh_preferences,
        methods=["phirl", "airl", "ppo"],
        annotated_fractions=[0.2, 1.0],
        seeds_by_variant={"phirl": [0, 1, 2, 3], "airl": [0, 1, 2, 3]},
    )
    order = [r.path for r in expand(spec)]
    # the headline's complete pairs first (seed by seed, phirl leading), then the other methods
    assert order == [
        "mh/phirl/seed0",
        "mh/airl/seed0",
        "mh/phirl/seed1",
        "mh/airl/seed1",
        "mh/phirl/seed2",
        "mh/airl/seed2",
        "mh/phirl/seed3",
        "mh/airl/seed3",
        "mh/ppo/seed0",
        "mh/ppo/seed1",
        "mh/phirl-no-delta/seed0",
        "mh/phirl-no-delta/seed1",
        "mh/phirl-f1/seed0",
        "mh/phirl-f1/seed1",
    ]
    assert [r.path for r in expand({**spec, "methods": ["airl", "phirl", "ppo"]})] == order
    for bad, message in (
        ({"phirl-f0.3": [0]}, "no such variant"),
        ({"airl": []}, "non-empty list"),
        ({"phirl": [0, 0, 1]}, "phirl lists a seed twice"),
    ):
        with pytest.raises(SpecError, match=message):
            expand({**spec, "seeds_by_variant": bad})


def test_a_grid_runs_resumes_and_reports(tmp_path: Path, mh_files, mh_preferences: Path) -> None:
    spec = _spec(mh_files, mh_preferences)
    with pytest.raises(SpecError, match=r"no runs with seeds \[7\]"):
        run_experiment(spec, tmp_path, only_seeds=[7])
    # one seed first (as a study continued seed by seed does), then the rest
    first: list[str] = []
    run_experiment(spec, tmp_path, workers=2, on_run=lambda r, s: first.append(r.path), only_seeds=[1])
    assert sorted(first) == ["mh/airl/seed1", "mh/phirl-no-delta/seed1", "mh/phirl/seed1"]
    assert not any((tmp_path / p).exists() for p in ("mh/airl/seed0", "mh/phirl/seed0"))
    seen: list[str] = []
    runs = run_experiment(spec, tmp_path, workers=2, on_run=lambda r, s: seen.append(r.path))
    assert len(runs) == 6 and sorted(seen) == sorted(r.path for r in runs)
    summaries = {r.path: json.loads((tmp_path / r.path / "summary.json").read_text()) for r in runs}
    assert all(s["steps"] >= 512 for s in summaries.values())

    # interrupted: one run lost its summary but kept its checkpoint; the rest must not be retrained
    lost = "mh/airl/seed1"
    (tmp_path / lost / "summary.json").unlink()
    kept = {p: (tmp_path / p / "summary.json").stat().st_mtime_ns for p in summaries if p != lost}
    rounds_before = len((tmp_path / lost / "metrics.jsonl").read_text().splitlines())
    trained: list[str] = []
    run_experiment(spec, tmp_path, workers=1, on_run=lambda r, s: trained.append(r.path))
    assert {p: (tmp_path / p / "summary.json").stat().st_mtime_ns for p in kept} == kept
    rounds = [json.loads(x)["round"] for x in (tmp_path / lost / "metrics.jsonl").read_text().splitlines()]
    assert rounds == list(range(1, len(rounds) + 1)) and len(rounds) == rounds_before  # resumed, not redone

    result = report(tmp_path)
    rows = {(r["dataset"], r["variant"]): r for r in result["rows"]}
    assert set(rows) == {("mh", "phirl"), ("mh", "phirl-no-delta"), ("mh", "airl")}
    airl = [
        json.loads((tmp_path / f"mh/airl/seed{k}/summary.json").read_text())["eval_return"] for k in (0, 1)
    ]
    phirl = [
        json.loads((tmp_path / f"mh/phirl/seed{k}/summary.json").read_text())["eval_return"] for k in (0, 1)
    ]
    assert rows[("mh", "airl")]["return_mean"] == pytest.approx(np.mean(airl))
    assert rows[("mh", "airl")]["return_std"] == pytest.approx(np.std(airl, ddof=1))
    expected = stats.ttest_ind(phirl, airl, equal_var=False)
    if np.isfinite(expected.pvalue):
        assert rows[("mh", "airl")]["p"] == pytest.approx(expected.pvalue)
    assert rows[("mh", "phirl")]["p"] is None and result["missing_runs"] == 0
    assert (tmp_path / "report.png").stat().st_size > 5000
    assert "| mh | airl | 2 |" in (tmp_path / "report.md").read_text()


def test_experiment_cli_refuses_a_bad_spec(tmp_path: Path, mh_files, mh_preferences: Path) -> None:
    spec = tmp_path / "spec.json"
    spec.write_text(json.dumps(_spec(mh_files, mh_preferences, methods=["phirl", "gail"])))
    result = CliRunner().invoke(app, ["experiment", "run", str(spec), "--out", str(tmp_path / "out")])
    assert result.exit_code == 2 and "unknown methods ['gail']" in " ".join(result.output.split())
    assert not (tmp_path / "out").exists()  # nothing started
    result = CliRunner().invoke(app, ["experiment", "report", str(tmp_path)])
    assert result.exit_code == 2 and "no experiment.json" in " ".join(result.output.split())


def test_aggregate_by_hand_and_the_figure_rows(tmp_path: Path) -> None:
    from phirl.experiment import _figure_bars, aggregate, plot_report

    def s(ret: float, ok: float, seed: int | None = None, **kw: object) -> dict:
        return {"eval_return": ret, "eval_success": ok, **({} if seed is None else {"seed": seed}), **kw}

    best = {"round": 3, "steps": 99, "eval_success": 1.0, "eval_return": 9.0}
    entries = [("mh", "phirl", s(1, 0.0, 0, best_eval=best)), ("mh", "phirl", s(2, 0.5, 1, best_eval=None))]
    entries += [("mh", "phirl", s(3, 1.0, 2))]  # an older summary: no best_eval
    entries += [("mh", "airl", s(r, 0.0, k)) for r, k in ((4, 0), (6, 1), (5, 7))]
    entries += [("mh", "phirl-no-delta", s(0, 0.0)), ("mh", "phirl-f0.5", s(7, 1.0)), ("mh", "airl", None)]
    result = aggregate("g", entries, default_fraction=0.2)
    rows = {r["variant"]: r for r in result["rows"]}
    assert result["missing_runs"] == 1 and result["reference"] == "phirl"
    assert result["primary_metric"].startswith("final policy: evaluation success rate and return")
    assert "ddof 1" in result["std_convention"]
    phirl, airl = rows["phirl"], rows["airl"]
    assert (phirl["return_mean"], phirl["return_std"], phirl["success_mean"]) == (2.0, 1.0, 0.5)
    # returns: phirl 1, 2, 3 and airl 4, 6, 5, both variance 1; diff = 5 - 2 = 3 (the variant first)
    # Welch: se = sqrt(1/3 + 1/3), t = 3 / se = 3.674, df = (2/3)^2 / (2 * (1/3)^2 / 2) = 4, p = 0.0213
    se = np.sqrt(2 / 3)
    assert airl["diff"] == 3.0 and airl["df"] == pytest.approx(4.0)
    assert airl["t"] == pytest.approx(3.6742, abs=1e-4) and airl["p"] == pytest.approx(0.0213, abs=1e-4)
    half = stats.t.ppf(0.975, 4) * se  # 2.776 * 0.816 = 2.267
    assert (airl["ci_low"], airl["ci_high"]) == (pytest.approx(3 - half), pytest.approx(3 + half))
    # Hedges: pooled sd 1, d = 3, J = 1 - 3 / (4 * 6 - 9) = 0.8, g = 2.4; 4 seeds per arm for 80%
    assert airl["hedges_g"] == pytest.approx(2.4) and airl["seeds_needed"] == 4
    # success: airl 0, 0, 0 against phirl 0, 0.5, 1 (variance 0.25): diff -0.5, se = sqrt(0.25 / 3),
    # t = -1.732, df = (0.25/3)^2 / ((0.25/3)^2 / 2) = 2
    se_ok = np.sqrt(0.25 / 3)
    assert airl["success_diff"] == -0.5
    assert airl["success_p"] == pytest.approx(2 * stats.t.sf(0.5 / se_ok, 2))
    half_ok = stats.t.ppf(0.975, 2) * se_ok
    assert airl["success_ci_low"] == pytest.approx(-0.5 - half_ok)
    assert airl["success_ci_high"] == pytest.approx(-0.5 + half_ok)
    # paired on seeds 0 and 1 (airl's seed 7 has no phirl twin): 4 - 1 = 3, 6 - 2 = 4, mean 3.5,
    # sd sqrt(0.5), t = 3.5 / (sqrt(0.5) / sqrt(2)) = 7 with 1 df
    assert (airl["paired_n"], airl["paired_diff"]) == (2, 3.5)
    assert airl["paired_p"] == pytest.approx(2 * stats.t.sf(7, 1))
    # secondary: the in-training best, over the runs that have one
    assert (phirl["best_runs"], phirl["best_success_mean"], phirl["best_return_mean"]) == (1, 1.0, 9.0)
    assert (airl["best_runs"], airl["best_success_mean"], airl["best_return_mean"]) == (0, None, None)
    # the reference's own row and one-run rows test nothing (a single run still has its difference)
    assert all(phirl[k] is None for k in ("t", "p", "diff", "ci_low", "hedges_g", "paired_n", "success_p"))
    ablated = rows["phirl-no-delta"]
    assert ablated["t"] is None and ablated["ci_low"] is None and ablated["seeds_needed"] is None
    assert ablated["diff"] == -2.0 and ablated["paired_n"] == 0  # no seed in its summary: no pairs
    assert [rows[v]["row"] for v in ("phirl", "airl", "phirl-no-delta", "phirl-f0.5")] == [
        "methods",
        "methods",
        "ablation",
        "sensitivity",
    ]
    assert [label for label, _ in _figure_bars(result, "mh", "sensitivity")] == ["20%", "50%"]
    assert [label for label, _ in _figure_bars(result, "mh", "ablation")] == ["phirl", "no-delta"]
    assert [label for label, _ in _figure_bars(result, "mh", "methods")] == ["phirl", "airl"]
    plot_report(result, tmp_path / "fig.png")
    assert (tmp_path / "fig.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_the_markdown_report_states_its_metric_and_keeps_the_secondary_apart() -> None:
    from phirl.experiment import _markdown, aggregate

    def s(ret: float, ok: float, seed: int, best: float | None = None) -> dict:
        found = None if best is None else {"eval_success": best, "eval_return": 2 * ret}
        return {"eval_return": ret, "eval_success": ok, "seed": seed, "best_eval": found}

    entries = [("mh", "phirl", s(r, o, k, 1.0)) for r, o, k in ((1, 0.0, 0), (2, 0.5, 1), (3, 1.0, 2))]
    entries += [("mh", "airl", s(r, 0.0, k)) for r, k in ((4, 0), (6, 1), (5, 7))]
    text = _markdown(aggregate("g", entries))
    lines = text.splitlines()
    assert lines[2].startswith("Primary metric: final policy: evaluation success rate and return")
    assert "absence of evidence, not evidence of equivalence" in text and "ddof 1" in lines[2]
    # diff +3 [3 -+ 2.776 * 0.816], g 2.4, p 0.021, 4 seeds per arm; success -50 points; paired 3.5
    assert (
        "| mh | airl | 3 | 5.00 +- 1.00 | 0% +- 0% | +3.00 [+0.73, +5.27] | 2.40 | 0.021 | 4 "
        "| -50.00 [-174.21, +74.21] | 0.225 | +3.50 (2, p 0.090) |"
    ) in lines
    assert "| mh | phirl | 3 | 2.00 +- 1.00 | 50% +- 50% |  |  |  |  |  |  |  |" in lines
    secondary = lines.index(next(x for x in lines if x.startswith("## Secondary: best in-training")))
    assert secondary > lines.index("| mh | phirl | 3 | 2.00 +- 1.00 | 50% +- 50% |  |  |  |  |  |  |  |")
    assert "| mh | phirl | 3 | 4.00 | 100% |" in lines[secondary:]
    assert "| mh | airl | 0 |  |  |" in lines[secondary:]


def test_the_figure_has_a_row_per_comparison_the_grid_makes(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import matplotlib.pyplot as plt

    from phirl.experiment import aggregate, plot_report

    shapes = []
    real = plt.subplots
    monkeypatch.setattr(plt, "subplots", lambda r, c, **kw: shapes.append((r, c)) or real(r, c, **kw))
    s = {"eval_return": 1.0, "eval_success": 0.0}
    ablations_only = aggregate("a", [(d, v, s) for d in ("ph", "mh") for v in ("phirl", "phirl-no-delta")])
    plot_report(ablations_only, tmp_path / "a.png")
    everything = aggregate("b", [("mh", v, s) for v in ("phirl", "airl", "phirl-no-delta", "phirl-f0.5")])
    plot_report(everything, tmp_path / "b.png")
    plot_report(aggregate("c", [("mh", "phirl", s)]), tmp_path / "c.png")
    assert shapes == [(1, 2), (3, 1), (1, 1)]  # rows x datasets
