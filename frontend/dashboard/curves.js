// A training job's learning curve, live: uPlot charts (vendor/uplot) of what each round logs, new
// rounds appended as they arrive (?after=), so a running job's curve grows while one watches.
//   returns: the training episodes' return and, when the job evaluates, the evaluation return;
//   learner: the discriminator's accuracy (0-1, right axis) and the reward learner's losses.

import uPlot from "../vendor/uplot/uPlot.esm.js";
import { api } from "../api.js";
import { $ } from "./ui.js";

const RETURNS = [
  ["train_env_return", "training return", "#2457c5"],
  ["eval_return", "evaluation return", "#0a8a4a"],
];
const ACCURACY = [["disc_acc", "discriminator accuracy", "#c52457"]];
const LOSSES = [
  ["align_loss", "alignment loss", "#7a3db8"],
  ["align_delta", "delta", "#b8863d"],
  ["align_magnitude", "magnitude", "#3d9fb8"],
  ["align_potential", "potential", "#6b8e23"],
  ["align_completion", "completion", "#8b4513"],
  ["pref_loss", "preference loss", "#555"],
  ["rank_loss", "ranking loss", "#a0522d"],
];

let shown = null; // {job, rows, charts}

function columns(rows, keys) {
  return keys.filter(([k]) => rows.some((r) => typeof r[k] === "number"));
}

function chartData(rows, keys) {
  return [rows.map((r) => r.steps), ...keys.map(([k]) => rows.map((r) => (typeof r[k] === "number" ? r[k] : null)))];
}

function build(box, title, rows, left, right = []) {
  const width = Math.max(320, Math.min(box.clientWidth || 800, 1200));
  const series = [
    { label: "steps" },
    ...left.map(([, label, stroke]) => ({ label, stroke, scale: "left", spanGaps: true, points: { show: rows.length < 60 } })),
    ...right.map(([, label, stroke]) => ({ label, stroke, scale: "right", spanGaps: true, points: { show: false } })),
  ];
  const axes = [
    { label: "env steps" },
    { scale: "left", label: title },
  ];
  if (right.length) axes.push({ scale: "right", side: 1, label: "accuracy", grid: { show: false } });
  const scales = { x: { time: false } };
  if (right.length) scales.right = { range: [0, 1] };
  const node = document.createElement("div");
  box.append(node);
  return new uPlot({ width, height: 220, series, axes, scales, legend: { live: true } }, chartData(rows, [...left, ...right]), node);
}

function draw() {
  const box = $("curve");
  box.replaceChildren();
  const { rows } = shown;
  box.dataset.rounds = String(rows.length);
  const returns = columns(rows, RETURNS);
  const accuracy = columns(rows, ACCURACY);
  const losses = columns(rows, LOSSES);
  shown.parts = [];
  if (returns.length) shown.parts.push([build(box, "return", rows, returns), returns]);
  if (accuracy.length || losses.length) shown.parts.push([build(box, "loss", rows, losses, accuracy), [...losses, ...accuracy]]);
}

function title() {
  const { job, rows } = shown;
  $("curve-title").textContent = `Learning curve: job ${job.id} (${job.spec.algo}, ${rows.length} rounds, ${job.status})`;
}

export async function showCurve(job) {
  const rows = await api(`/jobs/${job.id}/metrics`);
  shown = { job, rows, parts: [] };
  $("curve-box").hidden = false;
  title();
  draw();
}

// Called on every refresh with the jobs just read: new rounds of the shown job are appended.
export async function updateCurve(jobs) {
  if (!shown) return;
  const job = jobs.find((j) => j.id === shown.job.id);
  if (job) shown.job = job;
  const last = shown.rows.length ? shown.rows[shown.rows.length - 1].round : -1;
  const more = await api(`/jobs/${shown.job.id}/metrics?after=${last}`);
  title();
  if (!more.length) return;
  const hadKeys = JSON.stringify(shown.parts.map(([, keys]) => keys.map(([k]) => k)));
  shown.rows.push(...more);
  const keysNow = JSON.stringify([columns(shown.rows, RETURNS), [...columns(shown.rows, LOSSES), ...columns(shown.rows, ACCURACY)]].filter((k) => k.length).map((k) => k.map(([n]) => n)));
  if (hadKeys !== keysNow) {
    draw(); // a series appeared (the first evaluation): the charts are rebuilt with it
    return;
  }
  for (const [chart, keys] of shown.parts) chart.setData(chartData(shown.rows, keys));
  $("curve").dataset.rounds = String(shown.rows.length);
}
