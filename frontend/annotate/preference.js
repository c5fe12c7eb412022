// Preference mode: two segments side by side, in sync; which makes more progress? Undo, pause and
// speed for both; a skipped pair goes to someone else.

import { api, media } from "../api.js";
import {
  $,
  clipProblem,
  guarded,
  newKey,
  notReady,
  readPending,
  resendPending,
  say,
  screen,
  send,
  setSeen,
  show,
  state,
} from "./common.js";

// -- preference mode ---------------------------------------------------------------------------
export async function loadPair() {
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

export async function showPair(pair) {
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

export function keepInSync() {
  // The left clip leads; the right one follows it whenever they drift apart (both loop).
  const lv = $("left-clip");
  const rv = $("right-clip");
  lv.addEventListener("timeupdate", () => {
    if (rv.duration && Math.abs(rv.currentTime - Math.min(lv.currentTime, rv.duration)) > 0.15) {
      rv.currentTime = Math.min(lv.currentTime, rv.duration);
    }
  });
}

export function answer(choice) {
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
    await screen.load();
  });
}

export function pairSpeed() {
  return Number(document.querySelector(".pair-speed [aria-pressed=true]")?.dataset.speed ?? 1);
}

export function setPairSpeed(speed) {
  for (const b of document.querySelectorAll(".pair-speed button")) {
    b.setAttribute("aria-pressed", String(Number(b.dataset.speed) === speed));
  }
  for (const id of ["left-clip", "right-clip"]) $(id).playbackRate = speed;
}

export function togglePair() {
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

export function undoAnswer() {
  return guarded(async () => {
    const mine = await api(`/labels/preference?campaign_id=${state.campaign.id}&limit=1`); // the newest
    if (!mine.length) {
      say("Nothing to undo.");
      return;
    }
    const undone = await api(`/labels/preference/${mine[0].id}`, { method: "DELETE" });
    say(`Undid your answer "${undone.choice}" for pair ${undone.pair_id}.`);
    await screen.load();
  });
}
