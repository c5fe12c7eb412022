// What both annotation modes share: the screen's state, the status toast, when an item counts as
// seen (and so may be answered), and sending an answer so that none is lost or doubled.
//
// Nothing acknowledged is ever lost and nothing is ever doubled: a label waiting for the server is
// kept in localStorage with its Idempotency-Key and re-sent with the same key after a reload or a
// dropped connection (and when the person tries again), so the server answers with the first
// result instead of storing a second or refusing a "second" label for the segment.

import { api, ApiError } from "../api.js";

export const $ = (id) => document.getElementById(id);

//: What the screen does next after an answer, undo or skip (app.js sets it: the mode's own load).
export const screen = { load: async () => {} };

export const FPS = 20;
export const PENDING_KEY = "phirl.pending";
export const PLAYBACK_KEY = "phirl.playback";
//: How long the segment's end frame holds before a lead-in playback starts over (ms).
export const END_HOLD_MS = 400;
//: Keys that set a value within this long of a new clip's first frame were meant for the clip
//: before it (a person cannot have looked at the new one yet); and a second Enter that keeps the
//: starting value must come at least this long after the first (not a bounce of one press).
export const REACTION_MS = 250;
export const CONFIRM_GAP_MS = 400;

export const state = {
  campaign: null, // CampaignOut
  item: null, // QueueItem on screen
  skipped: [], // segment ids skipped this session, per campaign
  busy: false,
  awaitingPlay: false, // a new clip was set and has not started playing yet
  seen: false, // the clip on screen has been seen to its end (or for the campaign's dwell)
  touched: false, // the person set a value on the item on screen
  confirming: false, // Enter was pressed once on the starting value: a second press keeps it
  noClip: null, // why the item on screen cannot be judged (its clip is missing or broken)
  dwellTimer: null,
  // What the player plays: the segment's own clip, or the whole demo's from 1 s before the segment
  // ("lead") or from its start, stopping at (and holding) the segment's end frame.
  playback: localStorage.getItem(PLAYBACK_KEY) ?? "segment",
  window: null, // {t0, tEnd, endFrame} in the whole demo's clip, when the playback is not "segment"
  holding: null, // the timer of the end-frame hold
  visibleAt: null, // when the item on screen's (leading) clip showed its first frame (performance.now)
  ends: new Set(), // a pair: which of its clips ("left", "right") have been seen to their end
  confirmAt: 0, // when the "press again to keep" prompt was shown
};

// A new item is on its way: nothing of it has been seen, touched or confirmed yet.
export function resetItem() {
  state.touched = false;
  state.confirming = false;
  state.noClip = null;
  state.visibleAt = null;
  setSeen(false);
}

// A player now holds ``item``'s clip (the events it fires from here on are about that item).
export function hold(video, item, src) {
  video.phirlItem = item;
  video.src = src;
}

// A player holds nothing any more: stopped, emptied, about no item.
export function release(video) {
  if (!video.getAttribute("src")) return;
  video.pause();
  video.phirlItem = null;
  video.removeAttribute("src");
  video.load();
}

// Whether the item on screen has been on screen long enough for a key to be meant for it (or
// seen to its end already, which a short clip can be sooner).
export function lookedAt() {
  if (state.seen) return true;
  return state.visibleAt !== null && performance.now() - state.visibleAt >= REACTION_MS;
}

//: How long a confirmation stays on screen (ms); errors stay until the next message.
const TOAST_MS = 6000;
let toastTimer = null;

export function say(message, isError = false) {
  const el = $("status");
  el.textContent = message;
  el.classList.toggle("error", isError);
  clearTimeout(toastTimer);
  if (!isError) toastTimer = setTimeout(() => el.textContent === message && (el.textContent = ""), TOAST_MS);
}

export function show(section) {
  for (const id of ["sign-in", "annotate", "prefer", "done"]) {
    $(id).hidden = id !== section;
    if (id === section) continue;
    // A mode left behind stops playing: its clips must not count for the other mode's item.
    for (const video of $(id).querySelectorAll("video")) release(video);
  }
  $("sign-out").hidden = section === "sign-in";
}

// -- readiness: what must hold before an answer is taken -------------------------------------
export function setSeen(seen) {
  state.seen = seen;
  if (!seen) state.ends = new Set();
  clearTimeout(state.dwellTimer);
  state.dwellTimer = null;
  const ready = String(seen);
  for (const id of ["annotate", "prefer"]) $(id).dataset.ready = ready;
  for (const b of [$("submit"), ...document.querySelectorAll("[data-choice]:not([data-choice=skip])")]) {
    b.setAttribute("aria-disabled", String(!seen));
  }
}

export function notReady() {
  if (state.noClip) return state.noClip;
  return state.campaign.mode === "preference"
    ? "Watch both clips to their end first."
    : "Watch the segment to its last frame first.";
}

// The clip on screen counts as seen once its last frame has shown (played, looped or stepped to),
// or once it has played for the campaign's minimum dwell; a pair once both its clips have ("part":
// "left" or "right"; the left one leads, and its first frame is the pair's).
export function watchForEnd(video, { windowed = false, part = null } = {}) {
  // Between a new source's "loadstart" and its "playing", events and frame callbacks still come
  // from the clip before (its last frames among them): they say nothing about the new one. Nor
  // does a player whose item is not the one on screen (another mode's, left behind).
  let loaded = false;
  const isCurrent = () =>
    loaded && state.item !== null && video.phirlItem === state.item && !video.closest("section").hidden;
  const reached = () => {
    if (part === null) setSeen(true);
    else {
      state.ends.add(part);
      if (state.ends.has("left") && state.ends.has("right")) setSeen(true);
    }
  };
  const check = (mediaTime) => {
    if (!isCurrent() || !video.duration) return;
    if (windowed && state.window) {
      keepInWindow(video, mediaTime);
      if (!state.seen && mediaTime >= state.window.tEnd - 0.25 / FPS) reached();
      return;
    }
    if (!state.seen && mediaTime >= video.duration - 1.5 / FPS) reached();
  };
  let last = 0;
  video.addEventListener("loadstart", () => {
    loaded = false;
    last = 0;
  });
  video.addEventListener("playing", () => {
    loaded = true;
    if (isCurrent() && part !== "right" && state.visibleAt === null) state.visibleAt = performance.now();
  });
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
    if (state.seen || !isCurrent() || part === "right" || dwell == null || state.dwellTimer) return;
    state.dwellTimer = setTimeout(() => {
      state.dwellTimer = null;
      if (isCurrent() && !video.paused) setSeen(true);
    }, dwell);
  });
}

// Lead-in playback: the whole demo's clip from t0, held at the segment's end frame for a moment,
// then from t0 again; never a frame past the segment's end.
export function keepInWindow(video, mediaTime) {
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

export function clipProblem(item, message) {
  if (state.item !== item) return;
  state.noClip = message;
  setSeen(false);
  say(message, true);
}

// -- submit, undo, skip -------------------------------------------------------------------------
export function newKey() {
  return crypto.randomUUID ? crypto.randomUUID() : `${Date.now()}-${Math.random()}`;
}

export async function send(pending) {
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

export function readPending() {
  try {
    return JSON.parse(localStorage.getItem(PENDING_KEY) ?? "null");
  } catch {
    return null;
  }
}

// Settles an answer whose reply was lost (same key: the server answers with what it stored).
// Returns the stored label or answer, or null when none was pending or it was refused for good.
export async function resendPending() {
  const pending = readPending();
  if (!pending) return null;
  try {
    const stored = await send(pending);
    say("An answer whose reply was lost earlier is saved.");
    return stored;
  } catch (err) {
    if (err instanceof ApiError && err.status >= 400 && err.status < 500) {
      localStorage.removeItem(PENDING_KEY); // refused for good (e.g. labelled already): drop it
      return null;
    }
    throw err;
  }
}

export async function guarded(fn) {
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
