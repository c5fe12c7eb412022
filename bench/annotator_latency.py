"""From Submit to the next clip playing, in the annotator app, measured with the browser's marks.

    python bench/annotator_latency.py [--labels 60] [--size 256]

Serves a fresh database (real uvicorn, one process) with rendered fast-task demos and a progress
campaign over six of them (60 segments); headless Debian Chromium opens the annotator screen and
submits ``--labels`` labels with the keyboard (a digit, then Enter), each once the previous
one's next clip plays and has been seen to its last frame (the screen takes no label before;
that wait is not part of the latency). For each, the page
records ``performance.mark("phirl:submit")`` when Submit fires and ``"phirl:clip-playing"`` when
the next segment's video starts playing; the script reports the median, p90 and max of the
difference. Clips come at ``--size`` pixels (the seed dataset uses 192). Writes
``bench/out/annotator_latency.json``.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
OUT = ROOT / "bench" / "out"

WAIT_SEEN = """() => new Promise((ok) => {
  const seen = () => document.getElementById("annotate").dataset.ready === "true";
  const check = () => (seen() ? ok(true) : setTimeout(check, 5));
  check();
})"""

WAIT_PLAYING = """(n) => new Promise((ok) => {
  const check = () => {
    const p = performance.getEntriesByName("phirl:clip-playing");
    if (p.length >= n) ok(true); else setTimeout(check, 5);
  };
  check();
})"""


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--labels", type=int, default=60, help="at most 60 (the campaign's segments)")
    ap.add_argument("--size", type=int, default=256)
    ap.add_argument("--chromium", default="/usr/bin/chromium")
    args = ap.parse_args()
    from playwright.sync_api import sync_playwright

    from tests.frontend.live import CHROMIUM_ARGS, live_server, render_demos

    OUT.mkdir(exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        demos, clips = render_demos(root, num=6, size=args.size)
        names = [f"demo_{i}" for i in range(6)]
        with live_server(root, demos, clips, names) as server, sync_playwright() as p:
            browser = p.chromium.launch(executable_path=args.chromium, headless=True, args=CHROMIUM_ARGS)
            page = browser.new_page(viewport={"width": 1280, "height": 800})
            page.goto(f"{server.url}/?token={server.annotator_token}")
            page.wait_for_function(WAIT_PLAYING, arg=1)
            lat = []
            t0 = time.perf_counter()
            for i in range(args.labels):
                page.wait_for_function(WAIT_SEEN)
                page.keyboard.press(str(i % 10))
                page.keyboard.press("Enter")
                if i == args.labels - 1:
                    break  # the last one leaves nothing to play
                page.wait_for_function(WAIT_PLAYING, arg=i + 2)
                got = page.evaluate(
                    """() => {
                      const s = performance.getEntriesByName("phirl:submit").at(-1).startTime;
                      const p = performance.getEntriesByName("phirl:clip-playing").at(-1).startTime;
                      return p - s;
                    }"""
                )
                lat.append(float(got))
            page.get_by_text("All done").wait_for()
            wall = time.perf_counter() - t0
            with server.as_annotator() as c:
                stored = len(c.get("/api/labels/progress", params={"campaign_id": server.campaign_id}).json())
            browser.close()
    ms = np.array(lat)
    result = {
        "labels": args.labels,
        "clip_size": args.size,
        "stored": stored,
        "median_ms": round(float(np.median(ms)), 1),
        "p90_ms": round(float(np.percentile(ms, 90)), 1),
        "max_ms": round(float(ms.max()), 1),
        "labels_per_min": round(60 * args.labels / wall, 1),
    }
    (OUT / "annotator_latency.json").write_text(json.dumps({**result, "latencies_ms": lat}, indent=2))
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
