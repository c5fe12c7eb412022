"""Render a robosuite dataset's demos to video clips for annotators.

For each demo: replay its states headless (``MUJOCO_GL=egl``), write one H.264 MP4 of the whole
demo, one per segment (10 equal segments by default, the segment boundaries of the labels), and a
JPEG poster of each segment's end frame. MP4s are ``yuv420p`` so Chromium plays them. A demo is
written into a temporary folder and renamed into place when complete, so an interrupted run
resumes by skipping finished demos. ``manifest.json`` maps demo -> segments -> frames -> files.

Layout::

    OUT/manifest.json
    OUT/demo_0/full.mp4
    OUT/demo_0/seg_00.mp4 ... seg_09.mp4
    OUT/demo_0/seg_00.jpg ... seg_09.jpg     (poster: the segment's end frame)
    OUT/demo_0/demo.json                      (this demo's manifest entry)
"""

from __future__ import annotations

import json
import multiprocessing
import os
import shutil
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")

from phirl.demos.hdf5 import ENV_TYPE_ROBOSUITE, DatasetFormatError, Demo, read_dataset
from phirl.labels.progress import equal_segments

#: Frames per second of the clips: the tasks' control rate, so a clip plays in real time.
FPS = 20


@dataclass(frozen=True)
class RenderSpec:
    """What to render."""

    camera: str = "agentview"
    size: int = 256
    segments: int = 10
    fps: int = FPS


def _write_mp4(path: Path, frames: Sequence[np.ndarray], fps: int) -> None:
    import imageio.v2 as imageio

    # macro_block_size=1 keeps odd sizes exact; libx264 needs even sizes, which 16-multiples are.
    with imageio.get_writer(
        path,
        fps=fps,
        codec="libx264",
        pixelformat="yuv420p",
        macro_block_size=1,
        quality=7,
        ffmpeg_log_level="error",
    ) as writer:
        for frame in frames:
            writer.append_data(frame)


def _write_jpeg(path: Path, frame: np.ndarray) -> None:
    import imageio.v2 as imageio

    imageio.imwrite(path, frame, quality=90)


def render_demo(env: Any, demo: Demo, out: Path, spec: RenderSpec) -> dict[str, Any]:
    """Render one demo into ``out/<demo name>`` (atomically) and return its manifest entry."""
    final = out / demo.name
    tmp = out / f".{demo.name}.tmp"
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    env.reset_to(demo.states[0], demo.model_file or None)
    frames = []
    for state in demo.states:
        env.set_sim_state(state)
        frames.append(env.render_frame(spec.camera, spec.size))
    bounds = equal_segments(len(frames), spec.segments)
    _write_mp4(tmp / "full.mp4", frames, spec.fps)
    segments = []
    for i in range(len(bounds) - 1):
        start, end = int(bounds[i]), int(bounds[i + 1])
        clip, poster = f"seg_{i:02d}.mp4", f"seg_{i:02d}.jpg"
        _write_mp4(tmp / clip, frames[start : end + 1], spec.fps)
        _write_jpeg(tmp / poster, frames[end])
        segments.append(
            {
                "index": i,
                "start_frame": start,
                "end_frame": end,
                "num_frames": end - start + 1,
                "clip": f"{demo.name}/{clip}",
                "poster": f"{demo.name}/{poster}",
            }
        )
    entry = {"frames": len(frames), "full": f"{demo.name}/full.mp4", "segments": segments}
    (tmp / "demo.json").write_text(json.dumps(entry, indent=2))
    shutil.rmtree(final, ignore_errors=True)
    os.replace(tmp, final)
    return entry


def _render_chunk(path: str, names: list[str], out: str, spec: RenderSpec) -> dict[str, dict[str, Any]]:
    from phirl.demos.replay import env_for_dataset

    dataset = read_dataset(path, load_obs=False)
    by_name = dataset.by_name()
    env = env_for_dataset(dataset, render_camera=spec.camera, render_size=spec.size)
    try:
        return {n: render_demo(env, by_name[n], Path(out), spec) for n in names}
    finally:
        env.close()


def _render_serial(
    path: str,
    names: list[str],
    out: Path,
    spec: RenderSpec,
    entries: dict[str, dict[str, Any]],
    on_demo: Callable[[str], None] | None,
) -> None:
    from phirl.demos.replay import env_for_dataset

    dataset = read_dataset(path, load_obs=False)
    by_name = dataset.by_name()
    env = env_for_dataset(dataset, render_camera=spec.camera, render_size=spec.size)
    try:
        for name in names:
            entries[name] = render_demo(env, by_name[name], out, spec)
            if on_demo is not None:
                on_demo(name)
    finally:
        env.close()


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
    if dataset.env_args.get("type") != ENV_TYPE_ROBOSUITE:
        raise DatasetFormatError(f"{path}: only robosuite datasets (env_args type 1) can be rendered")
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
            _render_serial(str(path), todo, out, spec, entries, on_demo)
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
    tmp = out / "manifest.json.tmp"
    tmp.write_text(json.dumps(manifest, indent=2))
    os.replace(tmp, out / "manifest.json")
    return manifest
