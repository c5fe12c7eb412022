"""The annotator's progress mode in headless Chromium against a live server."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from tests.frontend.live import LiveServer, tab_through
from tests.frontend.screen import (
    count,
    drop_replies,
    labels,
    open_app,
    pair_campaign,
    wait_count,
    wait_seen,
)

pytestmark = pytest.mark.browser

#: Screenshots for the README: written there with PHIRL_UPDATE_SCREENSHOTS=1, else to a temp dir.
SHOTS = Path(__file__).resolve().parents[2] / "docs" / "img"


def test_label_with_mouse_and_keys_reload_and_undo(page, live_server: LiveServer, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    with live_server.as_annotator() as c:
        offered = c.get("/api/queue/next", params={"campaign_id": live_server.campaign_id}).json()
    open_app(page, live_server)
    wait_count(page, "0 / 10")
    # the token left the address bar; the clip plays; the end frame and the demo strip show
    assert "token=" not in page.url
    page.wait_for_function("document.getElementById('clip').readyState >= 2")
    page.wait_for_function(
        "[...document.querySelectorAll('#strip img')].filter(i => i.complete && i.naturalWidth).length === 10"
    )
    assert page.locator("#strip li.current").count() == 1

    # 1. mouse: once the clip has played to its end, click the slider near three quarters, then Submit
    wait_seen(page)
    slider = page.get_by_label("Progress", exact=True)
    box = slider.bounding_box()
    page.mouse.click(box["x"] + 0.75 * box["width"], box["y"] + box["height"] / 2)
    first = int(page.get_by_label("Progress value").input_value())
    assert 60 <= first <= 90
    page.get_by_role("button", name="Submit").click()
    wait_count(page, "1 / 10")

    # 2. keyboard only: 7 -> 70, Right -> 71, Shift+Left -> 61, Enter
    wait_seen(page)
    page.keyboard.press("7")
    page.keyboard.press("ArrowRight")
    page.keyboard.press("Shift+ArrowLeft")
    assert page.get_by_label("Progress value").input_value() == "61"
    page.keyboard.press("Enter")
    wait_count(page, "2 / 10")

    # 3. the number box, then Enter
    wait_seen(page)
    page.get_by_label("Progress value").fill("42")
    page.get_by_label("Progress value").press("Enter")
    wait_count(page, "3 / 10")
    values = [v for _, v in labels(live_server)]
    assert sorted(values) == sorted([float(first), 61.0, 42.0])

    # reload: nothing lost, nothing doubled; U undoes the last label (42)
    page.reload()
    wait_count(page, "3 / 10")
    page.keyboard.press("u")
    wait_count(page, "2 / 10")
    got = labels(live_server)
    assert sorted(v for _, v in got) == sorted([float(first), 61.0])
    assert len({s for s, _ in got}) == 2  # two different segments
    assert offered["segment"]["id"] in {s for s, _ in got}  # the first one offered was labelled
    shots = SHOTS if os.environ.get("PHIRL_UPDATE_SCREENSHOTS") else tmp_path
    shots.mkdir(parents=True, exist_ok=True)
    page.screenshot(path=str(shots / "annotator.png"))
    assert (shots / "annotator.png").stat().st_size > 10_000


def test_a_dropped_answer_is_resent_without_doubling(page, live_server: LiveServer) -> None:  # type: ignore[no-untyped-def]
    open_app(page, live_server)
    wait_count(page, "0 / 10")

    # The server stores the label, but the answer never reaches the browser.
    drop_replies(page, "**/api/labels/progress")  # stored by the server, the reply lost
    wait_seen(page)
    page.keyboard.press("5")
    page.keyboard.press("Enter")
    page.locator("#status.error").wait_for()
    assert count(page) == "0 / 10"  # not acknowledged on screen ...
    assert [v for _, v in labels(live_server)] == [50.0]  # ... but stored once
    page.unroute("**/api/labels/progress")
    page.reload()  # the pending label is re-sent with its Idempotency-Key
    wait_count(page, "1 / 10")
    assert [v for _, v in labels(live_server)] == [50.0]
    assert page.evaluate("localStorage.getItem('phirl.pending')") is None


def test_skip_passes_a_segment_over_and_keys_reach_every_control(page, live_server: LiveServer) -> None:  # type: ignore[no-untyped-def]
    open_app(page, live_server)
    wait_count(page, "0 / 10")
    # The count shows before the first item's media have loaded; read its poster once it is set,
    # or the skip's wait below can end on the first item's own poster, and the second item's load
    # then moves focus to the slider in the middle of the Tab walk (seen once on a loaded CI).
    page.wait_for_function("document.getElementById('poster').getAttribute('src')")
    first_poster = page.locator("#poster").get_attribute("src")
    page.keyboard.press("s")
    page.wait_for_function(
        f"document.getElementById('poster').getAttribute('src') !== {json.dumps(first_poster)}"
    )
    assert count(page) == "0 / 10" and labels(live_server) == []
    # Tab walks through every control from the top, each with a visible focus ring
    stops = tab_through(page, limit=20)
    assert all(outline != "none" for _, outline in stops), stops
    names = [name for name, _ in stops]
    for wanted in (
        "Instructions (?)",
        "Sign out",
        "Play or pause",
        "Previous frame",
        "Next frame",
        "1x",
        "1 s lead-in",
        "Progress",
        "Submit",
        "Undo",
        "Skip",
    ):
        assert wanted in names, names


def test_preference_campaign_answered_with_keys(page, live_server: LiveServer) -> None:  # type: ignore[no-untyped-def]
    admin = live_server.admin
    camp = {"id": pair_campaign(live_server, "Which is better")}
    page.goto(f"{live_server.url}/?token={live_server.annotator_token}&campaign={camp['id']}")
    page.locator("#campaign-name", has_text="Which is better").wait_for()
    wait_count(page, "0 / 3")
    for v in ("left-clip", "right-clip"):
        page.wait_for_function(f"document.getElementById('{v}').readyState >= 2")
    assert page.get_by_role("button", name="Left").is_visible()
    for key, done in (("1", "1 / 3"), ("2", "2 / 3"), ("3", "")):
        wait_seen(page, "prefer")
        page.keyboard.press(key)
        if done:
            wait_count(page, done)
    page.get_by_text("All done").wait_for()
    answers = admin.get(f"/api/campaigns/{camp['id']}/preferences").raise_for_status().json()
    assert sorted(p["label"] for p in answers["pairs"]) == ["equal", "left", "right"]
    assert {p["annotator"] for p in answers["pairs"]} == {"ann"}


def test_usable_at_tablet_width(browser, live_server: LiveServer) -> None:  # type: ignore[no-untyped-def]
    context = browser.new_context(viewport={"width": 768, "height": 1024}, has_touch=True, bypass_csp=True)
    page = context.new_page()
    try:
        open_app(page, live_server)
        wait_count(page, "0 / 10")
        assert page.evaluate("document.scrollingElement.scrollWidth <= window.innerWidth")
        for name in ("Submit", "Undo", "Skip"):
            page.get_by_role("button", name=name).wait_for()
        wait_seen(page)
        # the clip, the slider and Submit all in view at once, without scrolling
        for sel in ("#clip", "#progress", "#submit"):
            box = page.locator(sel).bounding_box()
            assert box is not None and box["y"] >= 0 and box["y"] + box["height"] <= 1024, (sel, box)
        # touch targets of 44 px, and no keyboard hints on a touch-only screen
        slider = page.locator("#progress").bounding_box()
        assert slider is not None and slider["height"] >= 44
        assert page.locator("#submit").bounding_box()["height"] >= 44  # type: ignore[index]
        assert not page.locator("#annotate .keys").is_visible()
        # a tap 20 px off the track's line still lands on the slider (the thumb's reach)
        page.touchscreen.tap(slider["x"] + 0.35 * slider["width"], slider["y"] + slider["height"] / 2 - 20)
        tapped = int(page.get_by_label("Progress value").input_value())
        assert 25 <= tapped <= 45, tapped
        page.get_by_label("Progress value").fill("35")
        page.get_by_role("button", name="Submit").tap()
        wait_count(page, "1 / 10")
        assert [v for _, v in labels(live_server)] == [35.0]
        page.goto(f"{live_server.url}/dashboard.html")  # the same token, stored: an annotator's
        page.locator("#status.error").wait_for()  # the dashboard says it is for researchers
        assert page.evaluate("document.scrollingElement.scrollWidth <= window.innerWidth")
    finally:
        context.close()


def test_an_active_campaign_choosing_its_next_demos_says_wait_and_asks_again(
    page, live_server: LiveServer
) -> None:  # type: ignore[no-untyped-def]
    # issue 20: while the workers choose an active campaign's next round, the queue answers 204
    # with Retry-After; the screen says so (not "All done") and asks again by itself
    answers = {"n": 0}

    def choosing_first(route):  # type: ignore[no-untyped-def]
        answers["n"] += 1
        if answers["n"] == 1:
            route.fulfill(status=204, headers={"Retry-After": "1"})
        else:
            route.continue_()

    page.route("**/api/queue/next?*", choosing_first)
    open_app(page, live_server)
    page.locator("#done-title", has_text="Choosing the next demos").wait_for()
    assert "being chosen" in page.locator("#done-text").inner_text()
    wait_count(page, "0 / 10")  # a second later it asked again and got the segment
    assert page.locator("#done").is_hidden() and answers["n"] >= 2
