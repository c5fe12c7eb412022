import json
from pathlib import Path

import numpy as np
import pytest

from phirl.labels.progress import DemoProgress, Segment, equal_segments
from phirl.labels.reference_json import LabelFormatError, read_labels, write_labels
from phirl.labels.simulated import SimulatedAnnotator

DATA = Path(__file__).resolve().parents[2] / "data" / "reference"
SHARED = Path(__file__).resolve().parents[4] / "shared" / "reference-annotations"


def test_reads_the_published_fixtures_with_their_quirks() -> None:
    labels, report = read_labels(DATA)
    assert report.demos == 4
    assert report.segment_counts == {6: 1, 10: 3}
    assert report.decreasing >= 1  # lift_ph demo_101 goes down
    assert report.edited_starts >= 1  # lift_ph demo_52 was hand edited
    can = labels["can_ph_demo_1"]
    frames, values = can.boundaries()
    assert frames.tolist() == [0, 19, 39, 59, 78, 98, 117]
    assert values.tolist() == [0, 20, 35, 50, 60, 80, 100]


def test_boundary_values_are_the_segment_end_judgements() -> None:
    demo = DemoProgress("d", [Segment(0, 5, 0, 10), Segment(5, 9, 15, 30)])
    frames, values = demo.boundaries()
    assert frames.tolist() == [0, 5, 9]
    assert values.tolist() == [0, 10, 30]  # the edited start (15) is not used


@pytest.mark.skipif(not SHARED.is_dir(), reason="shared/reference-annotations is not beside the repo")
def test_reads_every_published_file() -> None:
    for sub, n in (("lift_ph", 38), ("can-pick_ph", 30)):
        labels, report = read_labels(SHARED / sub)
        assert report.demos == n
        assert all(d.segments[-1].end_step > 0 for d in labels.values())


@pytest.mark.parametrize(
    ("payload", "message"),
    [
        ({"start_step": 0}, "non-empty JSON list"),
        ([{"start_step": 0, "end_step": 5, "start_progress": 0}], "missing end_progress"),
        ([{"start_step": 0, "end_step": 5, "start_progress": 0, "end_progress": "50"}], "finite number"),
        ([{"start_step": 0, "end_step": 5, "start_progress": 0, "end_progress": 101}], "within 0-100"),
        (
            [{"start_step": 6, "end_step": 5, "start_progress": 0, "end_progress": 10}],
            "start_step <= end_step",
        ),
    ],
)
def test_malformed_files_are_rejected_with_the_reason(tmp_path: Path, payload, message: str) -> None:
    (tmp_path / "demo_1.json").write_text(json.dumps(payload))
    with pytest.raises(LabelFormatError, match=message):
        read_labels(tmp_path)


def test_write_read_round_trip(tmp_path: Path) -> None:
    demos = [DemoProgress("demo_3", [Segment(0, 4, 0, 12.5), Segment(4, 8, 12.5, 90)])]
    write_labels(tmp_path, demos)
    back, _ = read_labels(tmp_path)
    assert back["demo_3"].segments == demos[0].segments


def test_equal_segments() -> None:
    assert equal_segments(101, 10).tolist() == list(range(0, 101, 10))
    assert equal_segments(4, 10).tolist() == [0, 1, 2, 3]


def test_simulated_annotator_scale_offset_rounding() -> None:
    ann = SimulatedAnnotator(scale=0.5, offset=10, rounding=5)
    out = ann.judge(np.array([0.0, 33.0, 100.0, 250.0]), np.random.default_rng(0))
    assert out.tolist() == [10.0, 25.0, 60.0, 100.0]


def test_simulated_labels_follow_the_oracle(mh_dataset) -> None:
    from phirl.tasks.fastlift import progress_from_state

    demo = mh_dataset.demos[0]
    labels = SimulatedAnnotator().annotate(demo, progress_from_state, np.random.default_rng(0))
    assert len(labels.segments) == 10
    assert labels.segments[-1].end_step == len(demo) - 1
    frames, values = labels.boundaries()
    assert values[-1] == pytest.approx(round(progress_from_state(demo.states[frames[-1]])))


def test_every_problem_of_every_file_is_listed_and_overlaps_are_refused(tmp_path: Path) -> None:
    from typer.testing import CliRunner

    from phirl.cli import app

    seg = {"start_step": 0, "end_step": 10, "start_progress": 0, "end_progress": 10}
    (tmp_path / "demo_0.json").write_text(json.dumps([seg, seg | {"start_step": 5, "end_step": 20}]))
    (tmp_path / "demo_1.json").write_text(json.dumps([seg | {"end_progress": 101}, seg | {"start_step": -1}]))
    (tmp_path / "demo_2.json").write_text(json.dumps([seg]))  # a good one among them
    with pytest.raises(LabelFormatError) as caught:
        read_labels(tmp_path)
    problems = caught.value.problems
    assert len(problems) == 3 and str(caught.value).startswith("3 problems: ")
    assert "demo_0.json: segment 1: starts at step 5, before segment 0 ends (10)" in problems[0]
    assert "demo_1.json: segment 0: 'end_progress' must be within 0-100" in problems[1]
    assert "demo_1.json: segment 1: steps must be whole numbers" in problems[2]
    r = CliRunner().invoke(app, ["labels", "check", str(tmp_path)])
    assert r.exit_code == 2 and "3 problems" in r.output and "overlap" in " ".join(r.output.split())
    # a long list is cut in the message, never in ``problems``
    many = LabelFormatError([f"p{i}" for i in range(30)])
    assert len(many.problems) == 30 and str(many).endswith("p19; and 10 more")
