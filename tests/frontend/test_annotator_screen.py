"""The annotator's screen as a person sees it (issue 18, items 5, 6 and 8): where confirmations
show, nothing moving under the pointer between clips, and where the slider starts."""

from __future__ import annotations

import pytest

from tests.frontend.live import LiveServer
from tests.frontend.screen import (
    labels,
    new_campaign,
    open_app,
    open_campaign,
    pair_campaign,
    wait_count,
    wait_seen,
)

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
    for covered in ("#clip", "#progress", "#submit", "#poster"):  # and it hides nothing one uses
        other = page.locator(covered).bounding_box()
        assert other is not None
        apart = (
            box["x"] >= other["x"] + other["width"]
            or other["x"] >= box["x"] + box["width"]
            or box["y"] >= other["y"] + other["height"]
            or other["y"] >= box["y"] + box["height"]
        )
        assert apart, (covered, box, other)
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
    assert "previous segment: 40" in page.locator("#previous").inner_text()
    assert number.input_value() == "40"
    page.keyboard.press("Enter")  # once: asks; twice: keeps 40 (no progress in this segment)
    page.locator("#status", has_text="again to keep 40").wait_for()
    page.keyboard.press("Enter")  # as fast as a bounce of one press: asks again, stores nothing
    page.wait_for_timeout(200)
    assert sorted(v for _, v in labels(live_server)) == [40.0]
    page.wait_for_timeout(300)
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


def test_campaign_instructions_on_first_opening_and_on_demand(page, live_server: LiveServer) -> None:  # type: ignore[no-untyped-def]
    text = 'Complete = the cube held above the table.\n<img src=x onerror="window.__xss=1">'
    campaign = new_campaign(
        live_server,
        "Told",
        ["demo_1"],
        instructions=text,
        example_0={"demo": "demo_1", "segment": 1},
        example_100={"demo": "demo_1", "segment": 10},
    )
    open_campaign(page, live_server, campaign, "Told")
    dialog = page.get_by_role("dialog", name="How to judge")
    dialog.wait_for()
    assert page.locator("#instructions-text").inner_text() == text  # as text, never as HTML
    assert page.evaluate("window.__xss") is None
    for fig in ("#example-0 img", "#example-100 img"):
        page.wait_for_function(f"(i => i.complete && i.naturalWidth > 0)(document.querySelector('{fig}'))")
    page.keyboard.press("5")  # page keys wait while the dialog is open
    assert page.get_by_label("Progress value").input_value() == "0"
    page.keyboard.press("Escape")
    dialog.wait_for(state="hidden")
    # seen once: not shown again on the next opening; "?" (key or button) brings it back
    page.reload()
    page.locator("#campaign-name", has_text="Told").wait_for()
    wait_count(page, "0 / 10")
    assert not dialog.is_visible()
    page.keyboard.press("?")
    dialog.wait_for()
    page.get_by_role("button", name="Got it").click()
    dialog.wait_for(state="hidden")
    page.get_by_role("button", name="Instructions (?)").click()
    dialog.wait_for()


def test_preference_mode_undo_controls_and_where_each_segment_sits(page, live_server: LiveServer) -> None:  # type: ignore[no-untyped-def]
    camp = {"id": pair_campaign(live_server)}
    open_campaign(page, live_server, camp["id"], "Pairs")
    wait_count(page, "0 / 3")
    wait_seen(page, "prefer")
    for side in ("left", "right"):
        assert page.locator(f"#{side}-where").inner_text().startswith("segment ")
        page.wait_for_function(f"(i => i.complete && i.naturalWidth)(document.getElementById('{side}-end'))")
    # speed and pause act on both clips
    page.get_by_role("button", name="0.5x").click()
    rates = page.evaluate("['left-clip', 'right-clip'].map(i => document.getElementById(i).playbackRate)")
    assert rates == [0.5, 0.5]
    page.get_by_role("button", name="Play or pause both").click()
    assert page.evaluate("['left-clip', 'right-clip'].every(i => document.getElementById(i).paused)")
    page.get_by_role("button", name="Play or pause both").click()
    assert page.evaluate("!document.getElementById('left-clip').paused")
    first = page.locator("#left-where").inner_text()
    page.keyboard.press("2")
    wait_count(page, "1 / 3")
    answers = live_server.admin.get(f"/api/campaigns/{camp['id']}/preferences").json()["pairs"]
    assert [p["label"] for p in answers] == ["right"]
    # U takes the answer back: the same pair is on screen again, and nothing is stored
    wait_seen(page, "prefer")
    page.keyboard.press("u")
    wait_count(page, "0 / 3")
    page.locator("#status", has_text='Undid your answer "right"').wait_for()
    assert live_server.admin.get(f"/api/campaigns/{camp['id']}/preferences").json()["pairs"] == []
    assert page.locator("#left-where").inner_text() == first


def test_lead_in_playback_shows_what_led_to_the_segment_s_end_and_no_frame_after(  # type: ignore[no-untyped-def]
    page, live_server: LiveServer
) -> None:
    open_app(page, live_server)
    wait_count(page, "0 / 10")
    for i in range(8):  # to segment 9, whose 1 s lead-in starts inside the demo (1.6 s long)
        wait_seen(page)
        page.keyboard.press(str(i + 1))
        page.keyboard.press("Enter")
        wait_count(page, f"{i + 1} / 10")
    wait_seen(page)
    with live_server.as_annotator() as c:
        item = c.get("/api/queue/next", params={"campaign_id": live_server.campaign_id}).json()
    seg = item["segment"]
    t0, t_end = max(0.0, seg["start_frame"] / 20 - 1.0), seg["end_frame"] / 20
    assert t0 > 0.2  # the lead-in starts inside the demo, not at its start
    page.evaluate(
        "window.__times = []; const v = document.getElementById('clip');"
        "const f = (_n, m) => { window.__times.push(m.mediaTime); v.requestVideoFrameCallback(f); };"
        "v.requestVideoFrameCallback(f);"
    )
    page.get_by_role("button", name="1 s lead-in").click()
    page.wait_for_function("document.getElementById('clip').duration > 1")  # the whole demo's clip
    page.evaluate("window.__times = []")
    page.wait_for_timeout(2500)  # more than one round of the 1 s lead-in and the end-frame hold
    times = page.evaluate("window.__times")
    played = [t for t in times if t >= t0 - 0.05]
    assert played and min(played) <= t0 + 0.15  # it starts about 1 s before the segment
    assert max(times) <= t_end + 0.5 / 20, (max(times), t_end)  # never a frame past its end
    assert page.locator("#readout").inner_text().startswith("demo frame ")
    assert f"ends at frame {seg['end_frame']}" in page.locator("#readout").inner_text()
    # the choice stays for the next clips; it is still a label for this segment
    page.keyboard.press("6")
    page.keyboard.press("Enter")
    wait_count(page, "9 / 10")
    assert sorted(v for _, v in labels(live_server)) == [10.0, 20.0, 30.0, 40.0, 50.0, 60.0, 60.0, 70.0, 80.0]
    wait_seen(page)
    assert page.get_by_role("button", name="1 s lead-in").get_attribute("aria-pressed") == "true"
    page.get_by_role("button", name="From start").click()
    page.wait_for_function("document.getElementById('clip').duration > 1")
    page.evaluate("window.__times = []")
    page.wait_for_timeout(2500)
    assert min(page.evaluate("window.__times")) < 0.2  # from the demo's first frames
