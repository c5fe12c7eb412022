// The annotator's screen: sign-in, the campaign, the keys, and wiring the two modes
// (annotate/progress.js, annotate/preference.js) and their shared parts (annotate/common.js).
//
// Nothing is stored that the person did not mean: a label is taken only for a clip that is on
// screen and has been seen to its last frame (or played for the campaign's minimum dwell), only
// with a value the person set on that clip, and never from a held (auto-repeated) key; Enter on a
// focused button presses that button.

import { api, ApiError, getToken, setToken, takeTokenFromUrl, wireSignIn } from "./api.js";
import {
  $,
  clipProblem,
  guarded,
  lookedAt,
  resendPending,
  say,
  screen,
  show,
  state,
  watchForEnd,
} from "./annotate/common.js";
import { instructionsOnFirstOpening, openInstructions } from "./annotate/instructions.js";
import { answer, keepInSync, loadPair, setPairSpeed, togglePair, undoAnswer } from "./annotate/preference.js";
import {
  loadSegment,
  setByPerson,
  setPlayback,
  setSpeed,
  showReadout,
  skip,
  skippedKey,
  stepFrame,
  submit,
  togglePlay,
  undo,
  value,
} from "./annotate/progress.js";

async function load() {
  return state.campaign.mode === "preference" ? loadPair() : loadSegment();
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
  const arrow = event.key === "ArrowLeft" || event.key === "ArrowRight";
  if (event.repeat && !arrow) {
    // A held key repeats: only the arrows may (to sweep the value); never Enter, Space, digits or
    // U / S, not even on a focused button (whose own repeat would press it again and again).
    if (event.key === "Enter" || event.key === " " || /^[0-9uUsS]$/.test(event.key)) event.preventDefault();
    return;
  }
  const control = event.target instanceof Element && event.target.closest("button, select, a, summary");
  if (control && (event.key === "Enter" || event.key === " ")) return; // the control's own key wins
  if (event.target instanceof HTMLSelectElement) return; // the campaign picker's own arrows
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
  if (!$("done").hidden && (event.key === "u" || event.key === "U")) {
    event.preventDefault();
    if (state.campaign?.mode === "preference") undoAnswer();
    else undo();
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
    if (inNumber) {
      // The number box's value counts only if the person typed it on this clip, and only a number.
      const typed = $("progress-number").value.trim();
      if (typed === "" || !Number.isFinite(Number(typed))) {
        say("Type a value from 0 to 100 first.", true);
        return;
      }
      if (state.touched) setByPerson(typed);
    }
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
      // Signed in, but nothing to show (no campaign yet, or the server is away): the person can
      // still sign out, or reload later.
      $("sign-out").hidden = false;
      say(err.message, true);
    }
  }
}

function wire() {
  screen.load = load;
  wireSignIn(start);
  $("campaign-select").addEventListener("change", async (e) => {
    const q = new URLSearchParams(location.search);
    q.set("campaign", e.target.value);
    history.replaceState(null, "", `${location.pathname}?${q}`);
    await guarded(async () => {
      await resendPending(); // an answer still pending belongs to the campaign being left
      await chooseCampaign();
      await load();
      instructionsOnFirstOpening();
    });
  });
  $("progress").addEventListener("input", (e) => setByPerson(e.target.value));
  $("progress-number").addEventListener("input", () => {
    if (lookedAt() && !state.noClip) state.touched = true;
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
    if (item?.segment && $("clip").phirlItem === item) {
      clipProblem(item, `The clip of segment ${item.segment.id} does not play, so it cannot be labelled here. Skip it (S).`);
    }
  });
  watchForEnd($("clip"), { windowed: true });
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
  // A pair is seen once both its clips have reached their ends.
  watchForEnd($("left-clip"), { part: "left" });
  watchForEnd($("right-clip"), { part: "right" });
  for (const id of ["left-clip", "right-clip"]) {
    $(id).addEventListener("error", () => {
      const pair = state.item;
      if (pair?.pair_id && $(id).phirlItem === pair) {
        clipProblem(pair, `A clip of pair ${pair.pair_id} does not play, so it cannot be judged here. Skip it (0).`);
      }
    });
  }
  for (const b of document.querySelectorAll("[data-choice]")) {
    b.addEventListener("click", () => answer(b.dataset.choice));
  }
  keepInSync();
  document.addEventListener("keydown", onKey);
}

wire();
start();
