// The researcher dashboard: datasets, campaigns with live coverage, a form to create a campaign.

import { api, ApiError, getToken, setToken } from "./api.js";

const $ = (id) => document.getElementById(id);

function say(message, isError = false) {
  $("status").textContent = message;
  $("status").classList.toggle("error", isError);
}

function cells(row, values) {
  for (const v of values) {
    const td = document.createElement("td");
    if (v instanceof Node) td.append(v);
    else td.textContent = String(v);
    row.append(td);
  }
  return row;
}

function coverageBar(fraction) {
  const meter = document.createElement("meter");
  meter.min = 0;
  meter.max = 1;
  meter.value = fraction;
  const span = document.createElement("span");
  span.className = "coverage";
  span.append(meter, ` ${(100 * fraction).toFixed(1)}%`);
  return span;
}

let datasets = [];

async function refresh() {
  datasets = await api("/datasets");
  const dsBody = $("datasets").querySelector("tbody");
  dsBody.replaceChildren(
    ...datasets.map((d) =>
      cells(document.createElement("tr"), [d.name, d.env_name, d.num_demos, d.summary?.steps ?? ""]),
    ),
  );
  const select = document.querySelector("#new-campaign [name=dataset_id]");
  const chosen = select.value;
  select.replaceChildren(
    ...datasets.map((d) => Object.assign(document.createElement("option"), { value: d.id, textContent: d.name })),
  );
  if (chosen) select.value = chosen;

  const campaigns = await api("/campaigns");
  const rows = await Promise.all(
    campaigns.map(async (c) => {
      let coverage = "";
      if (c.mode === "progress") {
        const agreement = await api(`/campaigns/${c.id}/agreement`);
        coverage = coverageBar(agreement.coverage.fraction);
      }
      const ds = datasets.find((d) => d.id === c.dataset_id);
      const tr = cells(document.createElement("tr"), [
        c.name, c.mode, ds ? ds.name : c.dataset_id, c.demo_ids.length, c.k, c.member_ids.length, coverage,
      ]);
      tr.dataset.campaignId = c.id;
      return tr;
    }),
  );
  $("campaigns").querySelector("tbody").replaceChildren(...rows);
}

async function createCampaign(event) {
  event.preventDefault();
  const f = new FormData(event.target);
  const members = String(f.get("members") || "")
    .split(/[\s,]+/)
    .filter(Boolean)
    .map(Number);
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
  try {
    const c = await api("/campaigns", { method: "POST", body });
    say(`Created campaign "${c.name}" with ${c.demo_ids.length} demos.`);
    event.target.reset();
    await refresh();
  } catch (err) {
    say(err instanceof ApiError ? err.message : String(err), true);
  }
}

async function start() {
  const params = new URLSearchParams(location.search);
  if (params.has("token")) {
    setToken(params.get("token"));
    history.replaceState(null, "", location.pathname);
  }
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
    try {
      const people = await api("/annotators");
      $("annotator-list").textContent =
        "Accounts: " + people.map((p) => `${p.id} ${p.name} (${p.role})`).join(", ");
    } catch {
      // only admins may list accounts; researchers type the ids they were given
    }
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

$("sign-in").addEventListener("submit", (e) => {
  e.preventDefault();
  setToken($("token").value.trim());
  start();
});
$("sign-out").addEventListener("click", () => {
  setToken(null);
  location.reload();
});
$("new-campaign").addEventListener("submit", createCampaign);
start();
