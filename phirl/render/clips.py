"""Render a dataset's demos to video clips for annotators.

robosuite datasets replay headless (``MUJOCO_GL=egl``); FastLift datasets are drawn with numpy
(:func:`phirl.tasks.fastlift.render_state`). For each demo: replay its states, write one H.264
MP4 of the whole demo, one per segment (10 equal segments by default, the segment boundaries of
the labels), and a JPEG poster of each segment's end frame. MP4s are ``yuv420p`` so Chromium plays
them. A demo is written into a temporary folder and renamed into place when complete, so an
interrupted run resumes by skipping finished demos. ``manifest.json`` maps demo -> segments ->
frames -> files.

Layout::

    OUT/manifest.json
    OUT/demo_0/full.mp4
    OUT/demo_0/seg_00.mp4 ... seg_09.mp4
    OUT/demo_0/seg_00.jpg ... seg_09.jpg     (poster: the segment's end frame)
    OUT/demo_0/demo.json                      (this demo's manifest entry)
"""

from __future__ import annotations

import itertools
import json
import multiprocessing
import os
import shutil
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")

from phirl.common.files import atomic_write_text
from phirl.demos.hdf5 import ENV_TYPE_ROBOSUITE, DatasetFormatError, Demo, read_dataset
from phirl.labels.progress import equal_segments
from phirl.render import CLIP_SIZE
from phirl.tasks import FASTLIFT_ID

#: Frames per second of the clips: the tasks' control rate, so a clip plays in real time.
FPS = 20


@dataclass(frozen=True)
class RenderSpec:
    """What to render."""

    camera: str = "agentview"
    size: int = CLIP_SIZE
    segments: int = 10
    fps: int = FPS


class _Mp4Writer:
    """H.264 / yuv420p encoding in-process (PyAV, libx264 on one thread).

    In-process, because a demo is 11 clips and an ffmpeg subprocess per clip cost more than the
    encoding itself (about 25 ms each to start, plus the pipe).
    """

    def __init__(self, path: Path, fps: int, size: int) -> None:
        import av

        self._container = av.open(str(path), mode="w", options={"movflags": "faststart"})
        self._stream = self._container.add_stream("libx264", rate=fps)
        self._stream.width = size
        self._stream.height = size
        self._stream.pix_fmt = "yuv420p"
        self._stream.thread_count = 1
        self._stream.options = {"preset": "veryfast", "crf": "23"}
        self._frame_type = av.VideoFrame

    def append_data(self, frame: np.ndarray) -> None:
        """Encode one RGB frame."""
        video_frame = self._frame_type.from_ndarray(frame, format="rgb24")
        for packet in self._stream.encode(video_frame):
            self._container.mux(packet)

    def close(self) -> None:
        """Flush the encoder and finish the file."""
        for packet in self._stream.encode():
            self._container.mux(packet)
        self._container.close()


def _mp4_writer(path: Path, fps: int, size: int) -> _Mp4Writer:
    return _Mp4Writer(path, fps, size)


def _write_jpeg(path: Path, frame: np.ndarray) -> None:
    import imageio.v2 as imageio

    imageio.imwrite(path, frame, quality=90)


def render_demo(env: Any, demo: Demo, out: Path, spec: RenderSpec) -> dict[str, Any]:
    """Render one demo into ``out/<demo name>`` (atomically) and return its manifest entry."""
    final = out / demo.name
    tmp = out / f".{demo.name}.tmp"
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    if hasattr(env, "reset_to"):  # robosuite: the demo's own scene first
        from phirl.demos.replay import restore_scene

        restore_scene(env, demo)
    n = len(demo.states)
    bounds = [int(b) for b in equal_segments(n, spec.segments)]
    spans = list(itertools.pairwise(bounds))
    # Frames stream into the encoders as they are rendered (nothing is held in memory); a
    # boundary frame ends one segment and starts the next.
    full = _mp4_writer(tmp / "full.mp4", spec.fps, spec.size)
    open_segments: dict[int, Any] = {}
    segments = []
    try:
        for t, state in enumerate(demo.states):
            env.set_sim_state(state)
            frame = env.render_frame(spec.camera, spec.size)
            full.append_data(frame)
            for i, (start, end) in enumerate(spans):
                if t == start:
                    open_segments[i] = _mp4_writer(tmp / f"seg_{i:02d}.mp4", spec.fps, spec.size)
                if start <= t <= end:
                    open_segments[i].append_data(frame)
                if t == end:
                    open_segments.pop(i).close()
                    _write_jpeg(tmp / f"seg_{i:02d}.jpg", frame)
    finally:
        full.close()
        for writer in open_segments.values():
            writer.close()
    for i, (start, end) in enumerate(spans):
        segments.append(
            {
                "index": i,
                "start_frame": start,
                "end_frame": end,
                "num_frames": end - start + 1,
                "clip": f"{demo.name}/seg_{i:02d}.mp4",
                "poster": f"{demo.name}/seg_{i:02d}.jpg",
            }
        )
    entry = {"frames": n, "full": f"{demo.name}/full.mp4", "segments": segments}
    (tmp / "demo.json").write_text(json.dumps(entry, indent=2))
    shutil.rmtree(final, ignore_errors=True)
    os.replace(tmp, final)
    return entry


def _render_chunk(
    path: str,
    names: list[str],
    out: str,
    spec: RenderSpec,
    on_demo: Callable[[str], None] | None = None,
) -> dict[str, dict[str, Any]]:
    """Render ``names`` with one env; ``on_demo`` after each (in-process runs only)."""
    from phirl.demos.replay import env_for_dataset

    dataset = read_dataset(path, load_obs=False)
    by_name = dataset.by_name()
    robosuite = dataset.env_args.get("type") == ENV_TYPE_ROBOSUITE
    overrides = {"render_camera": spec.camera, "render_size": spec.size} if robosuite else {}
    env = env_for_dataset(dataset, **overrides)
    entries = {}
    try:
        for name in names:
            entries[name] = render_demo(env, by_name[name], Path(out), spec)
            if on_demo is not None:
                on_demo(name)
    finally:
        env.close()
    return entries


def _finished(out: Path, name: str) -> dict[str, Any] | None:
    meta = out / name / "demo.json"
    if not meta.is_file():
        return None
    try:
        return dict(json.loads(meta.read_text()))
    except json.JSONDecodeError:
        return None


def render_dataset(
    path: str | os.PathLike[str],
    out: str | os.PathLike[str],
    spec: RenderSpec | None = None,
    workers: int = 1,
    on_demo: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Render every demo not yet rendered; write and return the manifest.

    ``workers`` processes each render a share of the demos (one env each). ``on_demo`` is called
    with a demo's name whenever one is finished or skipped (progress bars).
    """
    spec = spec or RenderSpec()
    out = Path(out)
    dataset = read_dataset(path, load_obs=False)
    if dataset.env_args.get("type") != ENV_TYPE_ROBOSUITE and dataset.env_name != FASTLIFT_ID:
        raise DatasetFormatError(
            f"{path}: only robosuite and FastLift datasets can be rendered, not {dataset.env_name!r}"
        )
    out.mkdir(parents=True, exist_ok=True)
    entries: dict[str, dict[str, Any]] = {}
    todo = []
    for demo in dataset.demos:
        done = _finished(out, demo.name)
        if done is not None and done.get("frames") == len(demo):
            entries[demo.name] = done
            if on_demo is not None:
                on_demo(demo.name)
        else:
            todo.append(demo.name)
    workers = max(1, min(workers, len(todo)))
    if todo:
        if workers == 1:
            entries.update(_render_chunk(str(path), todo, str(out), spec, on_demo))
        else:
            # spawn, not fork: a forked child would inherit the parent's GL state.
            ctx = multiprocessing.get_context("spawn")
            with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
                # Small chunks: each costs one env construction, and finishes a progress-bar tick.
                size = max(1, min(4, len(todo) // workers))
                chunks = [todo[i : i + size] for i in range(0, len(todo), size)]
                futures = [pool.submit(_render_chunk, str(path), c, str(out), spec) for c in chunks]
                for fut in as_completed(futures):
                    got = fut.result()
                    entries.update(got)
                    if on_demo is not None:
                        for name in got:
                            on_demo(name)
    manifest = {
        "dataset": str(Path(path).resolve()),
        "env_name": dataset.env_name,
        "camera": spec.camera,
        "size": spec.size,
        "fps": spec.fps,
        "segments_per_demo": spec.segments,
        "demos": {d.name: entries[d.name] for d in dataset.demos},
    }
    atomic_write_text(out / "manifest.json", json.dumps(manifest, indent=2))
    return manifest
