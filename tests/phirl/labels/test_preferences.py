"""Segment preferences: sampling, the simulated judge (ties, error rate), the file format."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from phirl.demos.hdf5 import DemoDataset
from phirl.labels.preferences import (
    PreferenceFormatError,
    PreferenceLabel,
    SegmentRef,
    SimulatedPreferenceAnnotator,
    read_preferences,
    sample_pairs,
    write_preferences,
)


def _progress_linear(seg: SegmentRef, frame: int) -> float:
    # Demo "fast" gains 2 points a frame, demo "slow" 1 point.
    return (2.0 if seg.demo == "fast" else 1.0) * frame


def test_judge_prefers_more_progress_and_ties_within_margin() -> None:
    judge = SimulatedPreferenceAnnotator(tie_margin=1.0)
    rng = np.random.default_rng(0)
    fast, slow = SegmentRef("fast", 0, 10), SegmentRef("slow", 0, 10)
    assert judge.judge((fast, slow), _progress_linear, rng).label == "left"  # 20 vs 10
    assert judge.judge((slow, fast), _progress_linear, rng).label == "right"
    # 2 * 5 = 10 vs 1 * 10.5 -> |10 - 10.5| <= 1: a tie.
    near = SegmentRef("slow", 0, 10)
    half = SegmentRef("fast", 0, 5)
    assert judge.judge((half, near), _progress_linear, rng).label == "equal"


def test_error_rate_flips_that_share_of_answers() -> None:
    judge = SimulatedPreferenceAnnotator(error_rate=0.2, tie_margin=0.0)
    rng = np.random.default_rng(1)
    pair = (SegmentRef("fast", 0, 10), SegmentRef("slow", 0, 10))
    labels = [judge.judge(pair, _progress_linear, rng).label for _ in range(2000)]
    wrong = labels.count("right") / len(labels)
    assert abs(wrong - 0.2) < 0.03 and labels.count("equal") == 0


def test_pairs_are_distinct_equal_segments(mh_dataset: DemoDataset) -> None:
    pairs = sample_pairs(mh_dataset.demos[:3], 50, np.random.default_rng(0), num_segments=10)
    lengths = {d.name: len(d) for d in mh_dataset.demos[:3]}
    assert len(pairs) == 50
    for a, b in pairs:
        assert a != b
        for seg in (a, b):
            assert 0 <= seg.start_step < seg.end_step <= lengths[seg.demo] - 1


def test_round_trip_and_bad_files(tmp_path: Path) -> None:
    lab = PreferenceLabel(SegmentRef("demo_1", 0, 9), SegmentRef("demo_2", 9, 18), "left", "ann", "human")
    path = tmp_path / "prefs.json"
    assert write_preferences(path, [lab]) == 1
    assert read_preferences(path) == [lab]
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"pairs": [{**json.loads(path.read_text())["pairs"][0], "label": "both"}]}))
    with pytest.raises(PreferenceFormatError, match="pair 0: label 'both'"):
        read_preferences(bad)
    bad.write_text(
        json.dumps(
            {
                "pairs": [
                    {
                        "left": {"demo": "d", "start_step": 5, "end_step": 5},
                        "right": {"demo": "d", "start_step": 0, "end_step": 3},
                        "label": "left",
                    }
                ]
            }
        )
    )
    with pytest.raises(PreferenceFormatError, match="pair 0 left"):
        read_preferences(bad)
