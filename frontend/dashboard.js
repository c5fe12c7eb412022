// The researcher dashboard: campaigns with live coverage, people, datasets, jobs, experiments,
// one view at a time (dashboard/views.js); the people screen is dashboard/people.js.

import { api, apiAll, ApiError, getToken, setToken, takeTokenFromUrl, wireSignIn } from "./api.js";
import { showCurve, updateCurve } from "./dashboard/curves.js";
import { refreshLabels, wireLabels } from "./dashboard/labels.js";
import { refreshPeople, setAdmin, wirePeople } from "./dashboard/people.js";
import { $, cells, coverageBar, rowButton, say } from "./dashboard/ui.js";
import { wireViews } from "./dashboard/views.js";

let datasets = [];
let experimentsSeen = [];
// Datasets a campaign or a job may use: not those a background import is still writing.
const readyDatasets = () => datasets.filter((d) => d.status !== "importing");

async function refresh() {
  datasets = await apiAll("/datasets");
  const dsBody = $("datasets").querySelector("tbody");
  dsBody.replaceChildren(
    ...datasets.map((d) =>
      cells(document.createElement("tr"), [
        d.status === "importing" ? `${d.name} (importing, job ${d.import_job_id})` : d.name,
        d.env_name,
        d.num_demos,
        d.summary?.steps ?? "",
      ]),
    ),
  );
  const select = document.querySelector("#new-campaign [name=dataset_id]");
  const chosen = select.value;
  select.replaceChildren(
    ...readyDatasets().map((d) => Object.assign(document.createElement("option"), { value: d.id, textContent: d.name })),
  );
  if (chosen) select.value = chosen;

  const campaigns = await api("/campaigns");
  await refreshJobs(campaigns);
  await refreshExperiments(campaigns);
  await refreshPeople(campaigns);
  await refreshLabels(campaigns);
  const rows = await Promise.all(
    campaigns.map(async (c) => {
      const coverage = coverageBar((await api(`/campaigns/${c.id}/coverage`)).fraction);
      const ds = datasets.find((d) => d.id === c.dataset_id);
      let more = "";
      if (c.mode === "progress") {
        more = rowButton("Agreement", `Agreement of ${c.name}`, () => showAgreement(c));
      }
      const name = c.segments_without_clip ? `${c.name} (${c.segments_without_clip} segments without clips)` : c.name;
      const tr = cells(document.createElement("tr"), [
        name, c.mode, ds ? ds.name : c.dataset_id, c.demo_ids.length, c.k, c.member_ids.length, coverage, more,
      ]);
      tr.dataset.campaignId = c.id;
      return tr;
    }),
  );
  $("campaigns").querySelector("tbody").replaceChildren(...rows);
}

const fmt = (x, digits = 2) => (x === null || x === undefined ? "-" : Number(x).toFixed(digits));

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

const COLOURS = ["#2457c5", "#c52457", "#1f9d55", "#b7791f", "#6b46c1", "#2c7a7b"];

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
  const mine = labels.filter((l) => ends.has(l.segment_id));
  const annotators = [...new Set(mine.map((l) => l.annotator_id))];
  const canvas = $("timeline");
  const draw = () => {
    const ctx = canvas.getContext("2d");
    const w = canvas.width;
    const h = canvas.height;
    const x = (frame) => 30 + ((w - 40) * frame) / Math.max(1, demo.length);
    const y = (v) => h - 20 - ((h - 30) * v) / 100;
    ctx.clearRect(0, 0, w, h);
    ctx.strokeStyle = "#ccc";
    ctx.fillStyle = "#5d6370";
    ctx.font = "11px system-ui";
    for (const v of [0, 50, 100]) {
      ctx.beginPath();
      ctx.moveTo(30, y(v));
      ctx.lineTo(w - 10, y(v));
      ctx.stroke();
      ctx.fillText(String(v), 4, y(v) + 4);
    }
    for (const s of segments) {
      ctx.beginPath();
      ctx.moveTo(x(s.end_frame), h - 20);
      ctx.lineTo(x(s.end_frame), h - 14);
      ctx.stroke();
    }
    for (const l of mine) {
      ctx.fillStyle = COLOURS[annotators.indexOf(l.annotator_id) % COLOURS.length];
      ctx.beginPath();
      ctx.arc(x(ends.get(l.segment_id)), y(l.value), 4, 0, 2 * Math.PI);
      ctx.fill();
    }
    curves.forEach((c, k) => {
      // min-max scaled to the label axis: the shape over the demo is what compares with progress
      const lo = Math.min(...c.values);
      const span = Math.max(...c.values) - lo || 1;
      ctx.strokeStyle = COLOURS[(k + 3) % COLOURS.length];
      ctx.setLineDash([4, 3]);
      ctx.beginPath();
      c.values.forEach((v, f) => {
        const px = x(f);
        const py = y((100 * (v - lo)) / span);
        if (f) ctx.lineTo(px, py);
        else ctx.moveTo(px, py);
      });
      ctx.stroke();
      ctx.setLineDash([]);
      ctx.fillStyle = ctx.strokeStyle;
      ctx.fillText(`job ${c.job.id} (${c.job.spec.algo}) reward`, w - 170, 14 + 12 * k);
    });
    if (video.duration) {
      const frame = (video.currentTime / video.duration) * demo.length;
      ctx.strokeStyle = "#1d1f23";
      ctx.beginPath();
      ctx.moveTo(x(frame), 6);
      ctx.lineTo(x(frame), h - 14);
      ctx.stroke();
    }
  };
  canvas.dataset.labels = String(mine.length);
  canvas.dataset.curves = String(curves.length);
  draw();
  video.ontimeupdate = draw;
}

function fillSelect(select, options, keepFirst = false) {
  const chosen = select.value;
  const first = keepFirst ? [select.options[0]] : [];
  select.replaceChildren(
    ...first,
    ...options.map(([value, text]) => Object.assign(document.createElement("option"), { value, textContent: text })),
  );
  if ([...select.options].some((o) => o.value === chosen)) select.value = chosen;
}

// What a job is: kind and method, dataset, campaign, budget, seed, and its experiment (a link).
function jobWhat(j, campaigns) {
  const box = document.createElement("div");
  const ds = datasets.find((d) => d.id === j.spec.dataset_id);
  const head = document.createElement("strong");
  head.textContent = j.kind === "evaluate" ? `evaluate job ${j.spec.train_job_id}` : [j.kind, j.spec.algo].filter(Boolean).join(" ");
  box.append(head);
  const facts = [];
  if (j.kind !== "evaluate") facts.push(ds ? ds.name : `dataset ${j.spec.dataset_id}`);
  for (const key of ["campaign_id", "preference_campaign_id"]) {
    const c = campaigns.find((x) => x.id === j.spec[key]);
    if (j.spec[key]) facts.push(`labels: ${c ? c.name : `campaign ${j.spec[key]}`}`);
  }
  if (j.spec.steps) facts.push(`${Number(j.spec.steps).toLocaleString()} steps`);
  if (j.spec.seed !== undefined) facts.push(`seed ${j.spec.seed}`);
  if (j.spec.learner === "sac") facts.push("SAC");
  const line = Object.assign(document.createElement("div"), { className: "keys", textContent: facts.join(" · ") });
  if (j.experiment_id) {
    const link = Object.assign(document.createElement("a"), { href: "#experiments", textContent: `experiment ${j.experiment_id}` });
    link.addEventListener("click", () => {
      const e = experimentsSeen.find((x) => x.id === j.experiment_id);
      if (e) showReport(e).catch((err) => say(err.message, true));
    });
    line.append(facts.length ? " · " : "", link, j.experiment_run ? ` (${j.experiment_run})` : "");
  }
  box.append(line);
  return box;
}

function jobStatus(j) {
  const box = document.createElement("div");
  box.append(j.status, document.createElement("br"), coverageBar(j.progress));
  if (j.status === "running" && j.eta_s !== null) box.append(` ${Math.round(j.eta_s)} s left`);
  return box;
}

function jobResult(j) {
  if (j.error) return j.error;
  if (j.result && j.result.eval_return !== undefined) {
    return `return ${fmt(j.result.eval_return, 1)}, success ${fmt(100 * j.result.eval_success, 0)}%`;
  }
  return j.result ? JSON.stringify(j.result).slice(0, 60) : "";
}

// A job's file, fetched with the token (a plain link would be a 401) and saved under its name.
async function download(job, name) {
  const r = await fetch(`/api/jobs/${job.id}/artifacts/${name}`, { headers: { Authorization: `Bearer ${getToken()}` } });
  if (!r.ok) throw new ApiError(r.status, `job ${job.id}: ${name} is not there (${r.status})`);
  const url = URL.createObjectURL(await r.blob());
  const a = Object.assign(document.createElement("a"), { href: url, download: `job${job.id}-${name}` });
  document.body.append(a);
  a.click();
  a.remove();
  setTimeout(() => URL.revokeObjectURL(url), 10_000);
  say(`Saved job${job.id}-${name}.`);
}

function jobActions(j, campaigns) {
  const actions = document.createElement("span");
  actions.className = "row-actions";
  if (j.kind === "train") {
    actions.append(rowButton("Curve", `Learning curve of job ${j.id}`, () => showCurve(j)));
  }
  if (j.kind === "train" && j.status === "succeeded") {
    const score = rowButton("Evaluate", `Evaluate job ${j.id}`, async () => {
      const made = await api("/jobs", { method: "POST", body: { kind: "evaluate", train_job_id: j.id, episodes: 100 } });
      say(`evaluation job ${made.id} queued.`);
      await refreshJobs(campaigns);
    });
    score.title = "Queue an evaluation of its final policy on the run's own final seeds";
    actions.append(score);
    for (const [name, text] of [["reward_net.pt", "Reward net"], ["policy.zip", "Policy"], ["summary.json", "Summary"]]) {
      actions.append(rowButton(text, `${text} of job ${j.id}`, () => download(j, name)));
    }
  }
  if (j.status === "queued" || j.status === "running") {
    actions.append(
      rowButton("Cancel", `Cancel job ${j.id}`, async () => {
        await api(`/jobs/${j.id}/cancel`, { method: "POST" });
        await refreshJobs(campaigns);
      }),
    );
  }
  return actions;
}

// The job form offers the chosen dataset's campaigns, and its defaults follow the method: phirl
// takes a progress campaign, pref and airlpref a preference campaign, the others neither.
const TAKES = { phirl: "progress", pref: "preference", airlpref: "preference" };
let jobCampaigns = [];

function fillJobCampaigns(followMethod) {
  const form = $("new-job");
  const dataset = Number(form.querySelector("[name=dataset_id]").value);
  const algo = form.querySelector("[name=algo]").value;
  for (const [name, mode] of [["campaign_id", "progress"], ["preference_campaign_id", "preference"]]) {
    const select = form.querySelector(`[name=${name}]`);
    const mine = jobCampaigns.filter((c) => c.mode === mode && c.dataset_id === dataset);
    fillSelect(select, mine.map((c) => [c.id, c.name]), true);
    if (followMethod) select.value = TAKES[algo] === mode && mine.length ? String(mine[0].id) : "";
  }
}

async function refreshJobs(campaigns) {
  const form = $("new-job");
  const first = !jobCampaigns.length && campaigns.length;
  jobCampaigns = campaigns;
  fillSelect(form.querySelector("[name=dataset_id]"), readyDatasets().map((d) => [d.id, d.name]));
  fillJobCampaigns(first);
  const jobs = await apiAll("/jobs");
  const rows = jobs.map((j) => {
    const tr = cells(document.createElement("tr"), [
      j.id,
      jobWhat(j, campaigns),
      jobStatus(j),
      j.started_at ? new Date(j.started_at).toLocaleString() : "",
      jobResult(j),
      jobActions(j, campaigns),
    ]);
    tr.dataset.jobId = j.id;
    tr.dataset.status = j.status;
    return tr;
  });
  $("jobs").querySelector("tbody").replaceChildren(...rows);
  await updateCurve(jobs);
}

async function submitJob(event) {
  event.preventDefault();
  const f = new FormData(event.target);
  const body = {
    kind: "train",
    algo: f.get("algo"),
    dataset_id: Number(f.get("dataset_id")),
    steps: Number(f.get("steps")),
    seed: Number(f.get("seed")),
    annotated_fraction: Number(f.get("percent")) / 100,
  };
  if (f.get("campaign_id")) body.campaign_id = Number(f.get("campaign_id"));
  if (f.get("preference_campaign_id")) body.preference_campaign_id = Number(f.get("preference_campaign_id"));
  const every = Number(f.get("online_every"));
  if (every > 0) {
    body.online = {
      every,
      trajectories: Number(f.get("online_trajectories")),
      limit: Number(f.get("online_limit")),
      annotator: f.get("online_annotator"),
    };
  }
  try {
    const job = await api("/jobs", { method: "POST", body });
    say(`Job ${job.id} queued.`);
    await refresh();
  } catch (err) {
    say(err instanceof ApiError ? err.message : String(err), true);
  }
}

// -- experiments ---------------------------------------------------------------------------------
let shownReport = null;
let reportRequest = 0; // only the latest request draws (a slower, older one must not overwrite it)

async function refreshExperiments(campaigns) {
  const form = $("new-experiment");
  const dsOptions = readyDatasets().map((d) => [d.id, d.name]);
  const progress = campaigns.filter((c) => c.mode === "progress").map((c) => [c.id, c.name]);
  const prefs = campaigns.filter((c) => c.mode === "preference").map((c) => [c.id, c.name]);
  for (const i of [0, 1]) {
    fillSelect(form.querySelector(`[name=dataset_id_${i}]`), dsOptions, i === 1);
    fillSelect(form.querySelector(`[name=campaign_id_${i}]`), progress, true);
    fillSelect(form.querySelector(`[name=preference_campaign_id_${i}]`), prefs, true);
  }
  const experiments = await apiAll("/experiments");
  experimentsSeen = experiments;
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

async function showReport(experiment) {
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
      const entry = { name: datasets.find((d) => d.id === id)?.name.replace(/[^A-Za-z0-9_.-]/g, "_").slice(0, 60) ?? `d${id}`, dataset_id: id };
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
    await refresh();
  } catch (err) {
    say(err instanceof ApiError ? err.message : String(err), true);
  }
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
  if (body.mode === "progress") body.slider_start = f.get("slider_start");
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

wireSignIn(start);
wireViews();
wirePeople();
wireLabels();
$("new-campaign").addEventListener("submit", createCampaign);
$("new-job").addEventListener("submit", submitJob);
for (const name of ["algo", "dataset_id"]) {
  document.querySelector(`#new-job [name=${name}]`).addEventListener("change", () => fillJobCampaigns(true));
}
$("new-experiment").addEventListener("submit", submitExperiment);
start();
