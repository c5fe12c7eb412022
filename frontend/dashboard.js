// The researcher dashboard: campaigns with live coverage, agreement and the demo view here; the
// other screens in dashboard/ (people, labels, jobs, experiments), one view at a time (views.js).

import { api, apiAll, ApiError, getToken, setToken, takeTokenFromUrl, wireSignIn } from "./api.js";
import { renderDatasets, wireDatasets } from "./dashboard/datasets.js";
import { refreshExperiments, wireExperiments } from "./dashboard/experiments.js";
import { goldShown, showGold, wireGold } from "./dashboard/gold.js";
import { refreshJobs, wireJobs } from "./dashboard/jobs.js";
import { refreshAnswers, wireAnswers } from "./dashboard/answers.js";
import { refreshLabels, wireLabels } from "./dashboard/labels.js";
import { accounts, refreshPeople, setAdmin, wirePeople } from "./dashboard/people.js";
import { hooks, readyDatasets, seen } from "./dashboard/state.js";
import { $, cells, coverageBar, fmt, rowButton, say } from "./dashboard/ui.js";
import { drawTimeline } from "./dashboard/timeline.js";
import { currentView, wireViews } from "./dashboard/views.js";


// A refresh redraws rows: the control a person had focused gets the focus back (by its label).
async function refresh() {
  const focused = document.activeElement?.getAttribute("aria-label");
  try {
    await refreshNow();
  } finally {
    if (focused && (document.activeElement === document.body || !document.activeElement)) {
      document.querySelector(`[aria-label="${CSS.escape(focused)}"]`)?.focus();
    }
  }
}

async function refreshNow() {
  const datasets = await apiAll("/datasets");
  seen.datasets = datasets;
  renderDatasets();
  const select = document.querySelector("#new-campaign [name=dataset_id]");
  const chosen = select.value;
  select.replaceChildren(
    ...readyDatasets().map((d) => Object.assign(document.createElement("option"), { value: d.id, textContent: d.name })),
  );
  if (chosen) select.value = chosen;

  const campaigns = await api("/campaigns");
  // Every view's choices are filled; only the shown view's lists are read (every 5 s).
  const view = currentView();
  await refreshJobs(campaigns, view === "jobs");
  await refreshExperiments(campaigns, view === "experiments");
  if (view === "people" || view === "campaigns") await refreshPeople(campaigns); // members by name
  await refreshLabels(campaigns);
  await refreshAnswers(campaigns);
  if (view !== "campaigns") return;
  const rows = await Promise.all(
    campaigns.map(async (c) => {
      const coverage = coverageBar((await api(`/campaigns/${c.id}/coverage`)).fraction);
      const ds = datasets.find((d) => d.id === c.dataset_id);
      let more = "";
      if (c.mode === "progress") {
        const span = document.createElement("span");
        span.append(
          rowButton("Agreement", `Agreement of ${c.name}`, () => showAgreement(c)),
          " ",
          rowButton("Queue", `Queue of ${c.name}`, () => showChoices(c)),
          " ",
          rowButton("Gold", `Gold of ${c.name}`, () => showGold(c)),
        );
        more = span;
      }
      const name = c.segments_without_clip ? `${c.name} (${c.segments_without_clip} segments without clips)` : c.name;
      const demos = c.selection === "active" ? `${c.demo_ids.length} of ${c.budget} (active)` : c.demo_ids.length;
      const tr = cells(document.createElement("tr"), [
        name, c.mode, ds ? ds.name : c.dataset_id, demos, c.k, c.member_ids.length, coverage, more,
      ]);
      tr.dataset.campaignId = c.id;
      return tr;
    }),
  );
  $("campaigns").querySelector("tbody").replaceChildren(...rows);
  // an open Queue view follows the campaign (an active one grows as the workers add rounds)
  const queued = campaigns.find((c) => c.id === shownChoices);
  if (queued && !$("choices").hidden) await showChoices(queued);
  const gold = campaigns.find((c) => c.id === goldShown());
  if (gold) await showGold(gold, { keepForm: true });
}

let shownChoices = null; // the campaign whose Queue view is open

async function showChoices(campaign) {
  shownChoices = campaign.id;
  const rows = await api(`/campaigns/${campaign.id}/choices`);
  $("choices").hidden = false;
  const left = campaign.selection === "active" ? `, ${campaign.budget - rows.length} still to choose` : "";
  $("choices-title").textContent = `Queue: ${campaign.name} (${rows.length} demos${left})`;
  $("choices-table").querySelector("tbody").replaceChildren(
    ...rows.map((r, i) =>
      cells(document.createElement("tr"), [
        i + 1, r.demo, r.criterion ?? "", r.score === null ? "" : fmt(r.score, 3), r.round ?? "",
        `${r.labelled_segments} of ${r.segments}`,
      ]),
    ),
  );
}

async function showAgreement(campaign) {
  const a = await api(`/campaigns/${campaign.id}/agreement`);
  $("agreement").hidden = false;
  $("agreement-title").textContent = `Agreement: ${campaign.name}`;
  $("alpha").textContent =
    a.alpha === null
      ? "Krippendorff's alpha needs labels from at least two annotators."
      : `Krippendorff's alpha (interval): ${fmt(a.alpha, 3)}`;
  $("fits").querySelector("tbody").replaceChildren(
    ...a.annotators.map((f) =>
      cells(document.createElement("tr"), [f.name, f.labels, fmt(f.offset, 1), fmt(f.scale)]),
    ),
  );
  // The heatmap: one row per demo, one column per segment index.
  const demos = [...new Set(a.cells.map((c) => c.demo))];
  const width = Math.max(10, ...a.cells.map((c) => (c.index ?? 0) + 1));
  const maxSpread = Math.max(1, ...a.cells.map((c) => c.spread));
  const table = $("heatmap");
  const head = cells(document.createElement("tr"), ["demo", ...Array.from({ length: width }, (_, i) => i + 1)]);
  const rows = demos.map((demo) => {
    const tr = document.createElement("tr");
    const name = Object.assign(document.createElement("button"), { type: "button", textContent: demo });
    name.addEventListener("click", () => showDemo(campaign, demo).catch((err) => say(err.message, true)));
    cells(tr, [name]);
    for (let i = 0; i < width; i++) {
      const cell = a.cells.find((c) => c.demo === demo && c.index === i);
      const td = document.createElement("td");
      if (cell) {
        const shade = Math.round(255 - 200 * (cell.spread / maxSpread));
        td.style.background = `rgb(255, ${shade}, ${shade})`;
        td.textContent = String(cell.n);
        td.title = `mean ${fmt(cell.mean, 1)}, spread ${fmt(cell.spread, 1)}, ${cell.n} labels`;
      }
      tr.append(td);
    }
    return tr;
  });
  table.replaceChildren(head, ...rows);
}

async function showDemo(campaign, demoName) {
  const demos = await apiAll(`/datasets/${campaign.dataset_id}/demos`);
  const demo = demos.find((d) => d.name === demoName);
  if (!demo) throw new ApiError(404, `demo ${demoName} not found`);
  const [segments, labels] = await Promise.all([
    api(`/demos/${demo.id}/segments`),
    apiAll(`/campaigns/${campaign.id}/labels`),
  ]);
  $("demo-view").hidden = false;
  $("demo-title").textContent = `${demoName} (${demo.length} steps): progress labels under the timeline`;
  const video = $("demo-clip");
  try {
    const r = await fetch(`/api/demos/${demo.id}/clip`, { headers: { Authorization: `Bearer ${getToken()}` } });
    if (r.ok) video.src = URL.createObjectURL(await r.blob());
  } catch {
    // no rendered clip: the timeline still shows the labels
  }
  // Each finished training job on this dataset: its learned reward g over the demo's frames.
  const jobs = (await apiAll("/jobs?status=succeeded")).filter(
    (j) => j.kind === "train" && j.spec.dataset_id === campaign.dataset_id,
  );
  const curves = [];
  for (const j of jobs.slice(0, 4)) {
    try {
      const got = await api(`/jobs/${j.id}/artifacts/reward_curves.json`);
      if (got.demos[demoName]) curves.push({ job: j, values: got.demos[demoName] });
    } catch {
      // a job from before reward curves were written: nothing to draw
    }
  }
  const ends = new Map(segments.map((s) => [s.id, s.end_frame]));
  const names = new Map(accounts().map((p) => [p.id, p.name]));
  const marks = labels
    .filter((l) => ends.has(l.segment_id))
    .map((l) => ({ frame: ends.get(l.segment_id), value: l.value, annotator: names.get(l.annotator_id) ?? `annotator ${l.annotator_id}` }));
  const rewards = curves.map((c) => ({ name: `job ${c.job.id} (${c.job.spec.algo}) reward`, values: c.values }));
  drawTimeline($("timeline"), demo.length, marks, rewards, video);
}

async function createCampaign(event) {
  event.preventDefault();
  const f = new FormData(event.target);
  const members = f.getAll("members").map(Number);
  const body = {
    name: f.get("name"),
    dataset_id: Number(f.get("dataset_id")),
    mode: f.get("mode"),
    fraction: Number(f.get("percent")) / 100,
    k: Number(f.get("k")),
    seed: Number(f.get("seed")),
    blind: f.get("blind") === "on",
    members,
  };
  if (f.get("min_dwell_ms") !== "") body.min_dwell_ms = Number(f.get("min_dwell_ms"));
  if (body.mode === "progress") {
    body.slider_start = f.get("slider_start");
    body.selection = f.get("selection");
  }
  if (body.mode === "preference") body.pairs = Number(f.get("pairs"));
  if (String(f.get("instructions") || "").trim()) body.instructions = String(f.get("instructions")).trim();
  for (const name of ["example_0", "example_100"]) {
    const given = String(f.get(name) || "").trim();
    if (!given) continue;
    const at = given.lastIndexOf(":");
    body[name] = { demo: given.slice(0, at), segment: Number(given.slice(at + 1)) };
  }
  try {
    const c = await api("/campaigns", { method: "POST", body });
    const warned = c.warnings.length ? ` Warning: ${c.warnings.join(" ")}` : "";
    say(`Created campaign "${c.name}" with ${c.demo_ids.length} demos.${warned}`, warned !== "");
    event.target.reset();
    await refresh();
  } catch (err) {
    say(err instanceof ApiError ? err.message : String(err), true);
  }
}

async function start() {
  takeTokenFromUrl();
  if (!getToken()) {
    $("sign-in").hidden = false;
    return;
  }
  try {
    const me = await api("/me");
    if (me.role === "annotator") {
      say("The dashboard is for researchers; annotators label on the main page.", true);
      return;
    }
    $("sign-in").hidden = true;
    $("board").hidden = false;
    $("sign-out").hidden = false;
    setAdmin(me.role === "admin");
    await refresh();
    setInterval(() => refresh().catch((err) => say(err.message, true)), 5000);
  } catch (err) {
    if (err instanceof ApiError && err.status === 401) {
      setToken(null);
      $("sign-in").hidden = false;
    }
    say(err.message, true);
  }
}

hooks.refresh = refresh;
window.addEventListener("hashchange", () => {
  if (getToken() && !$("board").hidden) refresh().catch((err) => say(err.message, true));
});
wireSignIn(start);
wireViews();
wirePeople();
wireLabels();
wireAnswers();
$("new-campaign").addEventListener("submit", createCampaign);
// Which demos (random or active) and the slider's start are progress settings: off for preferences.
$("new-campaign").querySelector("[name=mode]").addEventListener("change", (event) => {
  const progress = event.target.value === "progress";
  for (const name of ["selection", "slider_start"]) $("new-campaign").querySelector(`[name=${name}]`).disabled = !progress;
});
wireJobs();
wireDatasets();
wireExperiments();
wireGold();
start();
