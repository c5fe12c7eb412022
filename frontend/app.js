// The annotator's screen. Progress mode: watch a segment, judge its end frame 0-100, submit.
// Preference mode: two segments side by side, in sync; which makes more progress?
//
// Nothing acknowledged is ever lost and nothing is ever doubled: a label waiting for the server is
// kept in localStorage with its Idempotency-Key and re-sent with the same key after a reload or a
// dropped connection, so the server answers with the first result instead of storing a second.

import { api, ApiError, getToken, media, setToken, takeTokenFromUrl, wireSignIn } from "./api.js";

const FPS = 20;
const $ = (id) => document.getElementById(id);
const PENDING_KEY = "phirl.pending";

const state = {
  campaign: null, // CampaignOut
  item: null, // QueueItem on screen
  skipped: [], // segment ids skipped this session, per campaign
  busy: false,
  awaitingPlay: false, // a new clip was set and has not started playing yet
};

function say(message, isError = false) {
  const el = $("status");
  el.textContent = message;
  el.classList.toggle("error", isError);
}

function show(section) {
  for (const id of ["sign-in", "annotate", "prefer", "done"]) $(id).hidden = id !== section;
  $("sign-out").hidden = section === "sign-in";
}

// -- value -------------------------------------------------------------------------------------
function setValue(v) {
  const value = Math.max(0, Math.min(100, Math.round(Number(v) || 0)));
  $("progress").value = String(value);
  $("progress-number").value = String(value);
  return value;
}

const value = () => Number($("progress").value);

// -- the queue ---------------------------------------------------------------------------------
function skippedKey() {
  return `phirl.skipped.${state.campaign.id}`;
}

async function nextItem(extraExclude = []) {
  const exclude = [...state.skipped, ...extraExclude];
  const q = new URLSearchParams({ campaign_id: String(state.campaign.id) });
  for (const id of exclude) q.append("exclude", String(id));
  return api(`/queue/next?${q}`);
}

async function load() {
  if (state.campaign.mode === "preference") return loadPair();
  let item = await nextItem();
  if (item === null && state.skipped.length) {
    // Only skipped segments are left: offer them again.
    state.skipped = [];
    sessionStorage.setItem(skippedKey(), "[]");
    item = await nextItem();
  }
  state.item = item;
  if (item === null) {
    $("queue-count").textContent = "";
    show("done");
    $("undo-done").hidden = false;
    return;
  }
  show("annotate");
  const total = item.done + item.remaining;
  $("queue-count").textContent = `${item.done} / ${total}`;
  setValue(0);
  // The media load in the background: keys and buttons already act on this item.
  showItem(item).catch((err) => say(err.message, true));
}

async function showItem(item) {
  const seg = item.segment;
  const [clip, poster] = await Promise.all([media(seg.id, "clip"), media(seg.id, "poster")]);
  if (state.item !== item) return; // a newer item replaced this one meanwhile
  const video = $("clip");
  state.awaitingPlay = true;
  video.src = clip;
  video.playbackRate = currentSpeed();
  video.play().catch(() => {});
  $("play").textContent = "Pause";
  $("poster").src = poster;
  $("others").hidden = !item.others || item.others.length === 0;
  if (item.others?.length) $("others").textContent = `Others said: ${item.others.join(", ")}`;
  drawStrip(item);
  performance.mark("phirl:clip-shown");
  preloadNext(item);
  $("progress").focus();
}

async function drawStrip(item) {
  const strip = $("strip");
  strip.replaceChildren();
  const segments = await api(`/demos/${item.demo.id}/segments`);
  if (state.item !== item) return;
  for (const s of segments.filter((x) => x.index !== null)) {
    const li = document.createElement("li");
    const img = document.createElement("img");
    img.alt = `Segment ${s.index + 1} of demo ${item.demo.name}`;
    li.append(img);
    if (s.id === item.segment.id) {
      li.classList.add("current");
      li.setAttribute("aria-current", "step");
    }
    strip.append(li);
    media(s.id, "poster").then((url) => (img.src = url), () => li.classList.add("missing"));
  }
}

async function preloadNext(item) {
  try {
    const next = await nextItem([item.segment.id]);
    if (next) {
      media(next.segment.id, "clip");
      media(next.segment.id, "poster");
    }
  } catch {
    // Preloading is a nicety; the next load reports real errors.
  }
}

// -- preference mode ---------------------------------------------------------------------------
async function loadPair() {
  const pair = await api(`/queue/next-pair?campaign_id=${state.campaign.id}`);
  state.item = pair;
  if (pair === null) {
    $("queue-count").textContent = "";
    show("done");
    $("undo-done").hidden = true;
    return;
  }
  show("prefer");
  $("queue-count").textContent = `${pair.done} / ${pair.done + pair.remaining}`;
  showPair(pair).catch((err) => say(err.message, true));
}

async function showPair(pair) {
  const [left, right] = await Promise.all([media(pair.left.id, "clip"), media(pair.right.id, "clip")]);
  if (state.item !== pair) return;
  const lv = $("left-clip");
  const rv = $("right-clip");
  lv.src = left;
  rv.src = right;
  await Promise.all([lv, rv].map((v) => new Promise((ok) => v.addEventListener("canplay", ok, { once: true }))));
  if (state.item !== pair) return;
  lv.currentTime = 0;
  rv.currentTime = 0;
  await Promise.all([lv.play(), rv.play()]).catch(() => {});
  performance.mark("phirl:clip-shown");
  $("prefer").querySelector("[data-choice=left]").focus();
}

function keepInSync() {
  // The left clip leads; the right one follows it whenever they drift apart (both loop).
  const lv = $("left-clip");
  const rv = $("right-clip");
  lv.addEventListener("timeupdate", () => {
    if (rv.duration && Math.abs(rv.currentTime - Math.min(lv.currentTime, rv.duration)) > 0.15) {
      rv.currentTime = Math.min(lv.currentTime, rv.duration);
    }
  });
}

function answer(choice) {
  return guarded(async () => {
    const pair = state.item;
    if (!pair || state.campaign.mode !== "preference") return;
    performance.mark("phirl:submit");
    await send({ key: newKey(), path: "/labels/preference", body: { pair_id: pair.pair_id, choice } });
    say(`Answered ${choice} for pair ${pair.pair_id}.`);
    await load();
  });
}

// -- submit, undo, skip -------------------------------------------------------------------------
function newKey() {
  return crypto.randomUUID ? crypto.randomUUID() : `${Date.now()}-${Math.random()}`;
}

async function send(pending) {
  // The label stays in localStorage until the server has answered; a retry reuses its key.
  localStorage.setItem(PENDING_KEY, JSON.stringify(pending));
  const label = await api(pending.path ?? "/labels/progress", {
    method: "POST",
    body: pending.body,
    headers: { "Idempotency-Key": pending.key },
  });
  localStorage.removeItem(PENDING_KEY);
  return label;
}

async function resendPending() {
  const raw = localStorage.getItem(PENDING_KEY);
  if (!raw) return;
  try {
    await send(JSON.parse(raw));
    say("A label from before the reload was saved.");
  } catch (err) {
    if (err instanceof ApiError && err.status >= 400 && err.status < 500) {
      localStorage.removeItem(PENDING_KEY); // refused for good (e.g. labelled already): drop it
    } else {
      throw err;
    }
  }
}

async function guarded(fn) {
  if (state.busy) {
    say("Still saving the last answer; try again in a moment.");
    return;
  }
  state.busy = true;
  try {
    await fn();
  } catch (err) {
    say(err instanceof ApiError ? err.message : `Connection problem: ${err.message}. Try again.`, true);
  } finally {
    state.busy = false;
  }
}

function submit() {
  return guarded(async () => {
    if (!state.item) return;
    performance.mark("phirl:submit");
    const body = { segment_id: state.item.segment.id, campaign_id: state.campaign.id, value: value() };
    const label = await send({ key: newKey(), body });
    say(`Saved ${label.value} for segment ${label.segment_id}.`);
    await load();
  });
}

function undo() {
  return guarded(async () => {
    const mine = await api(`/labels/progress?campaign_id=${state.campaign.id}&limit=1`); // the newest
    if (!mine.length) {
      say("Nothing to undo.");
      return;
    }
    const undone = await api(`/labels/progress/${mine[0].id}`, { method: "DELETE" });
    say(`Undid your label ${undone.value} for segment ${undone.segment_id}.`);
    state.skipped = state.skipped.filter((id) => id !== undone.segment_id);
    await load();
  });
}

function skip() {
  return guarded(async () => {
    if (!state.item) return;
    state.skipped.push(state.item.segment.id);
    sessionStorage.setItem(skippedKey(), JSON.stringify(state.skipped));
    say(`Skipped segment ${state.item.segment.id}; it comes back at the end.`);
    await load();
  });
}

// -- playback ----------------------------------------------------------------------------------
function currentSpeed() {
  return Number(document.querySelector(".speed [aria-pressed=true]")?.dataset.speed ?? 1);
}

function setSpeed(speed) {
  for (const b of document.querySelectorAll(".speed button")) {
    b.setAttribute("aria-pressed", String(Number(b.dataset.speed) === speed));
  }
  $("clip").playbackRate = speed;
}

function stepFrame(direction) {
  const video = $("clip");
  video.pause();
  $("play").textContent = "Play";
  const t = video.currentTime + direction / FPS;
  video.currentTime = Math.max(0, Math.min(video.duration || 0, t));
}

function togglePlay() {
  const video = $("clip");
  if (video.paused) {
    video.play().catch(() => {});
    $("play").textContent = "Pause";
  } else {
    video.pause();
    $("play").textContent = "Play";
  }
}

// -- keys --------------------------------------------------------------------------------------
function onKey(event) {
  if (event.ctrlKey || event.metaKey || event.altKey) return;
  if (!$("prefer").hidden) {
    const choice = { 1: "left", 2: "right", 3: "equal", 0: "skip" }[event.key];
    if (choice) {
      event.preventDefault();
      answer(choice);
    }
    return;
  }
  if ($("annotate").hidden) return;
  const inNumber = event.target === $("progress-number");
  const typing = event.target instanceof HTMLInputElement && event.target.type !== "range";
  const step = event.shiftKey ? 10 : 1;
  if (event.key === "ArrowLeft" || event.key === "ArrowRight") {
    if (inNumber && !event.shiftKey) return; // let the caret move in the number box
    event.preventDefault();
    setValue(value() + (event.key === "ArrowRight" ? step : -step));
  } else if (event.key === "Enter") {
    event.preventDefault();
    if (inNumber) setValue($("progress-number").value);
    submit();
  } else if (typing || event.target instanceof HTMLButtonElement && event.key === " ") {
    // digits and letters belong to the focused text field / button
  } else if (/^[0-9]$/.test(event.key)) {
    event.preventDefault();
    setValue(Number(event.key) * 10);
  } else if (event.key === "u" || event.key === "U") {
    event.preventDefault();
    undo();
  } else if (event.key === "s" || event.key === "S") {
    event.preventDefault();
    skip();
  }
}

// -- start -------------------------------------------------------------------------------------
async function chooseCampaign() {
  const campaigns = await api("/campaigns");
  if (!campaigns.length) throw new ApiError(404, "You are not in any campaign yet.");
  const wanted = Number(new URLSearchParams(location.search).get("campaign"));
  const select = $("campaign-select");
  select.replaceChildren(
    ...campaigns.map((c) => Object.assign(document.createElement("option"), { value: c.id, textContent: c.name })),
  );
  select.closest("label").hidden = campaigns.length < 2;
  state.campaign = campaigns.find((c) => c.id === wanted) ?? campaigns[0];
  select.value = String(state.campaign.id);
  $("campaign-name").textContent = state.campaign.name;
  state.skipped = JSON.parse(sessionStorage.getItem(skippedKey()) ?? "[]");
}

async function start() {
  takeTokenFromUrl();
  if (!getToken()) {
    show("sign-in");
    return;
  }
  try {
    const me = await api("/me");
    $("sign-out").title = `Signed in as ${me.name}`;
    $("to-dashboard").hidden = me.role === "annotator";
    await chooseCampaign();
    await resendPending();
    await load();
  } catch (err) {
    if (err instanceof ApiError && err.status === 401) {
      setToken(null);
      show("sign-in");
      say("That token is not valid (any more). Ask your researcher for a new one.", true);
    } else {
      say(err.message, true);
    }
  }
}

function wire() {
  wireSignIn(start);
  $("campaign-select").addEventListener("change", async (e) => {
    const q = new URLSearchParams(location.search);
    q.set("campaign", e.target.value);
    history.replaceState(null, "", `${location.pathname}?${q}`);
    await guarded(async () => {
      await chooseCampaign();
      await load();
    });
  });
  $("progress").addEventListener("input", (e) => setValue(e.target.value));
  $("progress-number").addEventListener("change", (e) => setValue(e.target.value));
  $("submit").addEventListener("click", submit);
  $("undo").addEventListener("click", undo);
  $("undo-done").addEventListener("click", undo);
  $("skip").addEventListener("click", skip);
  $("play").addEventListener("click", togglePlay);
  $("frame-back").addEventListener("click", () => stepFrame(-1));
  $("frame-fwd").addEventListener("click", () => stepFrame(1));
  for (const b of document.querySelectorAll(".speed button")) {
    b.addEventListener("click", () => setSpeed(Number(b.dataset.speed)));
  }
  $("clip").addEventListener("playing", () => {
    // once per new clip (a looping or stalled video fires "playing" again)
    if (state.awaitingPlay) performance.mark("phirl:clip-playing");
    state.awaitingPlay = false;
  });
  for (const b of document.querySelectorAll("[data-choice]")) {
    b.addEventListener("click", () => answer(b.dataset.choice));
  }
  keepInSync();
  document.addEventListener("keydown", onKey);
}

wire();
start();
