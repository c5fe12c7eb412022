// Progress mode: watch a segment (its clip, or the whole demo's with a lead-in), judge its end
// frame 0-100, submit; undo and skip. A label is taken only for a clip seen to its last frame (or
// played for the campaign's minimum dwell), with a value the person gave or confirmed.

import { api, apiMaybe, demoMedia, media } from "../api.js";
import {
  $,
  CONFIRM_GAP_MS,
  FPS,
  PLAYBACK_KEY,
  clipProblem,
  hold,
  lookedAt,
  release,
  guarded,
  newKey,
  notReady,
  readPending,
  resendPending,
  resetItem,
  say,
  screen,
  send,
  show,
  state,
} from "./common.js";

// -- value -------------------------------------------------------------------------------------
export function setValue(v) {
  const value = Math.max(0, Math.min(100, Math.round(Number(v) || 0)));
  $("progress").value = String(value);
  $("progress").classList.remove("empty");
  $("progress-number").value = String(value);
  return value;
}

// "empty" campaigns: no value until the person gives one (the slider shows no thumb).
export function setEmpty() {
  setValue(0);
  $("progress").classList.add("empty");
  $("progress-number").value = "";
}

// Where the slider starts on a new segment, as the campaign says (progress only grows along a
// demo, so by default it starts from the annotator's value for the previous segment).
export function startValue(item) {
  const mode = state.campaign.slider_start ?? "previous";
  if (mode === "empty") setEmpty();
  else setValue(mode === "previous" && item.previous_value != null ? item.previous_value : 0);
  const seg = item.segment;
  $("where").textContent =
    seg.index == null ? `Demo ${item.demo.name}` : `Segment ${seg.index + 1} of ${item.segments_in_demo} · demo ${item.demo.name}`;
  $("previous").textContent =
    seg.index === 0
      ? "· the demo's first segment"
      : item.previous_value != null
        ? `· previous segment: ${item.previous_value}`
        : "· previous segment: not labelled by you";
}

export const value = () => Number($("progress").value);

// A value the person gave (keys, slider, number box): only these make an item submittable.
export function setByPerson(v) {
  if (state.noClip) {
    say(state.noClip, true); // nothing to judge here: the reason stays in view
    return setValue(value());
  }
  if (!lookedAt()) {
    // Keys that arrive before the next clip is on screen (or in its first moment there) were
    // meant for the clip before it.
    say("That key came before the next clip was on screen; set the value again.");
    return setValue(value());
  }
  state.touched = true;
  return setValue(v);
}

export function setPlayback(mode) {
  state.playback = mode;
  localStorage.setItem(PLAYBACK_KEY, mode);
  for (const b of document.querySelectorAll(".playback button")) {
    b.setAttribute("aria-pressed", String(b.dataset.playback === mode));
  }
  if (state.item?.segment && $("clip").phirlItem === state.item) {
    showItem(state.item).catch((err) => say(err.message, true));
  }
}

// -- the queue ---------------------------------------------------------------------------------
export function skippedKey() {
  return `phirl.skipped.${state.campaign.id}`;
}

//: The timer of the next ask while an active campaign chooses its next demos.
let waitTimer = null;

// The next item and, for an empty answer, how many seconds the server asked to wait (an active
// campaign choosing its next round; null when the queue is simply empty).
async function askNext(extraExclude = []) {
  const exclude = [...state.skipped, ...extraExclude];
  const q = new URLSearchParams({ campaign_id: String(state.campaign.id) });
  for (const id of exclude) q.append("exclude", String(id));
  return apiMaybe(`/queue/next?${q}`);
}

export async function nextItem(extraExclude = []) {
  return (await askNext(extraExclude)).data;
}

// While waiting: ask again after ``seconds``, and keep asking (longer each time) if an ask fails.
function askAgain(seconds) {
  const campaign = state.campaign;
  clearTimeout(waitTimer);
  waitTimer = setTimeout(() => {
    if (state.campaign !== campaign || state.item !== null) return;
    loadSegment().catch((err) => {
      say(`${err.message}; asking again.`, true);
      askAgain(Math.min(60, seconds * 2));
    });
  }, seconds * 1000);
}

//: Segments of this campaign without a clip, seen this session: passed over (they cannot be judged).
const clipless = new Set();

export async function loadSegment() {
  let waitFor = null;
  const next = async () => {
    let { data: found, retryAfter } = await askNext([...clipless]);
    while (found !== null && !found.segment.has_clip) {
      clipless.add(found.segment.id);
      ({ data: found, retryAfter } = await askNext([...clipless]));
    }
    waitFor = retryAfter;
    return found;
  };
  let item = await next();
  if (item === null && state.skipped.length) {
    // Only skipped segments are left: offer them again.
    state.skipped = [];
    sessionStorage.setItem(skippedKey(), "[]");
    item = await next();
  }
  state.item = item;
  clearTimeout(waitTimer);
  if (item === null) {
    $("queue-count").textContent = "";
    show("done");
    const waiting = waitFor !== null;
    $("done-title").textContent = waiting ? "Choosing the next demos" : "All done";
    $("done-text").textContent = waiting
      ? "More demos are on their way: they are being chosen from the labels so far. This page asks again by itself."
      : "Nothing is left for you in this campaign. Thank you!";
    if (waiting) {
      say("The next demos are being chosen; this page asks again by itself.");
      askAgain(waitFor);
    }
    $("undo-done").hidden = false;
    $("done-note").textContent = clipless.size
      ? `${clipless.size} segment(s) have no clip yet and cannot be labelled here; your researcher can render them.`
      : "";
    return;
  }
  show("annotate");
  const total = item.done + item.remaining;
  $("queue-count").textContent = `${item.done} / ${total}`;
  startValue(item);
  resetItem();
  // The media load in the background: keys and buttons already act on this item.
  showItem(item).catch((err) => say(err.message, true));
}

export async function showItem(item) {
  const seg = item.segment;
  const windowed = state.playback !== "segment";
  let clip, poster;
  try {
    [clip, poster] = await Promise.all([
      windowed ? demoMedia(item.demo.id) : media(seg.id, "clip"),
      media(seg.id, "poster"),
    ]);
  } catch {
    if (windowed && state.item === item) {
      // The whole demo's clip is missing: its own clip still shows the segment.
      say("The whole demo's clip is not available; playing the segment's own clip.");
      state.playback = "segment";
      for (const b of document.querySelectorAll(".playback button")) {
        b.setAttribute("aria-pressed", String(b.dataset.playback === "segment"));
      }
      return showItem(item);
    }
    clipProblem(
      item,
      `Segment ${seg.id} has no clip to watch, so it cannot be labelled here. Skip it (S) and tell your researcher.`,
    );
    release($("clip")); // nothing of the segment before stays on screen
    $("poster").removeAttribute("src");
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
  hold(video, item, clip);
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
export async function drawStrip(item) {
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
export function showReadout(mediaTime) {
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

export async function preloadNext(item) {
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

export function submit() {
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
      if (!state.confirming || performance.now() - state.confirmAt < CONFIRM_GAP_MS) {
        // The value is where the slider started, not one the person gave: a second, separate
        // press keeps it (not one that comes as fast as a key's bounce).
        if (!state.confirming) state.confirmAt = performance.now();
        state.confirming = true;
        say(`Press Enter (or Submit) again to keep ${value()} for this segment, or set another value.`);
        return;
      }
    }
    performance.mark("phirl:submit");
    const v = value();
    const pending = readPending();
    let label;
    const mine = pending && !pending.path && pending.body.campaign_id === state.campaign.id;
    if (mine && pending.body.segment_id === item.segment.id) {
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
    await screen.load();
  });
}

export function undo() {
  return guarded(async () => {
    await resendPending(); // a label whose answer was lost is settled first: it may be the newest
    const mine = await api(`/labels/progress?campaign_id=${state.campaign.id}&limit=1`); // the newest
    if (!mine.length) {
      say("Nothing to undo.");
      return;
    }
    const undone = await api(`/labels/progress/${mine[0].id}`, { method: "DELETE" });
    say(`Undid your label ${undone.value} for segment ${undone.segment_id}.`);
    state.skipped = state.skipped.filter((id) => id !== undone.segment_id);
    await screen.load();
  });
}

export function skip() {
  return guarded(async () => {
    if (!state.item) return;
    // A lost answer for this segment is settled before it is passed over.
    const settled = await resendPending();
    if (settled?.segment_id === state.item.segment.id && settled.campaign_id === state.campaign.id) {
      say(`Your label ${settled.value} for segment ${settled.segment_id} was saved after all.`);
    } else {
      state.skipped.push(state.item.segment.id);
      sessionStorage.setItem(skippedKey(), JSON.stringify(state.skipped));
      say(`Skipped segment ${state.item.segment.id}; it comes back at the end.`);
    }
    await screen.load();
  });
}

// -- playback ----------------------------------------------------------------------------------
export function currentSpeed() {
  return Number(document.querySelector(".player .speed [aria-pressed=true]")?.dataset.speed ?? 1);
}

export function setSpeed(speed) {
  for (const b of document.querySelectorAll(".player .speed button")) {
    b.setAttribute("aria-pressed", String(Number(b.dataset.speed) === speed));
  }
  $("clip").playbackRate = speed;
}

export function stepFrame(direction) {
  const video = $("clip");
  video.pause();
  $("play").textContent = "Play";
  const t = video.currentTime + direction / FPS;
  const [low, high] = state.window ? [state.window.t0, state.window.tEnd] : [0, video.duration || 0];
  video.currentTime = Math.max(low, Math.min(high, t));
}

export function togglePlay() {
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
