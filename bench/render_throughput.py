"""Clip rendering frames/s over raw MuJoCo offscreen rendering of the same states.

    MUJOCO_GL=egl python bench/render_throughput.py [--demos 4] [--size 256]

Raw: one ``mujoco.Renderer`` on the dataset's model, ``update_scene`` + ``render`` for every stored
state, nothing else. Ours: ``render_dataset`` with one worker (replay, render, H.264 encoding of
the full demo and its segments, posters, manifest). Same states, same process count, one run.
Writes ``bench/out/render_throughput.json`` (goal: ratio >= 0.8).
"""

from __future__ import annotations

import argparse
import json
import shutil
import time
from pathlib import Path

OUT = Path(__file__).resolve().parent / "out"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--demos", type=int, default=4)
    ap.add_argument("--size", type=int, default=256)
    ap.add_argument("--camera", default="agentview")
    args = ap.parse_args()
    import mujoco

    from phirl.demos.generate import generate
    from phirl.demos.hdf5 import write_dataset
    from phirl.demos.replay import env_for_dataset
    from phirl.render.clips import RenderSpec, render_dataset

    OUT.mkdir(exist_ok=True)
    ds = generate("lift", "better", args.demos, seed=0)
    path = OUT / "render_bench.hdf5"
    write_dataset(path, ds)
    frames = sum(len(d) for d in ds.demos)

    env = env_for_dataset(ds, render_camera=args.camera, render_size=args.size)
    model, data = env.sim.model._model, env.sim.data._data
    renderer = mujoco.Renderer(model, height=args.size, width=args.size)
    t0 = time.perf_counter()
    for demo in ds.demos:
        for state in demo.states:
            data.time = state[0]
            data.qpos[:] = state[1 : 1 + model.nq]
            data.qvel[:] = state[1 + model.nq : 1 + model.nq + model.nv]
            mujoco.mj_forward(model, data)
            renderer.update_scene(data, camera=args.camera)
            renderer.render()
    raw = frames / (time.perf_counter() - t0)
    renderer.close()
    env.close()

    out = OUT / "render_bench_clips"
    shutil.rmtree(out, ignore_errors=True)
    t0 = time.perf_counter()
    render_dataset(path, out, RenderSpec(camera=args.camera, size=args.size), workers=1)
    ours = frames / (time.perf_counter() - t0)
    result = {
        "frames": frames,
        "size": args.size,
        "raw_frames_per_s": round(raw, 1),
        "ours_frames_per_s": round(ours, 1),
        "ratio": round(ours / raw, 3),
    }
    (OUT / "render_throughput.json").write_text(json.dumps(result, indent=2))
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
