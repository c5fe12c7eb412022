// The demo view's timeline: each label at its segment's end frame (one colour per annotator),
// each finished training job's learned reward g over the demo (scaled to 0-100, dashed), and a
// vertical line that follows the clip. Drawn with uPlot (vendor/uplot).

import uPlot from "../vendor/uplot/uPlot.esm.js";

const COLOURS = ["#2457c5", "#c52457", "#1f9d55", "#b7791f", "#6b46c1", "#2c7a7b"];
let chart = null;

// ``labels``: [{frame, value, annotator}], ``curves``: [{name, values (one per frame)}].
export function drawTimeline(box, length, labels, curves, video) {
  chart?.destroy();
  box.replaceChildren();
  const frames = Array.from({ length: length + 1 }, (_, f) => f);
  const annotators = [...new Set(labels.map((l) => l.annotator))];
  const points = annotators.map((who) => {
    const at = new Map(labels.filter((l) => l.annotator === who).map((l) => [l.frame, l.value]));
    return frames.map((f) => (at.has(f) ? at.get(f) : null));
  });
  const scaled = curves.map((c) => {
    // min-max scaled to the label axis: the shape over the demo is what compares with progress
    const lo = Math.min(...c.values);
    const span = Math.max(...c.values) - lo || 1;
    return frames.map((f) => (f < c.values.length ? (100 * (c.values[f] - lo)) / span : null));
  });
  const series = [
    { label: "frame" },
    ...annotators.map((who, k) => ({
      label: who,
      stroke: COLOURS[k % COLOURS.length],
      width: 0,
      points: { show: true, size: 9, fill: COLOURS[k % COLOURS.length] },
    })),
    ...curves.map((c, k) => ({ label: c.name, stroke: COLOURS[(k + 3) % COLOURS.length], dash: [5, 4], spanGaps: true, points: { show: false } })),
  ];
  const playing = {
    hooks: {
      draw: [
        (u) => {
          if (!video.duration) return;
          const x = u.valToPos((video.currentTime / video.duration) * length, "x", true);
          u.ctx.save();
          u.ctx.strokeStyle = "#1d1f23";
          u.ctx.lineWidth = 1.5;
          u.ctx.beginPath();
          u.ctx.moveTo(x, u.bbox.top);
          u.ctx.lineTo(x, u.bbox.top + u.bbox.height);
          u.ctx.stroke();
          u.ctx.restore();
        },
      ],
    },
  };
  const options = {
    width: Math.max(320, Math.min(box.clientWidth || 800, 1200)),
    height: 200,
    series,
    scales: { x: { time: false, range: [0, length] }, y: { range: [0, 100] } },
    axes: [{ label: "frame" }, { label: "progress" }],
    plugins: [playing],
  };
  const node = document.createElement("div");
  box.append(node);
  chart = new uPlot(options, [frames, ...points, ...scaled], node);
  box.dataset.labels = String(labels.length);
  box.dataset.curves = String(curves.length);
  video.ontimeupdate = () => chart?.redraw(false);
}
