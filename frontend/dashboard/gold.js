// Gold items of a progress campaign (issue 20): the reference progress of some segments, mixed
// into annotators' queues unmarked at the campaign's rate, and each annotator scored on them:
// mean (absolute) error, the offset and scale of label ~ scale * gold + offset, and the error
// over time in blocks of 10 labels (a uPlot chart, one line per annotator: drift).

import uPlot from "../vendor/uplot/uPlot.esm.js";
import { api } from "../api.js";
import { accounts } from "./people.js";
import { $, cells, fmt, say } from "./ui.js";

const COLOURS = ["#2457c5", "#c52457", "#0a8a4a", "#b8863d", "#7a3db8", "#3d9fb8", "#555", "#8b4513"];
let current = null; // the campaign shown
let chart = null;

function driftTable(rows) {
  // the chart's numbers as a table: what a screen reader (or a copy into a sheet) reads
  $("gold-drift-table").querySelector("tbody").replaceChildren(
    ...rows.flatMap((a) =>
      a.drift.map((d) =>
        cells(document.createElement("tr"), [
          a.name || a.annotator_id, `${d.first}-${d.first + d.labels - 1}`, fmt(d.mean_abs_error, 1), fmt(d.mean_error, 1),
        ]),
      ),
    ),
  );
}

function drift(report) {
  const box = $("gold-drift");
  chart?.destroy();
  box.replaceChildren();
  chart = null;
  driftTable(report.annotators);
  const rows = report.annotators.filter((a) => a.drift.length);
  if (!rows.length) {
    box.textContent = "No labels of gold items yet.";
    return;
  }
  // x: the gold label count at each block's end; one series per annotator (gaps where theirs end)
  const xs = [...new Set(rows.flatMap((a) => a.drift.map((d) => d.first + d.labels - 1)))].sort((a, b) => a - b);
  const data = [xs, ...rows.map((a) => xs.map((x) => a.drift.find((d) => d.first + d.labels - 1 === x)?.mean_abs_error ?? null))];
  const series = [
    { label: "gold labels" },
    ...rows.map((a, i) => ({ label: a.name || `annotator ${a.annotator_id}`, stroke: COLOURS[i % COLOURS.length], spanGaps: true })),
  ];
  const width = Math.max(320, Math.min(box.clientWidth || 700, 1000));
  const node = document.createElement("div");
  box.append(node);
  chart = new uPlot(
    {
      width,
      height: 220,
      series,
      axes: [{ label: "gold labels given (block of 10 ends at)" }, { label: "mean |label - gold|" }],
      scales: { x: { time: false } },
      legend: { live: true },
    },
    data,
    node,
  );
  box.dataset.series = String(rows.length);
}

export const goldShown = () => (current && !$("gold").hidden ? current.id : null);

// ``keepForm``: a refresh while the view is open leaves what the researcher is typing alone.
export async function showGold(campaign, { keepForm = false } = {}) {
  current = campaign;
  const [items, report] = await Promise.all([
    api(`/campaigns/${campaign.id}/gold`),
    api(`/campaigns/${campaign.id}/gold-report`),
  ]);
  $("gold").hidden = false;
  $("gold-title").textContent = `Gold: ${campaign.name}`;
  $("gold-summary").textContent =
    `${items.length} gold items; ${fmt(100 * report.gold_rate, 0)}% of each annotator's queue is gold ` +
    "(annotators are not told which). Scores: each annotator's labels of gold items.";
  if (!keepForm) {
    const form = $("gold-form");
    form.elements.rate.value = String(Math.round(100 * report.gold_rate));
    const from = form.elements.from_annotator;
    const keep = from.value;
    from.replaceChildren(
      Object.assign(document.createElement("option"), { value: "", textContent: "(keep the gold items as they are)" }),
      ...accounts().map((p) => Object.assign(document.createElement("option"), { value: p.id, textContent: p.name })),
    );
    if (keep) from.value = keep;
  }
  $("gold-table").querySelector("tbody").replaceChildren(
    ...report.annotators.map((a) =>
      cells(document.createElement("tr"), [
        a.name || a.annotator_id, a.labels, fmt(a.mean_abs_error, 1), fmt(a.mean_error, 1), fmt(a.offset, 1), fmt(a.scale),
      ]),
    ),
  );
  drift(report);
}

// Reference-format files as one {demo: [segments]} object: a file holding a list is one demo's
// segments, named after the file (demo_3.json -> demo_3); a file holding {demo: [segments]} is
// merged. A demo given twice, or anything else, stops with the file's name.
async function readReference(files) {
  const reference = {};
  const from = {}; // demo -> the file that gave it
  const add = (demo, segments, file) => {
    if (demo in from) throw new Error(`${demo} is in both ${from[demo]} and ${file.name}: give each demo once`);
    from[demo] = file.name;
    reference[demo] = segments;
  };
  for (const file of files) {
    let parsed;
    try {
      parsed = JSON.parse(await file.text());
    } catch {
      throw new Error(`${file.name} is not JSON`);
    }
    if (Array.isArray(parsed)) add(file.name.replace(/\.json$/i, ""), parsed, file);
    else if (parsed && typeof parsed === "object" && Object.values(parsed).every(Array.isArray)) {
      for (const [demo, segments] of Object.entries(parsed)) add(demo, segments, file);
    } else {
      throw new Error(`${file.name}: expected a list of segments (demo_N.json) or {demo: [segments]}`);
    }
  }
  return reference;
}

export function wireGold() {
  $("gold-form").addEventListener("submit", async (event) => {
    event.preventDefault();
    if (!current) return;
    const f = new FormData(event.target);
    const body = { rate: Number(f.get("rate")) / 100 };
    if (f.get("from_annotator")) body.from_annotator = Number(f.get("from_annotator"));
    const files = event.target.elements.reference.files;
    try {
      if (files.length) body.reference = await readReference(files);
      const got = await api(`/campaigns/${current.id}/gold`, { method: "POST", body });
      event.target.elements.reference.value = ""; // saved: the next save does not send them again
      say(`Gold of "${current.name}": ${got.items} items, ${fmt(100 * got.gold_rate, 0)}% of each queue.`);
      await showGold(current);
    } catch (err) {
      say(err.message, true);
    }
  });
}
