"""The VLM annotator against a small local chat-completions server."""

import io

import numpy as np
import pytest
from matplotlib.image import imread

from phirl.labels.vlm import VLMAnnotator, VLMConfig, VLMError, parse_progress
from phirl.tasks.fastlift import render_state
from tests.fake_vlm import FakeVLM, serve


def test_parse_progress() -> None:
    assert parse_progress("Sure! [0, 12.5, 100]", 3) == [0.0, 12.5, 100.0]
    assert parse_progress("[1, 2] then [0, 50, 90]", 3) == [0.0, 50.0, 90.0]  # first array of 3
    with pytest.raises(VLMError, match="no JSON array of 3 numbers"):
        parse_progress("about half way", 3)
    with pytest.raises(VLMError, match="outside 0-100"):
        parse_progress("[0, 50, 140]", 3)
    with pytest.raises(VLMError, match="no JSON array"):
        parse_progress("[0, true, 1]", 3)


def test_annotate_sends_the_boundary_frames_and_reads_the_answer(mh_dataset) -> None:
    demo = mh_dataset.demos[0]
    with serve(FakeVLM()) as fake:
        cfg = VLMConfig(
            url=fake.url, model="gemma-3-12b-progress", api_key="sk-test", image_size=64, task="lift"
        )
        labels = VLMAnnotator(cfg, render_state).annotate(demo, np.zeros((len(demo) + 1, 11)))
    assert len(fake.requests) == 1
    body = fake.requests[0]["body"]
    assert body["model"] == "gemma-3-12b-progress" and body["temperature"] == 0
    assert "try to lift" in body["messages"][0]["content"][0]["text"]
    images = FakeVLM.images(fake.requests[0])
    assert len(images) == 11  # the first frame and the end of each of the 10 segments
    first = imread(io.BytesIO(images[0]))
    assert first.shape[:2] == (64, 64)
    assert np.allclose(first[..., :3], render_state(demo.states[0], 64) / 255.0, atol=1 / 255)
    assert [s.end_progress for s in labels.segments] == pytest.approx([10.0 * i for i in range(1, 11)])
    assert labels.segments[-1].end_step == len(demo) - 1
    assert labels.meta == {"annotator": "vlm", "source": "vlm"}


def test_retries_then_gives_up_with_the_reason(mh_dataset) -> None:
    demo = mh_dataset.demos[0]
    with serve(FakeVLM([503, "Progress: {values}"])) as fake:
        cfg = VLMConfig(url=fake.url, model="m", api_key="sk-test", image_size=32, retries=1)
        VLMAnnotator(cfg, render_state).annotate(demo, np.zeros((len(demo) + 1, 11)))
        assert len(fake.requests) == 2  # one failure, one retry that worked
    with serve(FakeVLM(["I cannot tell."])) as fake:
        cfg = VLMConfig(url=fake.url, model="m", api_key="sk-test", image_size=32, retries=1)
        with pytest.raises(VLMError, match=r"after 2 attempts.*no JSON array"):
            VLMAnnotator(cfg, render_state).annotate(demo, np.zeros((len(demo) + 1, 11)))
    with serve(FakeVLM()) as fake:
        cfg = VLMConfig(url=fake.url, model="m", api_key="wrong", image_size=32, retries=0)
        with pytest.raises(VLMError, match="401"):
            VLMAnnotator(cfg, render_state).annotate(demo, np.zeros((len(demo) + 1, 11)))


def test_online_rounds_with_the_vlm_skip_what_it_cannot_label(tmp_path, mh_files) -> None:
    from phirl.train import OnlineConfig, Trainer
    from tests.phirl.tiny import tiny_config

    online = OnlineConfig(every=1, trajectories=2, annotator="vlm")
    cfg = tiny_config(mh_files, total_steps=1024, eval_every=0, checkpoint_every=0, online=online)
    trainer = Trainer(cfg, tmp_path)
    with pytest.raises(ValueError, match=r"Trainer\.online\.vlm"):
        trainer.online.make_annotator("vlm")
    # round 1: both answered; round 2: the first answered, the second never
    with serve(FakeVLM(["{values}", "{values}", "{values}", "no idea"])) as fake:
        trainer.online.vlm = VLMConfig(url=fake.url, model="m", api_key="sk-test", image_size=32, retries=0)
        with pytest.warns(UserWarning, match="online_r2_1 not labelled"):
            trainer.run()
    assert sorted(trainer.online.labels) == ["online_r1_0", "online_r1_1", "online_r2_0"]
    assert all(lab.meta["source"] == "vlm" for lab in trainer.online.labels.values())
