// Labels: review a campaign's labels (filter by annotator, demo, exclusion; sort by column), watch
// a label's clip beside the table, exclude a label from training with a reason or take it back,
// and export a campaign's labels (JSON: one annotator's; CSV: all). "Gap to model" is each label
// minus a progress model fitted on the campaign's other demos' labels (issue 20): sorted on it,
// the labels most at odds with the rest come first, the ones to review. Researchers only.

import { api, apiAll, ApiError, getToken, media } from "../api.js";
import { $, cells, fillAnnotators, fillSelect, rowButton, saveAs, say } from "./ui.js";
import { currentView } from "./views.js";

let campaigns = [];
let rows = [];
let gaps = {}; // label id -> {model, gap}
let sortKey = "place";
let sortUp = true;
let chosen = null; // the label shown beside the table

const form = () => $("label-filters");
const field = (name) => form().querySelector(`[name=${name}]`);
const campaign = () => campaigns.find((c) => c.id === Number(field("campaign").value));

const KEYS = {
  place: (r) => [r.demo_id, r.segment_index ?? -1, r.start_frame],
  annotator: (r) => [r.annotator.toLowerCase(), r.id],
  value: (r) => [r.value, r.id],
  when: (r) => [r.created_at, r.id],
  // the largest gap first when ascending, labels the model has no value for last
  gap: (r) => [gaps[r.id] ? -Math.abs(gaps[r.id].gap) : 1, r.id],
};

function compare(a, b) {
  const [x, y] = [KEYS[sortKey](a), KEYS[sortKey](b)];
  for (let i = 0; i < x.length; i++) if (x[i] !== y[i]) return (x[i] < y[i] ? -1 : 1) * (sortUp ? 1 : -1);
  return 0;
}

function shownRows() {
  const who = field("annotator").value;
  const demo = field("demo").value.trim().toLowerCase();
  const excludedOnly = field("excluded").checked;
  return rows
    .filter((r) => !who || r.annotator_id === Number(who))
    .filter((r) => !demo || r.demo.toLowerCase().includes(demo))
    .filter((r) => !excludedOnly || r.excluded)
    .sort(compare);
}

function where(r) {
  return `${r.demo}, segment ${r.segment_index === null ? `${r.start_frame}-${r.end_frame}` : r.segment_index + 1}`;
}

async function show(r, excluding) {
  chosen = r;
  $("label-side").hidden = false;
  $("label-side-title").textContent = `${where(r)}: ${r.value} by ${r.annotator}`;
  $("exclude-form").hidden = !excluding;
  if (excluding) $("exclude-form").querySelector("[name=reason]").focus();
  const url = await media(r.segment_id, "clip").catch(() => null); // a segment may have no clip
  if (chosen !== r) return; // another row was chosen while it loaded
  if (url) $("label-clip").src = url;
  else $("label-clip").removeAttribute("src");
}

function render() {
  for (const th of $("label-table").querySelectorAll("thead th")) {
    const key = th.querySelector("button")?.dataset.sort;
    if (key === sortKey) th.setAttribute("aria-sort", sortUp ? "ascending" : "descending");
    else th.removeAttribute("aria-sort");
  }
  const body = $("label-table").querySelector("tbody");
  const list = shownRows();
  body.replaceChildren(
    ...list.map((r) => {
      const status = r.excluded ? `excluded: ${r.excluded_reason}` : "";
      const actions = document.createElement("span");
      actions.className = "row-actions";
      actions.append(rowButton("Clip", `Clip of label ${r.id}`, () => show(r, false)));
      if (r.excluded) {
        actions.append(
          rowButton("Include", `Include label ${r.id}`, async () => {
            await api(`/labels/progress/${r.id}/include`, { method: "POST" });
            say(`Label ${r.id} is used for training again.`);
            await refreshLabels();
          }),
        );
      } else {
        actions.append(rowButton("Exclude", `Exclude label ${r.id}`, () => show(r, true)));
      }
      const g = gaps[r.id];
      const gap = g ? `${g.gap > 0 ? "+" : ""}${g.gap.toFixed(1)} (model ${g.model.toFixed(1)})` : "";
      const tr = cells(document.createElement("tr"), [
        where(r), r.annotator, r.value, gap, r.source, new Date(r.created_at).toLocaleString(), status, actions,
      ]);
      tr.dataset.labelId = r.id;
      if (r.excluded) tr.classList.add("excluded");
      return tr;
    }),
  );
  $("label-table").dataset.rows = String(list.length);
}

export async function refreshLabels(allCampaigns = null) {
  if (allCampaigns) campaigns = allCampaigns.filter((c) => c.mode === "progress");
  if (currentView() !== "labels") return; // the table is read when one looks at it
  fillSelect(field("campaign"), campaigns.map((c) => [c.id, c.name]));
  const c = campaign();
  rows = c ? await apiAll(`/campaigns/${c.id}/label-table`) : [];
  fillAnnotators(field("annotator"), rows);
  render(); // the table first; the model's gaps (a fit on the campaign's labels) fill in after
  try {
    gaps = c ? (await api(`/campaigns/${c.id}/model-gaps`)).labels : {};
  } catch {
    gaps = {}; // no progress model for this campaign (its file gone, no features): the column stays empty
  }
  render();
  $("label-table").dataset.gaps = String(Object.keys(gaps).length);
}

async function exclude(event) {
  event.preventDefault();
  const reason = String(new FormData(event.target).get("reason")).trim();
  await api(`/labels/progress/${chosen.id}/exclude`, { method: "POST", body: { reason } });
  say(`Label ${chosen.id} is left out of training: ${reason}`);
  event.target.reset();
  $("exclude-form").hidden = true;
  await refreshLabels();
}

async function exportLabels(format) {
  const c = campaign();
  if (!c) throw new Error("no progress campaign to export");
  const query = new URLSearchParams({ format, campaign_id: String(c.id) });
  if (field("annotator").value) query.set("annotator_id", field("annotator").value);
  const r = await fetch(`/api/datasets/${c.dataset_id}/labels/export?${query}`, {
    headers: { Authorization: `Bearer ${getToken()}` },
  });
  if (!r.ok) {
    const detail = (await r.json().catch(() => ({}))).detail;
    throw new ApiError(r.status, typeof detail === "string" ? detail : `export failed (${r.status})`);
  }
  const who = field("annotator").selectedOptions[0]?.textContent;
  const name = `${c.name.replace(/[^A-Za-z0-9_.-]+/g, "_")}${field("annotator").value ? `-${who}` : ""}.${format}`;
  await saveAs(r, name);
}

export function wireLabels() {
  const guarded = (fn) => (...args) => Promise.resolve().then(() => fn(...args)).catch((err) => say(err.message, true));
  field("campaign").addEventListener(
    "change",
    guarded(() => {
      chosen = null; // the side panel showed a label of the campaign before
      $("label-side").hidden = true;
      return refreshLabels();
    }),
  );
  for (const name of ["annotator", "demo", "excluded"]) field(name).addEventListener("input", render);
  for (const button of $("label-table").querySelectorAll("thead button")) {
    button.addEventListener("click", () => {
      sortUp = sortKey === button.dataset.sort ? !sortUp : true;
      sortKey = button.dataset.sort;
      render();
    });
  }
  $("exclude-form").addEventListener("submit", guarded(exclude));
  $("export-json").addEventListener("click", guarded(() => exportLabels("json")));
  $("export-csv").addEventListener("click", guarded(() => exportLabels("csv")));
}
