// People: accounts with their work per campaign, sign-in links (shown once), revoking, and
// campaign membership by name. Creating accounts and links is an admin's; researchers see the
// people and manage their campaigns' members.

import { api, apiAll } from "../api.js";
import { hooks } from "./state.js";
import { $, cells, rowButton, say } from "./ui.js";

let people = [];
let admin = false;
let campaignsSeen = [];

export const accounts = () => people;

export function setAdmin(isAdmin) {
  admin = isAdmin;
  $("new-person").hidden = !isAdmin;
  $("people-note").textContent = isAdmin
    ? "A sign-in link is shown once; a new link does not end the old ones, Revoke does."
    : "Adding people and their sign-in links is an admin's (or `phirl accounts` on the server).";
}

function signInLink(person, token) {
  const page = person.role === "annotator" ? "/" : "/dashboard.html";
  return `${location.origin}${page}#token=${token}`;
}

function showLink(person, token) {
  $("new-link-title").textContent = `Sign-in link for ${person.name} (shown once)`;
  $("new-link-url").value = signInLink(person, token);
  $("new-link").hidden = false;
  $("new-link-url").select();
}

async function copyLink() {
  const field = $("new-link-url");
  try {
    await navigator.clipboard.writeText(field.value);
  } catch {
    field.select(); // no clipboard permission: the text is selected for Ctrl+C
    document.execCommand("copy");
  }
  say("Copied the sign-in link.");
}

function workCell(person, progress) {
  const list = document.createElement("ul");
  list.className = "work";
  for (const p of progress.filter((row) => row.annotator_id === person.id)) {
    const campaign = campaignsSeen.find((c) => c.id === p.campaign_id);
    const item = document.createElement("li");
    const meter = Object.assign(document.createElement("meter"), { min: 0, max: Math.max(1, p.total), value: p.labelled });
    item.append(`${campaign ? campaign.name : `campaign ${p.campaign_id}`}${p.member ? "" : " (not a member)"} `, meter, ` ${p.labelled} / ${p.total}`);
    list.append(item);
  }
  return list.childElementCount ? list : "";
}

function actions(person) {
  if (!admin) return "";
  const box = document.createElement("span");
  box.className = "row-actions";
  box.append(
    rowButton("New link", `New link for ${person.name}`, async () => {
      const made = await api(`/annotators/${person.id}/tokens`, { method: "POST" });
      showLink(person, made.token);
      say(`A new sign-in link for ${person.name}: copy it now, it is not shown again.`);
    }),
    rowButton("Revoke", `Revoke sign-in of ${person.name}`, async () => {
      if (!window.confirm(`Revoke every sign-in of ${person.name}? Their links stop working at once.`)) return;
      const done = await api(`/annotators/${person.id}/tokens`, { method: "DELETE" });
      $("new-link").hidden = true; // a link on screen may be one that no longer signs in
      say(`Revoked ${done.revoked} token(s) of ${person.name}; a new link signs them in again.`);
    }),
  );
  return box;
}

function renderMembers(progress) {
  const select = $("members-campaign");
  const chosen = Number(select.value) || campaignsSeen[0]?.id;
  select.replaceChildren(
    ...campaignsSeen.map((c) => Object.assign(document.createElement("option"), { value: c.id, textContent: `${c.name} (${c.mode})` })),
  );
  if (chosen) select.value = String(chosen);
  const campaign = campaignsSeen.find((c) => c.id === Number(select.value));
  const body = $("members").querySelector("tbody");
  if (!campaign) {
    body.replaceChildren();
    return;
  }
  body.replaceChildren(
    ...campaign.member_ids.map((id) => {
      const person = people.find((p) => p.id === id) ?? { id, name: `account ${id}` };
      const work = progress.find((p) => p.campaign_id === campaign.id && p.annotator_id === id);
      return cells(document.createElement("tr"), [
        person.name,
        work ? `${work.labelled} / ${work.total}` : "0",
        rowButton("Remove", `Remove ${person.name} from ${campaign.name}`, async () => {
          await api(`/campaigns/${campaign.id}/members/${id}`, { method: "DELETE" });
          say(`${person.name} no longer labels in ${campaign.name} (their labels stay).`);
          await hooks.refresh();
        }),
      ]);
    }),
  );
  const add = document.querySelector("#add-member [name=annotator_id]");
  const keep = add.value;
  add.replaceChildren(
    ...people
      .filter((p) => p.active && !campaign.member_ids.includes(p.id))
      .map((p) => Object.assign(document.createElement("option"), { value: p.id, textContent: `${p.name} (${p.role})` })),
  );
  if (keep && [...add.options].some((o) => o.value === keep)) add.value = keep;
}

// The new-campaign form's member checkboxes, by name; rebuilt only when the people change, so
// what is ticked stays ticked through the 5 s refresh.
function renderMemberChoices() {
  const box = $("new-campaign-members");
  const ids = people.map((p) => p.id).join(",");
  if (box.dataset.ids === ids) return;
  const ticked = new Set([...box.querySelectorAll("input:checked")].map((i) => i.value));
  box.dataset.ids = ids;
  box.replaceChildren(
    ...people
      .filter((p) => p.active && p.role === "annotator")
      .map((p) => {
        const label = Object.assign(document.createElement("label"), { className: "check" });
        const input = Object.assign(document.createElement("input"), { type: "checkbox", name: "members", value: p.id });
        input.checked = ticked.has(String(p.id));
        label.append(input, ` ${p.name}`);
        return label;
      }),
  );
  if (!box.childElementCount) box.textContent = "No annotators yet: add them under People.";
}

export async function refreshPeople(campaigns) {
  campaignsSeen = campaigns;
  people = await apiAll("/annotators");
  const progress = await api("/annotators/progress");
  $("people").querySelector("tbody").replaceChildren(
    ...people.map((p) => {
      const tr = cells(document.createElement("tr"), [
        p.active ? p.name : `${p.name} (deactivated)`,
        p.role,
        workCell(p, progress),
        actions(p),
      ]);
      tr.dataset.personId = p.id;
      return tr;
    }),
  );
  renderMembers(progress);
  renderMemberChoices();
}

async function addPerson(event) {
  event.preventDefault();
  const f = new FormData(event.target);
  const made = await api("/annotators", { method: "POST", body: { name: String(f.get("name")).trim(), role: f.get("role") } });
  showLink(made, made.token);
  say(`Added ${made.role} ${made.name}: copy the sign-in link now, it is not shown again.`);
  event.target.reset();
  await hooks.refresh();
}

async function addMember(event) {
  event.preventDefault();
  const campaign = Number($("members-campaign").value);
  const id = Number(new FormData(event.target).get("annotator_id"));
  const done = await api(`/campaigns/${campaign}/members`, { method: "POST", body: { annotator_ids: [id] } });
  const person = people.find((p) => p.id === id);
  say(`${person ? person.name : id} now labels in ${done.name}.`);
  await hooks.refresh();
}

export function wirePeople() {
  const guarded = (fn) => (event) => fn(event).catch((err) => say(err.message, true));
  $("new-person").addEventListener("submit", guarded(addPerson));
  $("add-member").addEventListener("submit", guarded(addMember));
  $("copy-link").addEventListener("click", () => copyLink().catch((err) => say(err.message, true)));
  // A link is shown once: leaving the view takes it off the screen.
  window.addEventListener("hashchange", () => {
    $("new-link").hidden = true;
    $("new-link-url").value = "";
  });
  $("members-campaign").addEventListener("change", () => refreshPeople(campaignsSeen).catch((err) => say(err.message, true)));
}
