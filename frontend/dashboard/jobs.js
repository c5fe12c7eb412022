// Jobs: the list (what each job is, where it is, its result and files), the learning curve
// (dashboard/curves.js), the form to submit one, whose campaigns follow the chosen method.

import { api, apiAll, ApiError, getToken } from "../api.js";
import { showCurve, updateCurve } from "./curves.js";
import { showReport } from "./experiments.js";
import { hooks, readyDatasets, seen } from "./state.js";
import { $, cells, coverageBar, fillSelect, fmt, rowButton, saveAs, say } from "./ui.js";

// What a job is: kind and method, dataset, campaign, budget, seed, and its experiment (a link).
function jobWhat(j, campaigns) {
  const box = document.createElement("div");
  const ds = seen.datasets.find((d) => d.id === j.spec.dataset_id);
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
      const e = seen.experiments.find((x) => x.id === j.experiment_id);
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
  await saveAs(r, `job${job.id}-${name}`);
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

// The form's choices always (cheap); the list and the curve when ``withList`` (the jobs view).
export async function refreshJobs(campaigns, withList = true) {
  const form = $("new-job");
  const first = !jobCampaigns.length && campaigns.length;
  jobCampaigns = campaigns;
  fillSelect(form.querySelector("[name=dataset_id]"), readyDatasets().map((d) => [d.id, d.name]));
  fillJobCampaigns(first);
  if (!withList) return;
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
    await hooks.refresh();
  } catch (err) {
    say(err instanceof ApiError ? err.message : String(err), true);
  }
}

export function wireJobs() {
  $("new-job").addEventListener("submit", submitJob);
  for (const name of ["algo", "dataset_id"]) {
    document.querySelector(`#new-job [name=${name}]`).addEventListener("change", () => fillJobCampaigns(true));
  }
}
