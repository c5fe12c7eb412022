// Experiments: the grids (runs finished, cancel), a grid's report as a figure and a table that
// follow the runs as they finish, and the form to submit one.

import { api, apiAll, ApiError, getToken } from "../api.js";
import { hooks, readyDatasets, seen } from "./state.js";
import { $, cells, coverageBar, fillSelect, fmt, rowButton, say } from "./ui.js";

let shownReport = null;
let reportRequest = 0; // only the latest request draws (a slower, older one must not overwrite it)

// The form's choices always (cheap); the list and an open report when ``withList``.
export async function refreshExperiments(campaigns, withList = true) {
  const form = $("new-experiment");
  const dsOptions = readyDatasets().map((d) => [d.id, d.name]);
  const progress = campaigns.filter((c) => c.mode === "progress").map((c) => [c.id, c.name]);
  const prefs = campaigns.filter((c) => c.mode === "preference").map((c) => [c.id, c.name]);
  for (const i of [0, 1]) {
    fillSelect(form.querySelector(`[name=dataset_id_${i}]`), dsOptions, i === 1);
    fillSelect(form.querySelector(`[name=campaign_id_${i}]`), progress, true);
    fillSelect(form.querySelector(`[name=preference_campaign_id_${i}]`), prefs, true);
  }
  if (!withList) return;
  const experiments = await apiAll("/experiments");
  seen.experiments = experiments;
  const rows = experiments.map((e) => {
    const finished = e.counts.succeeded + e.counts.failed + e.counts.cancelled;
    const actions = document.createElement("span");
    actions.append(rowButton("Report", `Report of experiment ${e.id}`, () => showReport(e)));
    if (e.counts.queued + e.counts.running > 0) {
      const stop = rowButton("Cancel", `Cancel experiment ${e.id}`, async () => {
        await api(`/experiments/${e.id}/cancel`, { method: "POST" });
        await refreshExperiments(campaigns);
      });
      actions.append(" ", stop);
    }
    const failed = e.counts.failed ? `, ${e.counts.failed} failed` : "";
    const cancelled = e.counts.cancelled ? `, ${e.counts.cancelled} cancelled` : "";
    const tr = cells(document.createElement("tr"), [
      e.id,
      e.name,
      e.runs.length,
      `${finished} (${e.counts.succeeded} succeeded${failed}${cancelled})`,
      coverageBar(e.runs.length ? finished / e.runs.length : 0), // runs finished, whatever their end
      actions,
    ]);
    tr.dataset.experimentId = e.id;
    tr.dataset.finished = String(finished);
    return tr;
  });
  $("experiments").querySelector("tbody").replaceChildren(...rows);
  // a report on screen follows its runs as they finish
  const open = shownReport && experiments.find((e) => e.id === shownReport.id);
  if (open && open.counts.succeeded !== shownReport.counts.succeeded) await showReport(open);
}

// A report row's difference from phirl with its 95% CI ("" on phirl's own row).
const signed = (x, digits) => `${x >= 0 ? "+" : ""}${fmt(x, digits)}`;
function diffWithCi(r) {
  if (r.diff === null || r.diff === undefined) return "";
  if (r.ci_low === null || r.ci_high === null) return signed(r.diff, 1);
  return `${signed(r.diff, 1)} [${signed(r.ci_low, 1)}, ${signed(r.ci_high, 1)}]`;
}

export async function showReport(experiment) {
  shownReport = experiment;
  const request = ++reportRequest;
  const report = await api(`/experiments/${experiment.id}/report`);
  let figure = null;
  if (report.rows.length) {
    // the figure needs the token, so it comes as a blob
    const r = await fetch(`/api/experiments/${experiment.id}/report.png`, {
      headers: { Authorization: `Bearer ${getToken()}` },
    });
    if (r.ok) figure = await r.blob();
  }
  if (request !== reportRequest) return;
  $("report-box").hidden = false;
  $("report-title").textContent =
    `Report: ${experiment.name} (${report.rows.reduce((n, r) => n + r.runs, 0)} runs finished, ` +
    `${report.missing_runs} to go)`;
  const table = $("report");
  table.dataset.rows = String(report.rows.length);
  table.querySelector("tbody").replaceChildren(
    ...report.rows.map((r) =>
      cells(document.createElement("tr"), [
        r.dataset,
        r.variant,
        r.runs,
        `${fmt(r.return_mean, 1)} +- ${fmt(r.return_std, 1)}`,
        `${fmt(100 * r.success_mean, 0)}% +- ${fmt(100 * r.success_std, 0)}%`,
        diffWithCi(r),
        r.hedges_g === null || r.hedges_g === undefined ? "" : fmt(r.hedges_g, 2),
        r.p === null ? "" : `${fmt(r.p, 3)}${r.p < 0.05 ? " *" : ""}`,
        r.seeds_needed === null || r.seeds_needed === undefined ? "" : String(r.seeds_needed),
      ]),
    ),
  );
  const img = $("report-figure");
  img.hidden = !figure;
  if (img.src) URL.revokeObjectURL(img.src);
  img.src = figure ? URL.createObjectURL(figure) : "";
  img.dataset.rows = String(report.rows.length);
}

async function submitExperiment(event) {
  event.preventDefault();
  const f = new FormData(event.target);
  const datasetsChosen = [0, 1]
    .filter((i) => f.get(`dataset_id_${i}`))
    .map((i) => {
      const id = Number(f.get(`dataset_id_${i}`));
      const entry = { name: seen.datasets.find((d) => d.id === id)?.name.replace(/[^A-Za-z0-9_.-]/g, "_").slice(0, 60) ?? `d${id}`, dataset_id: id };
      if (f.get(`campaign_id_${i}`)) entry.campaign_id = Number(f.get(`campaign_id_${i}`));
      if (f.get(`preference_campaign_id_${i}`)) entry.preference_campaign_id = Number(f.get(`preference_campaign_id_${i}`));
      return entry;
    });
  const body = {
    name: f.get("name"),
    datasets: datasetsChosen,
    methods: f.getAll("method"),
    ablations: ["none", ...f.getAll("ablation")],
    seeds: Array.from({ length: Number(f.get("seeds")) }, (_, i) => i),
    annotated_fractions: String(f.get("shares"))
      .split(",")
      .map((x) => Number(x.trim()) / 100),
    base: { steps: Number(f.get("steps")) },
  };
  try {
    const made = await api("/experiments", { method: "POST", body });
    say(`Experiment ${made.id} queued: ${made.job_ids.length} runs.`);
    await hooks.refresh();
  } catch (err) {
    say(err instanceof ApiError ? err.message : String(err), true);
  }
}

export function wireExperiments() {
  $("new-experiment").addEventListener("submit", submitExperiment);
}
