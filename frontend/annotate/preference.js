// Preference mode: two segments side by side, in sync; which makes more progress? Undo, pause and
// speed for both; a skipped pair goes to someone else.

import { api, media } from "../api.js";
import {
  $,
  clipProblem,
  guarded,
  hold,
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
  resetItem();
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
  hold(lv, pair, left);
  hold(rv, pair, right);
  for (const [side, seg, demo, of] of [
    ["left", pair.left, pair.left_demo, pair.left_of],
    ["right", pair.right, pair.right_demo, pair.right_of],
  ]) {
    $(`${side}-where`).textContent =
      seg.index == null ? `demo ${demo?.name ?? seg.demo_id}` : `segment ${seg.index + 1} of ${of} · demo ${demo?.name ?? seg.demo_id}`;
    const end = $(`${side}-end`);
    end.removeAttribute("src");
    media(seg.id, "poster").then((url) => lv.phirlItem === pair && (end.src = url), () => {});
  }
  for (const v of [lv, rv]) v.playbackRate = pairSpeed();
  $("pair-play").textContent = "Pause";
  const ready = (v) =>
    new Promise((ok, fail) => {
      v.addEventListener("canplay", ok, { once: true });
      v.addEventListener("error", () => fail(new Error("a clip does not play")), { once: true });
    });
  try {
    await Promise.all([ready(lv), ready(rv)]);
  } catch {
    clipProblem(pair, `A clip of pair ${pair.pair_id} does not play, so it cannot be judged here. Skip it (0).`);
    return;
  }
  if (state.item !== pair) return;
  lv.currentTime = 0;
  rv.currentTime = 0;
  await Promise.all([lv.play(), rv.play()]).catch(() => {});
  performance.mark("phirl:clip-shown");
  // Focus on the pair itself, not on an answer button (whose own Enter or Space would answer).
  $("prefer").focus();
}

export function keepInSync() {
  // Clips of the same length play in step (the left one leads); clips of different lengths each
  // loop on their own, so the longer one always reaches its end.
  const lv = $("left-clip");
  const rv = $("right-clip");
  lv.addEventListener("timeupdate", () => {
    if (!lv.duration || !rv.duration || Math.abs(lv.duration - rv.duration) > 0.5 / 20) return;
    if (Math.abs(rv.currentTime - lv.currentTime) > 0.15) rv.currentTime = lv.currentTime;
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
    const answerOf = (c) => ({ key: newKey(), path: "/labels/preference", body: { pair_id: pair.pair_id, choice: c } });
    let stored;
    if (pending?.path === "/labels/preference" && pending.body.pair_id === pair.pair_id) {
      // The last try's reply was lost: ask again with its key; the server answers with what it
      // stored, which may be the earlier choice. A different choice now replaces it.
      stored = await send(pending);
      if (stored.choice !== choice) {
        await api(`/labels/preference/${stored.id}`, { method: "DELETE" });
        stored = await send(answerOf(choice));
      }
    } else {
      await resendPending();
      stored = await send(answerOf(choice));
    }
    say(`Answered ${stored.choice} for pair ${stored.pair_id}.`);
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
    await resendPending(); // an answer whose reply was lost is settled first: it may be the newest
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
