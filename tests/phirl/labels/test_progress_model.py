"""The progress model (online PHIRL's learned annotator): data, fit quality, labels."""

import numpy as np
import pytest
from scipy.stats import spearmanr

from phirl.labels.progress import DemoProgress, Segment
from phirl.labels.progress_model import ProgressModel, ProgressModelAnnotator, interpolated_progress
from phirl.labels.reference_json import read_labels
from phirl.tasks.fastlift import OBS_KEYS, progress_from_state


def test_interpolated_progress_by_hand() -> None:
    labels = DemoProgress("d", [Segment(0, 2, 0.0, 20.0), Segment(2, 6, 20.0, 60.0)])
    steps, values = interpolated_progress(labels, num_frames=8)
    assert steps.tolist() == [0, 1, 2, 3, 4, 5, 6]
    assert values.tolist() == [0.0, 10.0, 20.0, 30.0, 40.0, 50.0, 60.0]
    with pytest.raises(ValueError, match="frame 6 of 5"):
        interpolated_progress(labels, num_frames=5)


def test_fit_on_labelled_demos_ranks_held_out_frames_like_the_oracle(mh_dataset, mh_files) -> None:
    labels, _ = read_labels(mh_files[1])
    frames = {d.name: d.flat_obs(OBS_KEYS) for d in mh_dataset.demos}
    # two thirds of the demos (every skill) to fit on, the rest held out
    train = {n: labels[n] for i, n in enumerate(labels) if i % 3}
    model = ProgressModel(frames["demo_0"].shape[1], seed=0)
    mse = model.fit(frames, train, epochs=150)
    assert mse < 50.0  # the labels it saw carry noise 3 and rounding to 5
    held = mh_dataset.demos[::3]
    pred = np.concatenate([model.predict(d.flat_obs(OBS_KEYS)[:-1]) for d in held])
    true = np.concatenate([[progress_from_state(s) for s in d.states] for d in held])
    assert float(np.abs(pred - true).mean()) <= 6.0  # measured 3.2 progress points
    assert spearmanr(pred, true).statistic >= 0.7  # measured 0.79 (oracle ties: 0 far away, 100 lifted)
    assert pred.min() >= 0.0 and pred.max() <= 100.0
    with pytest.raises(ValueError, match="no labelled demo"):
        ProgressModel(11).fit(frames, {"elsewhere": labels["demo_0"]})


def test_annotator_labels_the_service_segments_of_a_trajectory(mh_dataset, mh_files) -> None:
    labels, _ = read_labels(mh_files[1])
    frames = {d.name: d.flat_obs(OBS_KEYS) for d in mh_dataset.demos}
    model = ProgressModel(11, seed=0)
    model.fit(frames, labels, epochs=20)
    demo = mh_dataset.demos[0]
    out = ProgressModelAnnotator(model).annotate(demo, frames[demo.name])
    ends = [s.end_step for s in out.segments]
    assert len(out.segments) == 10 and out.segments[0].start_step == 0 and ends[-1] == len(demo) - 1
    assert ends == [s.end_step for s in labels[demo.name].segments]  # the simulated annotator's too
    assert out.meta == {"annotator": "progress_model", "source": "model"}
    expected = model.predict(frames[demo.name][ends])
    assert [s.end_progress for s in out.segments] == pytest.approx(expected.tolist())
