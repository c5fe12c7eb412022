// The annotator's screen. Progress mode: watch a segment, judge its end frame 0-100, submit.
// Preference mode: two segments side by side, in sync; which makes more progress?
//
// Nothing acknowledged is ever lost and nothing is ever doubled: a label waiting for the server is
// kept in localStorage with its Idempotency-Key and re-sent with the same key after a reload or a
// dropped connection (and when the person tries again), so the server answers with the first
// result instead of storing a second or refusing a "second" label for the segment.
//
// Nothing is stored that the person did not mean: a label is taken only for a clip that is on
// screen and has been seen to its last frame (or played for the campaign's minimum dwell), only
// with a value the person set on that clip, and never from a held (auto-repeated) key; Enter on a
// focused button presses that button.

import { api, ApiError, demoMedia, getToken, media, setToken, takeTokenFromUrl, wireSignIn } from "./api.js";

const FPS = 20;
const $ = (id) => document.getElementById(id);
const PENDING_KEY = "phirl.pending";
const PLAYBACK_KEY = "phirl.playback";
//: How long the segment's end frame holds before a lead-in playback starts over (ms).
const END_HOLD_MS = 400;

const state = {
  campaign: null, // CampaignOut
  item: null, // QueueItem on screen
  skipped: [], // segment ids skipped this session, per campaign
  busy: false,
  awaitingPlay: false, // a new clip was set and has not started playing yet
  seen: false, // the clip on screen has been seen to its end (or for the campaign's dwell)
  touched: false, // the person set a value on the item on screen
  confirming: false, // Enter was pressed once on the starting value: a second press keeps it
  noClip: null, // why the item on screen cannot be judged (its clip is missing or broken)
  shown: null, // the item whose clip(s) the players hold (the clip of the item before, until set)
  dwellTimer: null,
  // What the player plays: the segment's own clip, or the whole demo's from 1 s before the segment
  // ("lead") or from its start, stopping at (and holding) the segment's end frame.
  playback: localStorage.getItem(PLAYBACK_KEY) ?? "segment",
  window: null, // {t0, tEnd, endFrame} in the whole demo's clip, when the playback is not "segment"
  holding: null, // the timer of the end-frame hold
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
  $("progress").classList.remove("empty");
  $("progress-number").value = String(value);
  return value;
}

// "empty" campaigns: no value until the person gives one (the slider shows no thumb).
function setEmpty() {
  setValue(0);
  $("progress").classList.add("empty");
  $("progress-number").value = "";
}

// Where the slider starts on a new segment, as the campaign says (progress only grows along a
// demo, so by default it starts from the annotator's value for the previous segment).
function startValue(item) {
  const mode = state.campaign.slider_start ?? "previous";
  if (mode === "empty") setEmpty();
  else setValue(mode === "previous" && item.previous_value != null ? item.previous_value : 0);
  const seg = item.segment;
  $("where").textContent =
    seg.index == null ? `Demo ${item.demo.name}` : `Segment ${seg.index + 1} of ${item.segments_in_demo} · demo ${item.demo.name}`;
  $("previous").textContent =
    seg.index === 0
      ? "(the demo's first segment)"
      : item.previous_value != null
        ? `(you gave the previous segment ${item.previous_value})`
        : "(you have not labelled the previous segment)";
}

const value = () => Number($("progress").value);

// A value the person gave (keys, slider, number box): only these make an item submittable.
function setByPerson(v) {
  if (state.shown === null || state.shown !== state.item) {
    // Keys that arrive before the next clip is on screen were meant for the clip before it.
    say("The next clip is still loading.");
    return setValue(value());
  }
  state.touched = true;
  return setValue(v);
}

// -- readiness: what must hold before an answer is taken -------------------------------------
function setSeen(seen) {
  state.seen = seen;
  clearTimeout(state.dwellTimer);
  state.dwellTimer = null;
  const ready = String(seen);
  for (const id of ["annotate", "prefer"]) $(id).dataset.ready = ready;
  for (const b of [$("submit"), ...document.querySelectorAll("[data-choice]:not([data-choice=skip])")]) {
    b.setAttribute("aria-disabled", String(!seen));
  }
}

function notReady() {
  if (state.noClip) return state.noClip;
  return state.campaign.mode === "preference"
    ? "Watch both clips to their end first."
    : "Watch the segment to its last frame first.";
}

// The clip on screen counts as seen once its last frame has shown (played, looped or stepped to),
// or once it has played for the campaign's minimum dwell.
function watchForEnd(video, windowed = false) {
  // Between a new source's "loadstart" and its "playing", events and frame callbacks still come
  // from the clip before (its last frames among them): they say nothing about the new one.
  let loaded = false;
  const isCurrent = () => loaded && state.shown !== null && state.shown === state.item;
  const check = (mediaTime) => {
    if (!isCurrent() || !video.duration) return;
    if (windowed && state.window) {
      keepInWindow(video, mediaTime);
      if (!state.seen && mediaTime >= state.window.tEnd - 0.25 / FPS) setSeen(true);
      return;
    }
    if (!state.seen && mediaTime >= video.duration - 1.5 / FPS) setSeen(true);
  };
  let last = 0;
  video.addEventListener("loadstart", () => {
    loaded = false;
    last = 0;
  });
  video.addEventListener("playing", () => (loaded = true));
  video.addEventListener("timeupdate", () => {
    // Without frame callbacks: playing on from near the end back to the start is a loop round.
    const looped = !video.paused && !video.seeking && video.currentTime + 0.05 < last;
    if (looped && last >= video.duration - 0.3 && !(windowed && state.window)) check(video.duration);
    last = video.currentTime;
    check(video.currentTime);
  });
  video.addEventListener("seeked", () => check(video.currentTime));
  if ("requestVideoFrameCallback" in video) {
    const frame = (_now, meta) => {
      check(meta.mediaTime);
      video.requestVideoFrameCallback(frame);
    };
    video.requestVideoFrameCallback(frame);
  }
  video.addEventListener("playing", () => {
    const dwell = state.campaign?.min_dwell_ms;
    if (state.seen || !isCurrent() || dwell == null || state.dwellTimer) return;
    state.dwellTimer = setTimeout(() => {
      state.dwellTimer = null;
      if (isCurrent() && !video.paused) setSeen(true);
    }, dwell);
  });
}

// Lead-in playback: the whole demo's clip from t0, held at the segment's end frame for a moment,
// then from t0 again; never a frame past the segment's end.
function keepInWindow(video, mediaTime) {
  const w = state.window;
  if (mediaTime > w.tEnd + 0.5 / FPS || mediaTime < w.t0 - 0.5 / FPS) {
    video.currentTime = Math.min(Math.max(mediaTime, w.t0), w.tEnd); // stepped or ran out of it
    return;
  }
  if (mediaTime >= w.tEnd - 0.25 / FPS && !video.paused && state.holding === null) {
    video.pause();
    state.holding = setTimeout(() => {
      state.holding = null;
      if (state.window !== w || $("play").textContent !== "Pause") return; // paused by the person
      video.currentTime = w.t0;
      video.play().catch(() => {});
    }, END_HOLD_MS);
  }
}

function setPlayback(mode) {
  state.playback = mode;
  localStorage.setItem(PLAYBACK_KEY, mode);
  for (const b of document.querySelectorAll(".playback button")) {
    b.setAttribute("aria-pressed", String(b.dataset.playback === mode));
  }
  if (state.item?.segment && state.shown === state.item) {
    showItem(state.item).catch((err) => say(err.message, true));
  }
}

function clipProblem(item, message) {
  if (state.item !== item) return;
  state.noClip = message;
  setSeen(false);
  say(message, true);
}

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
  startValue(item);
  state.touched = false;
  state.confirming = false;
  state.noClip = null;
  state.shown = null;
  setSeen(false);
  // The media load in the background: keys and buttons already act on this item.
  showItem(item).catch((err) => say(err.message, true));
}

async function showItem(item) {
  const seg = item.segment;
  const windowed = state.playback !== "segment";
  let clip, poster;
  try {
    [clip, poster] = await Promise.all([
      windowed ? demoMedia(item.demo.id) : media(seg.id, "clip"),
      media(seg.id, "poster"),
    ]);
  } catch {
    clipProblem(
      item,
      `Segment ${seg.id} has no clip to watch, so it cannot be labelled here. Skip it (S) and tell your researcher.`,
    );
    return;
  }
  if (state.item !== item) return; // a newer item replaced this one meanwhile
  const video = $("clip");
  state.awaitingPlay = true;
  clearTimeout(state.holding);
  state.holding = null;
  state.window = windowed
    ? {
        t0: state.playback === "start" ? 0 : Math.max(0, seg.start_frame / FPS - 1.0),
        tEnd: seg.end_frame / FPS,
        endFrame: seg.end_frame,
      }
    : null;
  video.loop = !windowed;
  state.shown = item;
  video.src = clip;
  if (windowed) {
    const w = state.window;
    video.addEventListener("loadedmetadata", () => state.window === w && (video.currentTime = w.t0), { once: true });
  }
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

// The demo strip: kept as it is while the next segment is from the same demo (only the mark moves),
// and replaced in one go otherwise, so nothing below it moves while a new clip comes in.
async function drawStrip(item) {
  const strip = $("strip");
  const mark = () => {
    for (const li of strip.children) {
      const current = Number(li.dataset.segment) === item.segment.id;
      li.classList.toggle("current", current);
      if (current) li.setAttribute("aria-current", "step");
      else li.removeAttribute("aria-current");
    }
  };
  if (strip.dataset.demo === String(item.demo.id)) {
    mark();
    return;
  }
  const segments = await api(`/demos/${item.demo.id}/segments`);
  if (state.item !== item) return;
  const items = segments
    .filter((x) => x.index !== null)
    .map((s) => {
      const li = document.createElement("li");
      li.dataset.segment = String(s.id);
      const img = document.createElement("img");
      img.alt = `Segment ${s.index + 1} of demo ${item.demo.name}`;
      li.append(img);
      media(s.id, "poster").then((url) => (img.src = url), () => li.classList.add("missing"));
      return li;
    });
  strip.replaceChildren(...items);
  strip.dataset.demo = String(item.demo.id);
  mark();
}

// "frame 3 of 10 · 0.15 s" under the player, for the frame on screen.
function showReadout(mediaTime) {
  const video = $("clip");
  if (!video.duration || !state.item?.segment) return;
  if (state.window) {
    const f = Math.floor(mediaTime * FPS + 1e-6);
    $("readout").textContent = `demo frame ${f} · the segment ends at frame ${state.window.endFrame}`;
    return;
  }
  const frames = Math.max(1, Math.round(video.duration * FPS));
  const frame = Math.min(frames, Math.floor(mediaTime * FPS + 1e-6) + 1);
  $("readout").textContent = `frame ${frame} of ${frames} · ${mediaTime.toFixed(2)} s`;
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
    $("undo-done").hidden = false;
    return;
  }
  show("prefer");
  state.noClip = null;
  state.shown = null;
  setSeen(false);
  $("queue-count").textContent = `${pair.done} / ${pair.done + pair.remaining}`;
  showPair(pair).catch((err) => say(err.message, true));
}

async function showPair(pair) {
  let left, right;
  try {
    [left, right] = await Promise.all([media(pair.left.id, "clip"), media(pair.right.id, "clip")]);
  } catch {
    clipProblem(pair, `Pair ${pair.pair_id} is missing a clip, so it cannot be judged here. Skip it (0).`);
    return;
  }
  if (state.item !== pair) return;
  const lv = $("left-clip");
  const rv = $("right-clip");
  state.shown = pair;
  lv.src = left;
  rv.src = right;
  for (const [side, seg, demo, of] of [
    ["left", pair.left, pair.left_demo, pair.left_of],
    ["right", pair.right, pair.right_demo, pair.right_of],
  ]) {
    $(`${side}-where`).textContent =
      seg.index == null ? `demo ${demo?.name ?? seg.demo_id}` : `segment ${seg.index + 1} of ${of} · demo ${demo?.name ?? seg.demo_id}`;
    const end = $(`${side}-end`);
    end.removeAttribute("src");
    media(seg.id, "poster").then((url) => state.shown === pair && (end.src = url), () => {});
  }
  for (const v of [lv, rv]) v.playbackRate = pairSpeed();
  $("pair-play").textContent = "Pause";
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
    if (choice !== "skip" && !state.seen) {
      say(notReady(), true);
      return;
    }
    performance.mark("phirl:submit");
    const pending = readPending();
    if (pending?.path === "/labels/preference" && pending.body.pair_id === pair.pair_id) {
      // The last try's answer was lost: ask again with its key (the server may have stored it).
      await send({ ...pending, body: { pair_id: pair.pair_id, choice } });
    } else {
      await resendPending();
      await send({ key: newKey(), path: "/labels/preference", body: { pair_id: pair.pair_id, choice } });
    }
    say(`Answered ${choice} for pair ${pair.pair_id}.`);
    await load();
  });
}

function pairSpeed() {
  return Number(document.querySelector(".pair-speed [aria-pressed=true]")?.dataset.speed ?? 1);
}

function setPairSpeed(speed) {
  for (const b of document.querySelectorAll(".pair-speed button")) {
    b.setAttribute("aria-pressed", String(Number(b.dataset.speed) === speed));
  }
  for (const id of ["left-clip", "right-clip"]) $(id).playbackRate = speed;
}

function togglePair() {
  const lv = $("left-clip");
  const rv = $("right-clip");
  if (lv.paused) {
    rv.currentTime = Math.min(lv.currentTime, rv.duration || 0);
    Promise.all([lv.play(), rv.play()]).catch(() => {});
    $("pair-play").textContent = "Pause";
  } else {
    lv.pause();
    rv.pause();
    $("pair-play").textContent = "Play";
  }
}

function undoAnswer() {
  return guarded(async () => {
    const mine = await api(`/labels/preference?campaign_id=${state.campaign.id}&limit=1`); // the newest
    if (!mine.length) {
      say("Nothing to undo.");
      return;
    }
    const undone = await api(`/labels/preference/${mine[0].id}`, { method: "DELETE" });
    say(`Undid your answer "${undone.choice}" for pair ${undone.pair_id}.`);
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

function readPending() {
  try {
    return JSON.parse(localStorage.getItem(PENDING_KEY) ?? "null");
  } catch {
    return null;
  }
}

async function resendPending() {
  const pending = readPending();
  if (!pending) return;
  try {
    await send(pending);
    say("A label whose answer was lost earlier is saved.");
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
    const item = state.item;
    if (!item) return;
    if (!state.seen) {
      say(notReady(), true);
      return;
    }
    if (!state.touched) {
      if ((state.campaign.slider_start ?? "previous") === "empty") {
        say("Set a value for this segment first: a digit, the arrows, the slider or the number box.", true);
        return;
      }
      if (!state.confirming) {
        // The value is where the slider started, not one the person gave: a second press keeps it.
        state.confirming = true;
        say(`Press Enter (or Submit) again to keep ${value()} for this segment, or set another value.`, true);
        return;
      }
    }
    performance.mark("phirl:submit");
    const v = value();
    const pending = readPending();
    let label;
    if (pending && !pending.path && pending.body.segment_id === item.segment.id) {
      // The last try's answer was lost: ask again with its key, so a label the server did store
      // comes back instead of "labelled already"; a value changed since then is an edit of it.
      label = await send(pending);
      if (label.value !== v) {
        label = await api(`/labels/progress/${label.id}`, { method: "PATCH", body: { value: v } });
      }
    } else {
      await resendPending();
      const body = { segment_id: item.segment.id, campaign_id: state.campaign.id, value: v };
      label = await send({ key: newKey(), body });
    }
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
    await resendPending(); // a lost answer for this segment is settled before it is passed over
    state.skipped.push(state.item.segment.id);
    sessionStorage.setItem(skippedKey(), JSON.stringify(state.skipped));
    say(`Skipped segment ${state.item.segment.id}; it comes back at the end.`);
    await load();
  });
}

// -- playback ----------------------------------------------------------------------------------
function currentSpeed() {
  return Number(document.querySelector(".player .speed [aria-pressed=true]")?.dataset.speed ?? 1);
}

function setSpeed(speed) {
  for (const b of document.querySelectorAll(".player .speed button")) {
    b.setAttribute("aria-pressed", String(Number(b.dataset.speed) === speed));
  }
  $("clip").playbackRate = speed;
}

function stepFrame(direction) {
  const video = $("clip");
  video.pause();
  $("play").textContent = "Play";
  const t = video.currentTime + direction / FPS;
  const [low, high] = state.window ? [state.window.t0, state.window.tEnd] : [0, video.duration || 0];
  video.currentTime = Math.max(low, Math.min(high, t));
}

function togglePlay() {
  const video = $("clip");
  if (state.holding !== null) {
    clearTimeout(state.holding); // paused at the end frame on purpose: stay there
    state.holding = null;
    $("play").textContent = "Play";
    return;
  }
  if (video.paused) {
    if (state.window && video.currentTime >= state.window.tEnd - 0.25 / FPS) video.currentTime = state.window.t0;
    video.play().catch(() => {});
    $("play").textContent = "Pause";
  } else {
    video.pause();
    $("play").textContent = "Play";
  }
}

// -- instructions ------------------------------------------------------------------------------
const GENERIC_INSTRUCTIONS =
  "Watch each segment to its end and judge how far the task has come at its last frame: " +
  "0 = nothing done yet, 100 = the task complete. Progress only grows along a demo, so the " +
  "slider starts from your value for the segment before.";

function instructionsKey() {
  return `phirl.instructions-seen.${state.campaign.id}`;
}

async function openInstructions() {
  const c = state.campaign;
  $("instructions-text").textContent = c.instructions || GENERIC_INSTRUCTIONS; // text, never HTML
  for (const [id, segment] of [["example-0", c.example_0_segment_id], ["example-100", c.example_100_segment_id]]) {
    const figure = $(id);
    figure.hidden = segment == null;
    if (segment != null) {
      media(segment, "poster").then(
        (url) => (figure.querySelector("img").src = url),
        () => (figure.hidden = true),
      );
    }
  }
  if (!$("instructions").open) $("instructions").showModal();
  localStorage.setItem(instructionsKey(), "1");
}

// On a campaign's first opening, its own instructions (if the researcher wrote any).
function instructionsOnFirstOpening() {
  const c = state.campaign;
  $("help").hidden = false;
  const has = c.instructions || c.example_0_segment_id != null || c.example_100_segment_id != null;
  if (has && !localStorage.getItem(instructionsKey())) openInstructions();
}

// -- keys --------------------------------------------------------------------------------------
function onKey(event) {
  if (event.ctrlKey || event.metaKey || event.altKey) return;
  if ($("instructions").open) return; // the dialog's own keys (Escape, Enter on "Got it")
  if (event.key === "?" && !(event.target instanceof HTMLInputElement && event.target.type === "number")) {
    event.preventDefault();
    if (state.campaign && !event.repeat) openInstructions();
    return;
  }
  const control = event.target instanceof Element && event.target.closest("button, select, a, summary");
  if (control && (event.key === "Enter" || event.key === " ")) return; // the control's own key wins
  const arrow = event.key === "ArrowLeft" || event.key === "ArrowRight";
  if (event.repeat && !arrow) {
    // A held key repeats: only the arrows may (to sweep the value); never Enter, digits or U / S.
    if (event.key === "Enter" || /^[0-9uUsS]$/.test(event.key)) event.preventDefault();
    return;
  }
  if (!$("prefer").hidden) {
    const choice = { 1: "left", 2: "right", 3: "equal", 0: "skip" }[event.key];
    if (choice) {
      event.preventDefault();
      answer(choice);
    } else if (event.key === "u" || event.key === "U") {
      event.preventDefault();
      undoAnswer();
    } else if (event.key === " ") {
      event.preventDefault();
      togglePair();
    }
    return;
  }
  if ($("annotate").hidden) return;
  const inNumber = event.target === $("progress-number");
  const typing = event.target instanceof HTMLInputElement && event.target.type !== "range";
  const step = event.shiftKey ? 10 : 1;
  if (arrow) {
    if (inNumber && !event.shiftKey) return; // let the caret move in the number box
    event.preventDefault();
    setByPerson(value() + (event.key === "ArrowRight" ? step : -step));
  } else if (event.key === "Enter") {
    event.preventDefault();
    if (inNumber) setByPerson($("progress-number").value);
    submit();
  } else if (typing) {
    // digits and letters belong to the focused text field
  } else if (/^[0-9]$/.test(event.key)) {
    event.preventDefault();
    setByPerson(Number(event.key) * 10);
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
    instructionsOnFirstOpening();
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
      instructionsOnFirstOpening();
    });
  });
  $("progress").addEventListener("input", (e) => setByPerson(e.target.value));
  $("progress-number").addEventListener("input", () => {
    if (state.shown !== null && state.shown === state.item) state.touched = true;
  });
  $("progress-number").addEventListener("change", (e) => setByPerson(e.target.value));
  $("submit").addEventListener("click", submit);
  $("help").addEventListener("click", () => openInstructions());
  $("instructions").addEventListener("close", () => {
    if (!$("annotate").hidden) $("progress").focus();
  });
  $("undo").addEventListener("click", undo);
  $("undo-done").addEventListener("click", () => (state.campaign?.mode === "preference" ? undoAnswer() : undo()));
  $("pair-undo").addEventListener("click", undoAnswer);
  $("pair-play").addEventListener("click", togglePair);
  for (const b of document.querySelectorAll(".pair-speed button")) {
    b.addEventListener("click", () => setPairSpeed(Number(b.dataset.speed)));
  }
  $("skip").addEventListener("click", skip);
  $("play").addEventListener("click", togglePlay);
  $("frame-back").addEventListener("click", () => stepFrame(-1));
  $("frame-fwd").addEventListener("click", () => stepFrame(1));
  for (const b of document.querySelectorAll(".player .speed button")) {
    b.addEventListener("click", () => setSpeed(Number(b.dataset.speed)));
  }
  $("clip").addEventListener("playing", () => {
    // once per new clip (a looping or stalled video fires "playing" again)
    if (state.awaitingPlay) performance.mark("phirl:clip-playing");
    state.awaitingPlay = false;
  });
  $("clip").addEventListener("error", () => {
    const item = state.item;
    if (item?.segment && state.shown === item) {
      clipProblem(item, `The clip of segment ${item.segment.id} does not play, so it cannot be labelled here. Skip it (S).`);
    }
  });
  watchForEnd($("clip"), true);
  for (const b of document.querySelectorAll(".playback button")) {
    b.addEventListener("click", () => setPlayback(b.dataset.playback));
    b.setAttribute("aria-pressed", String(b.dataset.playback === state.playback));
  }
  for (const ev of ["timeupdate", "seeked"]) $("clip").addEventListener(ev, () => showReadout($("clip").currentTime));
  if ("requestVideoFrameCallback" in HTMLVideoElement.prototype) {
    const clip = $("clip");
    const frame = (_now, meta) => {
      showReadout(meta.mediaTime);
      clip.requestVideoFrameCallback(frame);
    };
    clip.requestVideoFrameCallback(frame);
  }
  // A pair is seen once the leading (left) clip, which the right one follows, has reached its end.
  watchForEnd($("left-clip"));
  for (const b of document.querySelectorAll("[data-choice]")) {
    b.addEventListener("click", () => answer(b.dataset.choice));
  }
  keepInSync();
  document.addEventListener("keydown", onKey);
}

wire();
start();
