"""The annotator's screen as a person sees it (issue 18, items 5, 6 and 8): where confirmations
show, nothing moving under the pointer between clips, and where the slider starts."""

from __future__ import annotations

import pytest

from tests.frontend.live import LiveServer
from tests.frontend.test_annotator import labels, open_app, wait_count, wait_seen

pytestmark = pytest.mark.browser

#: Samples, on every animation frame, the top edge of what a person points at or reads.
SAMPLER = """
window.__tops = {};
const watched = [
  "clip", "progress", "progress-number", "submit", "skip", "poster", "where", "strip", "readout",
];
const sample = () => {
  const annotate = document.getElementById("annotate");
  if (!annotate.hidden) {
    for (const id of watched) {
      const top = Math.round(document.getElementById(id).getBoundingClientRect().top * 10) / 10;
      (window.__tops[id] ??= new Set()).add(top);
    }
  }
  requestAnimationFrame(sample);
};
requestAnimationFrame(sample);
"""


def new_campaign(server: LiveServer, name: str, demos: list[str], **settings: object) -> int:
    """A progress campaign for the seeded annotator; returns its id."""
    ds = server.admin.get("/api/datasets").json()[0]
    body = {"name": name, "dataset_id": ds["id"], "demo_names": demos, "members": [server.annotator_id]}
    body.update(settings)
    return int(server.admin.post("/api/campaigns", json=body).raise_for_status().json()["id"])


def open_campaign(page, server: LiveServer, campaign: int, name: str) -> None:  # type: ignore[no-untyped-def]
    page.goto(f"{server.url}/?campaign={campaign}#token={server.annotator_token}")
    page.locator("#campaign-name", has_text=name).wait_for()


def test_confirmations_show_in_view_and_are_announced(page, live_server: LiveServer) -> None:  # type: ignore[no-untyped-def]
    open_app(page, live_server)
    wait_count(page, "0 / 10")
    wait_seen(page)
    page.keyboard.press("6")
    page.keyboard.press("Enter")
    wait_count(page, "1 / 10")
    toast = page.locator("#status")
    toast.filter(has_text="Saved 60").wait_for()
    assert toast.get_attribute("role") == "status" and toast.get_attribute("aria-live") == "polite"
    box = toast.bounding_box()
    assert box is not None and box["y"] >= 0 and box["y"] + box["height"] <= 800  # 1280 x 800
    # scrolled to the bottom of the page, the toast is still in view
    page.evaluate("window.scrollTo(0, document.body.scrollHeight)")
    box = toast.bounding_box()
    assert box is not None and box["y"] + box["height"] <= 800


def test_nothing_moves_under_the_pointer_from_clip_to_clip(page, live_server: LiveServer) -> None:  # type: ignore[no-untyped-def]
    campaign = new_campaign(live_server, "Two demos", ["demo_0", "demo_1"])
    page.add_init_script(SAMPLER)
    open_campaign(page, live_server, campaign, "Two demos")
    wait_count(page, "0 / 20")
    # the first item's strip, clip and poster in place before measuring from here on
    page.wait_for_function(
        "[...document.querySelectorAll('#strip img')].filter(i => i.complete && i.naturalWidth).length === 10"
    )
    wait_seen(page)
    page.evaluate("window.__tops = {}")
    for i in range(12):  # across the boundary from demo_0 (ten segments) into demo_1
        wait_seen(page)
        page.keyboard.press(str(min(9, i)))
        page.keyboard.press("Enter")
        wait_count(page, f"{i + 1} / 20")
    wait_seen(page)
    assert page.locator("#where").inner_text().startswith("Segment 3 of 10 · demo demo_1")
    tops = page.evaluate("Object.fromEntries(Object.entries(window.__tops).map(([k, v]) => [k, [...v]]))")
    moved = {k: v for k, v in tops.items() if len(v) != 1}
    assert set(tops) >= {"clip", "progress", "submit", "poster"} and not moved, moved


def test_the_slider_starts_where_the_campaign_says(page, live_server: LiveServer) -> None:  # type: ignore[no-untyped-def]
    number = page.get_by_label("Progress value")
    # default: from the annotator's value for the previous segment, said in words
    open_app(page, live_server)
    wait_count(page, "0 / 10")
    wait_seen(page)
    assert page.locator("#where").inner_text().startswith("Segment 1 of 10")
    assert "first segment" in page.locator("#previous").inner_text()
    assert number.input_value() == "0"
    ticks = page.evaluate("[...document.querySelectorAll('#ticks option')].map(o => o.value)")
    assert ticks == ["0", "25", "50", "75", "100"]
    assert page.locator("#readout").inner_text().startswith("frame ")
    page.keyboard.press("4")
    page.keyboard.press("Enter")
    wait_count(page, "1 / 10")
    wait_seen(page)
    assert page.locator("#where").inner_text().startswith("Segment 2 of 10")
    assert "previous segment 40" in page.locator("#previous").inner_text()
    assert number.input_value() == "40"
    page.keyboard.press("Enter")  # once: asks; twice: keeps 40 (no progress in this segment)
    page.locator("#status", has_text="again to keep 40").wait_for()
    page.keyboard.press("Enter")
    wait_count(page, "2 / 10")
    assert sorted(v for _, v in labels(live_server)) == [40.0, 40.0]

    # "zero": every segment from 0
    zero = new_campaign(live_server, "From zero", ["demo_1"], slider_start="zero")
    open_campaign(page, live_server, zero, "From zero")
    wait_count(page, "0 / 10")
    wait_seen(page)
    page.keyboard.press("7")
    page.keyboard.press("Enter")
    wait_count(page, "1 / 10")
    wait_seen(page)
    assert number.input_value() == "0"

    # "empty": no value until the person gives one; Enter alone never labels
    empty = new_campaign(live_server, "Empty start", ["demo_1"], slider_start="empty")
    open_campaign(page, live_server, empty, "Empty start")
    wait_count(page, "0 / 10")
    wait_seen(page)
    assert number.input_value() == ""
    page.keyboard.press("Enter")
    page.locator("#status.error", has_text="Set a value").wait_for()
    page.keyboard.press("Enter")
    page.wait_for_timeout(200)
    with live_server.as_annotator() as c:
        assert c.get("/api/labels/progress", params={"campaign_id": empty}).json() == []
    page.keyboard.press("5")
    page.keyboard.press("Enter")
    wait_count(page, "1 / 10")
