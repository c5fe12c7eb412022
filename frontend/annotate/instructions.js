// The campaign's instructions: on its first opening and on demand ("?"), as text, never HTML.

import { media } from "../api.js";
import { $, state } from "./common.js";

// -- instructions ------------------------------------------------------------------------------
export const GENERIC_INSTRUCTIONS =
  "Watch each segment to its end and judge how far the task has come at its last frame: " +
  "0 = nothing done yet, 100 = the task complete. Progress only grows along a demo, so the " +
  "slider starts from your value for the segment before.";

export function instructionsKey() {
  return `phirl.instructions-seen.${state.campaign.id}`;
}

export async function openInstructions() {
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
export function instructionsOnFirstOpening() {
  const c = state.campaign;
  $("help").hidden = false;
  const has = c.instructions || c.example_0_segment_id != null || c.example_100_segment_id != null;
  if (has && !localStorage.getItem(instructionsKey())) openInstructions();
}
