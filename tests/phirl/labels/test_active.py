"""Active choice of demos to annotate (issue 20): ensemble disagreement, rounds, and the random start."""

from __future__ import annotations

import numpy as np
import pytest

from phirl.common import streams
from phirl.labels.active import ActiveSettings, choose_active, choose_random, ensemble_disagreement
from phirl.labels.progress import DemoProgress, Segment


def _demo(name: str, x0: float, x1: float, n: int = 11) -> tuple[np.ndarray, DemoProgress]:
    """A 1-D demo whose feature goes x0 -> x1 while progress goes 0 -> 100 (labelled at both ends)."""
    frames = np.linspace(x0, x1, n)[:, None]
    return frames, DemoProgress(name, [Segment(0, n - 1, 0.0, 100.0)])


def test_a_demo_unlike_the_labelled_ones_scores_higher() -> None:
    # the labelled demos disagree on how fast progress grows with the feature: bootstrap fits differ
    # in slope, so they agree near the data and spread apart far from it
    demos = {f"near{i}": _demo(f"near{i}", 0.0, 1.0 + 0.3 * i) for i in range(4)}
    demos["far"] = _demo("far", 8.0, 9.0)
    demos["near_unlabelled"] = _demo("near_unlabelled", 0.0, 1.4)
    frames = {name: f for name, (f, _) in demos.items()}
    labelled = {name: demos[name][1] for name in ("near0", "near1", "near2", "near3")}
    scores = ensemble_disagreement(
        frames, labelled, ["far", "near_unlabelled"], np.random.default_rng(0), ActiveSettings(members=8)
    )
    assert scores["far"] > 3 * scores["near_unlabelled"] > 0


def test_identical_bootstrap_fits_have_no_disagreement() -> None:
    # one labelled demo: every bootstrap sample is that demo, every member the same fit, sd 0
    frames = {"a": _demo("a", 0, 1)[0], "b": _demo("b", 3, 4)[0]}
    scores = ensemble_disagreement(frames, {"a": _demo("a", 0, 1)[1]}, ["b"], np.random.default_rng(1))
    assert scores["b"] == pytest.approx(0.0, abs=1e-12)


def test_choose_active_starts_at_random_then_takes_the_disagreed_demos() -> None:
    rng = np.random.default_rng(3)
    demos = {f"d{i}": _demo(f"d{i}", x, x + 1) for i, x in enumerate(rng.uniform(0, 1, 12))}
    demos |= {f"odd{i}": _demo(f"odd{i}", 20.0 + i, 21.0 + i) for i in range(3)}
    frames = {name: f for name, (f, _) in demos.items()}
    labels = {name: label for name, (_, label) in demos.items()}
    chosen = choose_active(frames, labels, k=8, seed=5)
    names = [c.demo for c in chosen]
    assert len(names) == len(set(names)) == 8
    # k=8: a start of 2 (25%) at random, as choose_random orders them; then one per round (12.5%)
    candidates = list(frames)
    assert chosen[:2] == choose_random(candidates, 2, 5)
    assert [c.round for c in chosen] == [0, 0, 1, 2, 3, 4, 5, 6]
    assert all(c.criterion == "disagreement" and c.score is not None and c.score >= 0 for c in chosen[2:])
    # the unusual demos are what the ensemble disagrees on, unless the random start holds them all
    if not all(n.startswith("odd") for n in names[:2]):
        assert any(n.startswith("odd") for n in names[2:4])
    assert choose_active(frames, labels, k=8, seed=5) == chosen  # deterministic for a seed


def test_choose_random_is_the_annotated_stream() -> None:
    order = streams.stream(7, streams.ANNOTATED).permutation(5)
    assert [c.demo for c in choose_random(list("abcde"), 3, 7)] == [list("abcde")[i] for i in order[:3]]


def test_refusals() -> None:
    frames = {"a": _demo("a", 0, 1)[0]}
    labels = {"a": _demo("a", 0, 1)[1]}
    with pytest.raises(ValueError, match="cannot choose 2 of 1 labelled demos"):
        choose_active(frames, labels, k=2, seed=0)
    with pytest.raises(ValueError, match="at least one labelled demo"):
        ensemble_disagreement(frames, {}, ["a"], np.random.default_rng(0))


def test_a_training_run_annotates_the_active_choice_and_records_why(tmp_path, mh_files) -> None:
    from phirl.train import Trainer, choose_annotated
    from tests.phirl.tiny import tiny_config

    cfg = tiny_config(mh_files, total_steps=512, annotated_selection="active", eval_every=0, keep_best=False)
    trainer = Trainer(cfg, tmp_path)
    summary = trainer.run()
    trainer.close()
    choices = summary["annotated_choices"]
    # 20% of the fixture's 36 demos: 7, a random start of 2, then 5 rounds of 1
    assert summary["annotated_selection"] == "active" and len(choices) == 7
    assert sorted(c["demo"] for c in choices) == summary["annotated_demos"]
    assert sorted(c["round"] for c in choices) == [0, 0, 1, 2, 3, 4, 5]
    assert {c["criterion"] for c in choices if c["round"]} == {"disagreement"}
    # the same seed's random choice keeps its demos and order (runs before this option are unchanged)
    random_cfg = tiny_config(mh_files, total_steps=512, eval_every=0, keep_best=False)
    random_trainer = Trainer(random_cfg, tmp_path / "random")
    random_summary = random_trainer.run()
    random_trainer.close()
    assert random_summary["annotated_selection"] == "random"
    assert {c["criterion"] for c in random_summary["annotated_choices"]} == {"random"}
    assert random_summary["annotated_demos"] == sorted(random_trainer.labels)
    from phirl.demos.hdf5 import read_dataset
    from phirl.labels.reference_json import read_labels

    labels, _ = read_labels(mh_files[1])
    dataset = read_dataset(mh_files[0], load_obs=False)
    assert sorted(choose_annotated(dataset, labels, 0.2, cfg.seed)) == random_summary["annotated_demos"]
    assert set(c["demo"] for c in choices if c["round"] == 0) <= set(random_summary["annotated_demos"])


def test_an_unknown_selection_is_refused(tmp_path, mh_files) -> None:
    from phirl.train import Trainer
    from tests.phirl.tiny import tiny_config

    with pytest.raises(ValueError, match=r"annotated_selection must be one of \('random', 'active'\)"):
        Trainer(tiny_config(mh_files, annotated_selection="clever"), tmp_path)


def test_the_service_s_features_are_the_low_dimensional_observations() -> None:
    from phirl.demos.hdf5 import Demo, DemoDataset
    from phirl.labels.active import feature_frames, feature_keys

    n = 4
    frames = {
        "eef": np.arange(3 * (n + 1), dtype=float).reshape(n + 1, 3),
        "gripper": np.arange(n + 1, dtype=float).reshape(n + 1, 1),
        "agentview_image": np.zeros((n + 1, 84, 84, 3)),
    }
    demo = Demo.from_episode("demo_0", np.zeros((n + 1, 2)), np.zeros((n, 7)), np.zeros(n), frames)
    dataset = DemoDataset({"env_name": "Lift"}, [demo])
    assert feature_keys(dataset) == ["eef", "gripper"]  # sorted; the camera image is not a feature
    got = feature_frames(dataset)["demo_0"]
    assert got.shape == (n + 1, 4) and got[-1].tolist() == [12.0, 13.0, 14.0, 4.0]
    only_images = DemoDataset(
        {"env_name": "Lift"},
        [
            Demo.from_episode(
                "d", np.zeros((n + 1, 2)), np.zeros((n, 7)), np.zeros(n), {"img": frames["agentview_image"]}
            )
        ],
    )
    with pytest.raises(ValueError, match="no low-dimensional observation"):
        feature_keys(only_images)


def test_a_round_depends_only_on_its_seed_round_and_labels() -> None:
    from phirl.labels.active import active_round

    rng = np.random.default_rng(0)
    demos = {f"d{i}": _demo(f"d{i}", x, x + 1 + i) for i, x in enumerate(rng.uniform(0, 3, 8))}
    frames = {name: f for name, (f, _) in demos.items()}
    labelled = {name: demos[name][1] for name in ("d0", "d1", "d2")}
    rest = [f"d{i}" for i in range(3, 8)]
    a = active_round(frames, labelled, rest, 2, 1, seed=4)
    assert a == active_round(frames, labelled, rest, 2, 1, seed=4)
    assert [c.round for c in a] == [1, 1] and a[0].score >= a[1].score
    # the scores are the ensemble's on the (seed, ACTIVE, round) stream
    scores = ensemble_disagreement(frames, labelled, rest, np.random.default_rng([4, streams.ACTIVE, 1]))
    assert [c.score for c in a] == sorted(scores.values(), reverse=True)[:2]


def test_held_out_progress_is_what_the_other_demos_say() -> None:
    from phirl.labels.active import held_out_progress

    # progress = 100 * feature on every demo; demo c's labels are off by +30 at its ends
    demos = {name: _demo(name, 0.0, 1.0 + 0.5 * i) for i, name in enumerate("abc")}
    frames = {name: np.linspace(0.0, 1.0, 11)[:, None] for name in demos}
    labels = {name: DemoProgress(name, [Segment(0, 10, 0.0, 100.0)]) for name in demos}
    labels["c"] = DemoProgress("c", [Segment(0, 5, 0.0, 80.0), Segment(5, 10, 80.0, 100.0)])
    got = held_out_progress(frames, labels, ActiveSettings(ridge=1e-9))
    # a and b: fitted on the others, which include c's 80 at the middle frame: off it by a little
    assert got["a"].shape == (1,) and got["a"][0] == pytest.approx(got["b"][0])
    # c: fitted on a and b alone (progress = 100 * feature exactly), so at frames 5 and 10: 50, 100
    assert got["c"] == pytest.approx([50.0, 100.0], abs=1e-6)
    # one labelled demo: nothing to learn from the others
    assert held_out_progress(frames, {"a": labels["a"]}) == {}
