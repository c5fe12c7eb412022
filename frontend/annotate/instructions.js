// The campaign's instructions: on its first opening and on demand ("?"), as text, never HTML.

import { media } from "../api.js";
import { $, state } from "./common.js";

// -- instructions ------------------------------------------------------------------------------
// What the screen says when the researcher wrote nothing, for the campaign's mode and settings.
export function genericInstructions(c) {
  if (c.mode === "preference") {
    return (
      "Watch both clips to their end and answer which segment makes more progress on the task: " +
      "Left (1), Right (2), about Equal (3), or Skip (0) if you cannot tell; a skipped pair goes " +
      "to someone else."
    );
  }
  const start = {
    previous: "The slider starts from your value for the segment before (progress only grows along a demo).",
    zero: "The slider starts at 0 on every segment.",
    empty: "The slider starts empty: give a value for every segment.",
  }[c.slider_start ?? "previous"];
  return (
    "Watch each segment to its end and judge how far the task has come at its last frame: " +
    `0 = nothing done yet, 100 = the task complete. ${start}`
  );
}

export function instructionsKey() {
  return `phirl.instructions-seen.${state.campaign.id}`;
}

export async function openInstructions() {
  const c = state.campaign;
  $("instructions-text").textContent = c.instructions || genericInstructions(c); // text, never HTML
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
export function instructionsOnFirstOpening() {
  const c = state.campaign;
  $("help").hidden = false;
  const has = c.instructions || c.example_0_segment_id != null || c.example_100_segment_id != null;
  if (has && !localStorage.getItem(instructionsKey())) openInstructions();
}
