// Preference answers: review a preference campaign's answers (both segments, who, which side), watch
// the pair's clips, leave an answer out of training with a reason or take it back.

import { api, apiAll, media } from "../api.js";
import { $, cells, fillAnnotators, fillSelect, rowButton, say } from "./ui.js";
import { currentView } from "./views.js";

let campaigns = [];
let rows = [];
let chosen = null; // the answer shown beside the table

const form = () => $("answer-filters");
const field = (name) => form().querySelector(`[name=${name}]`);
const campaign = () => campaigns.find((c) => c.id === Number(field("campaign").value));

function side(s) {
  return `${s.demo}, segment ${s.segment_index === null ? `${s.start_frame}-${s.end_frame}` : s.segment_index + 1}`;
}

async function show(r, excluding) {
  chosen = r;
  $("answer-side").hidden = false;
  $("answer-side-title").textContent = `Pair ${r.pair_id}: ${r.annotator} answered ${r.choice}`;
  $("answer-exclude-form").hidden = !excluding;
  if (excluding) $("answer-exclude-form").querySelector("[name=reason]").focus();
  const clip = (s) => media(s.segment_id, "clip").catch(() => null); // a segment may have no clip
  const urls = await Promise.all([clip(r.left), clip(r.right)]);
  if (chosen !== r) return; // another row was chosen while these loaded
  for (const [id, url] of [["answer-left-clip", urls[0]], ["answer-right-clip", urls[1]]]) {
    if (url) $(id).src = url;
    else $(id).removeAttribute("src");
  }
}

function render() {
  const who = field("annotator").value;
  const excludedOnly = field("excluded").checked;
  const list = rows
    .filter((r) => !who || r.annotator_id === Number(who))
    .filter((r) => !excludedOnly || r.excluded);
  $("answer-table").querySelector("tbody").replaceChildren(
    ...list.map((r) => {
      const actions = document.createElement("span");
      actions.className = "row-actions";
      actions.append(rowButton("Clips", `Clips of answer ${r.id}`, () => show(r, false)));
      if (r.excluded) {
        actions.append(
          rowButton("Include", `Include answer ${r.id}`, async () => {
            await api(`/labels/preference/${r.id}/include`, { method: "POST" });
            say(`Answer ${r.id} is used for training again.`);
            await refreshAnswers();
          }),
        );
      } else {
        actions.append(rowButton("Exclude", `Exclude answer ${r.id}`, () => show(r, true)));
      }
      const tr = cells(document.createElement("tr"), [
        side(r.left), side(r.right), r.annotator, r.choice, r.source,
        new Date(r.created_at).toLocaleString(), r.excluded ? `excluded: ${r.excluded_reason}` : "", actions,
      ]);
      tr.dataset.answerId = r.id;
      if (r.excluded) tr.classList.add("excluded");
      return tr;
    }),
  );
  $("answer-table").dataset.rows = String(list.length);
}

export async function refreshAnswers(allCampaigns = null) {
  if (allCampaigns) campaigns = allCampaigns.filter((c) => c.mode === "preference");
  if (currentView() !== "labels") return; // read when one looks at it
  $("answers-card").hidden = campaigns.length === 0;
  fillSelect(field("campaign"), campaigns.map((c) => [c.id, c.name]));
  const c = campaign();
  rows = c ? await apiAll(`/campaigns/${c.id}/preference-table`) : [];
  fillAnnotators(field("annotator"), rows);
  render();
}

async function exclude(event) {
  event.preventDefault();
  const reason = String(new FormData(event.target).get("reason")).trim();
  await api(`/labels/preference/${chosen.id}/exclude`, { method: "POST", body: { reason } });
  say(`Answer ${chosen.id} is left out of training: ${reason}`);
  event.target.reset();
  $("answer-exclude-form").hidden = true;
  await refreshAnswers();
}

export function wireAnswers() {
  const guarded = (fn) => (...args) => Promise.resolve().then(() => fn(...args)).catch((err) => say(err.message, true));
  field("campaign").addEventListener(
    "change",
    guarded(() => {
      chosen = null;
      $("answer-side").hidden = true;
      return refreshAnswers();
    }),
  );
  for (const name of ["annotator", "excluded"]) field(name).addEventListener("input", render);
  $("answer-exclude-form").addEventListener("submit", guarded(exclude));
}
