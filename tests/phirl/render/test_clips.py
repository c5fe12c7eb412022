"""Rendering a dataset to per-segment MP4s, posters and a manifest."""

from __future__ import annotations

import itertools
import json
import os
from pathlib import Path

import pytest

pytest.importorskip("robosuite")
os.environ.setdefault("MUJOCO_GL", "egl")

import av
import imageio.v2 as imageio

from phirl.demos.generate import generate
from phirl.demos.hdf5 import write_dataset
from phirl.render.clips import RenderSpec, render_dataset


def _decode(path: Path) -> tuple[int, tuple[int, int], str]:
    """Decode every frame (as Chromium would have to): count, size, codec."""
    with av.open(str(path)) as container:
        stream = container.streams.video[0]
        assert stream.codec_context.pix_fmt == "yuv420p"
        frames = [f.to_ndarray(format="rgb24") for f in container.decode(stream)]
        assert all(f.shape == (64, 64, 3) for f in frames)
        return len(frames), (stream.width, stream.height), stream.codec_context.name


def test_two_demo_file_renders_playable_clips(tmp_path: Path) -> None:
    demos = tmp_path / "lift.hdf5"
    ds = generate("lift", "better", 2, seed=0)
    write_dataset(demos, ds)
    out = tmp_path / "clips"
    manifest = render_dataset(demos, out, RenderSpec(size=64, segments=10), workers=2)
    assert json.loads((out / "manifest.json").read_text()) == manifest
    for demo in ds.demos:
        entry = manifest["demos"][demo.name]
        assert entry["frames"] == len(demo)
        assert _decode(out / entry["full"]) == (len(demo), (64, 64), "h264")
        segs = entry["segments"]
        assert len(segs) == 10 and segs[0]["start_frame"] == 0 and segs[-1]["end_frame"] == len(demo) - 1
        for a, b in itertools.pairwise(segs):
            assert a["end_frame"] == b["start_frame"]
        for seg in segs:
            n, _, _ = _decode(out / seg["clip"])
            assert n == seg["end_frame"] - seg["start_frame"] + 1
            assert imageio.imread(out / seg["poster"]).shape == (64, 64, 3)
    # A second run resumes: finished demos are skipped, files untouched.
    stamp = (out / "demo_0" / "full.mp4").stat().st_mtime_ns
    seen: list[str] = []
    render_dataset(demos, out, RenderSpec(size=64, segments=10), on_demo=seen.append)
    assert seen == ["demo_0", "demo_1"]
    assert (out / "demo_0" / "full.mp4").stat().st_mtime_ns == stamp
