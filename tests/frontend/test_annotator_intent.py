"""The annotator's screen stores only labels the person meant (issue 18, items 1-4).

Each test drives real Chromium as a person would: a held Enter (the keyboard's auto-repeat, sent
through the DevTools protocol as Chromium's own repeated keydowns), a double press, keys before
the next clip shows, Enter on a focused button, an answer lost on the way back, and a campaign
whose segments have no clips.
"""

from __future__ import annotations

import shutil
import time
from pathlib import Path

import pytest

from tests.frontend.live import LiveServer
from tests.frontend.test_annotator import count, labels, open_app, wait_count, wait_seen

pytestmark = pytest.mark.browser


def status(page) -> str:  # type: ignore[no-untyped-def]
    return page.locator("#status").inner_text()


def hold_enter(page, seconds: float = 0.5, every: float = 0.033) -> int:  # type: ignore[no-untyped-def]
    """Hold Enter down as a keyboard does: one keydown, then auto-repeated ones, then keyup."""
    cdp = page.context.new_cdp_session(page)
    key = {"key": "Enter", "code": "Enter", "windowsVirtualKeyCode": 13, "text": "\r"}
    cdp.send("Input.dispatchKeyEvent", {"type": "keyDown", **key})
    sent = 1
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        time.sleep(every)
        cdp.send("Input.dispatchKeyEvent", {"type": "keyDown", "autoRepeat": True, **key})
        sent += 1
    cdp.send("Input.dispatchKeyEvent", {"type": "keyUp", **key})
    cdp.detach()
    return sent


def test_a_held_enter_stores_one_label(page, live_server: LiveServer) -> None:  # type: ignore[no-untyped-def]
    open_app(page, live_server)
    wait_count(page, "0 / 10")
    wait_seen(page)
    page.keyboard.press("7")
    assert hold_enter(page) >= 10  # a half-second hold: one press and its repeats
    wait_count(page, "1 / 10")
    time.sleep(0.5)  # give any stray repeat time to land
    assert labels(live_server) and [v for _, v in labels(live_server)] == [70.0]
    assert count(page) == "1 / 10"


def test_a_double_enter_and_an_untouched_value_store_nothing(page, live_server: LiveServer) -> None:  # type: ignore[no-untyped-def]
    open_app(page, live_server)
    wait_count(page, "0 / 10")
    wait_seen(page)
    page.keyboard.press("3")
    page.keyboard.press("Enter")
    page.wait_for_timeout(150)
    page.keyboard.press("Enter")  # the second press of a double press, 150 ms later
    wait_count(page, "1 / 10")
    page.wait_for_timeout(300)
    assert [v for _, v in labels(live_server)] == [30.0]
    # The next clip, seen to its end, starts from the previous segment's 30: one Enter does not
    # label it with a value the person never gave; it asks for a second press to keep it ...
    wait_seen(page)
    assert page.get_by_label("Progress value").input_value() == "30"
    page.keyboard.press("Enter")
    page.locator("#status.error", has_text="again to keep 30").wait_for()
    assert [v for _, v in labels(live_server)] == [30.0] and count(page) == "1 / 10"
    # ... or the person gives another value, 0 included.
    page.keyboard.press("0")
    page.keyboard.press("Enter")
    wait_count(page, "2 / 10")
    assert sorted(v for _, v in labels(live_server)) == [0.0, 30.0]


def test_keys_before_a_slow_clip_plays_are_not_a_label(page, live_server: LiveServer) -> None:  # type: ignore[no-untyped-def]
    # A slow network for clips: every clip after the first arrives 3 s late (in the page, so the
    # test's own calls are not held up while it waits).
    page.add_init_script(
        "{ const fetch0 = window.fetch; let n = 0; window.fetch = (url, init) =>"
        " String(url).endsWith('/clip') && ++n > 1"
        " ? new Promise(ok => setTimeout(ok, 3000)).then(() => fetch0(url, init)) : fetch0(url, init); }"
    )
    open_app(page, live_server)
    wait_count(page, "0 / 10")
    wait_seen(page)
    page.keyboard.press("4")
    page.keyboard.press("Enter")
    wait_count(page, "1 / 10")
    page.keyboard.press("8")  # meant for the clip before; the next one is still on its way
    page.keyboard.press("Enter")
    page.wait_for_timeout(200)
    assert [v for _, v in labels(live_server)] == [40.0]
    assert page.locator("#submit").get_attribute("aria-disabled") == "true"
    wait_seen(page)  # the slow clip arrives and plays to its end
    # the 8 did not carry over: the slider starts from the previous segment's 40
    assert page.get_by_label("Progress value").input_value() == "40"
    page.keyboard.press("Enter")
    page.locator("#status.error", has_text="again to keep 40").wait_for()
    page.keyboard.press("6")
    page.keyboard.press("Enter")
    wait_count(page, "2 / 10")
    assert sorted(v for _, v in labels(live_server)) == [40.0, 60.0]


def test_a_clip_paused_before_its_end_is_not_seen_until_stepped_there(page, live_server: LiveServer) -> None:  # type: ignore[no-untyped-def]
    # Pause the first clip as soon as it plays, at its first frame.
    page.add_init_script(
        "document.addEventListener('playing', e => { if (!window.__paused) { window.__paused = true;"
        " e.target.pause(); e.target.currentTime = 0; } }, true)"
    )
    open_app(page, live_server)
    wait_count(page, "0 / 10")
    page.wait_for_function("window.__paused === true")
    page.keyboard.press("5")
    page.keyboard.press("Enter")
    page.locator("#status.error", has_text="last frame").wait_for()
    assert labels(live_server) == []
    frames = page.evaluate("Math.round(document.getElementById('clip').duration * 20)")
    for _ in range(frames):  # step through it frame by frame with the player's button
        page.get_by_role("button", name="Next frame").click()
    wait_seen(page)
    page.get_by_label("Progress", exact=True).focus()
    page.keyboard.press("Enter")
    wait_count(page, "1 / 10")
    assert [v for _, v in labels(live_server)] == [50.0]


def test_a_campaign_s_minimum_dwell_takes_the_place_of_the_end(page, live_server: LiveServer) -> None:  # type: ignore[no-untyped-def]
    admin = live_server.admin
    ds = admin.get("/api/datasets").json()[0]
    body = {
        "name": "Dwell",
        "dataset_id": ds["id"],
        "demo_names": ["demo_1"],
        "members": [live_server.annotator_id],
        "min_dwell_ms": 300,
    }
    camp = admin.post("/api/campaigns", json=body).raise_for_status().json()
    assert camp["min_dwell_ms"] == 300
    page.add_init_script(
        "document.addEventListener('loadedmetadata', e => { e.target.playbackRate = 0.1; }, true)"
    )
    page.goto(f"{live_server.url}/?campaign={camp['id']}#token={live_server.annotator_token}")
    page.locator("#campaign-name", has_text="Dwell").wait_for()
    wait_seen(page)  # at 0.1x (Chromium's floor is 1/16) the end is 10x the clip away; dwell 0.3 s
    left = page.evaluate("(v => v.duration - v.currentTime)(document.getElementById('clip'))")
    assert left > 2 / 20, left  # more than two frames short of the end
    page.keyboard.press("2")
    page.keyboard.press("Enter")
    page.wait_for_function("document.getElementById('status').textContent.startsWith('Saved 20')")


def test_enter_on_a_focused_button_presses_that_button(page, live_server: LiveServer) -> None:  # type: ignore[no-untyped-def]
    open_app(page, live_server)
    wait_count(page, "0 / 10")
    wait_seen(page)
    page.keyboard.press("5")
    page.get_by_role("button", name="Skip").focus()
    page.keyboard.press("Enter")
    page.locator("#status", has_text="Skipped segment").wait_for()
    assert labels(live_server) == []
    # Label one, then Enter on a focused Undo undoes it instead of labelling the next clip.
    wait_seen(page)
    page.keyboard.press("9")
    page.get_by_role("button", name="Submit").click()
    wait_count(page, "1 / 10")
    assert [v for _, v in labels(live_server)] == [90.0]
    wait_seen(page)
    page.keyboard.press("4")
    page.get_by_role("button", name="Undo").focus()
    page.keyboard.press("Enter")
    wait_count(page, "0 / 10")
    page.locator("#status", has_text="Undid your label 90").wait_for()
    assert labels(live_server) == []


def test_trying_again_after_a_lost_answer_moves_on(page, live_server: LiveServer) -> None:  # type: ignore[no-untyped-def]
    open_app(page, live_server)
    wait_count(page, "0 / 10")

    def drop_answer(route) -> None:  # type: ignore[no-untyped-def]
        route.fetch()  # the server stores it ...
        route.abort("connectionreset")  # ... and its answer never arrives

    page.route("**/api/labels/progress", drop_answer)
    wait_seen(page)
    page.keyboard.press("5")
    page.keyboard.press("Enter")
    page.locator("#status.error", has_text="Connection problem").wait_for()
    assert [v for _, v in labels(live_server)] == [50.0]
    page.unroute("**/api/labels/progress")
    page.keyboard.press("Enter")  # try again, no reload: the same key, the stored label comes back
    wait_count(page, "1 / 10")
    assert "labelled" not in status(page) and status(page).startswith("Saved 50")
    assert [v for _, v in labels(live_server)] == [50.0]
    assert page.evaluate("localStorage.getItem('phirl.pending')") is None

    # Lost again, and the person changes the value before trying again: one label, the new value.
    page.route("**/api/labels/progress", drop_answer)
    wait_seen(page)
    page.keyboard.press("2")
    page.keyboard.press("Enter")
    page.locator("#status.error", has_text="Connection problem").wait_for()
    page.unroute("**/api/labels/progress")
    page.keyboard.press("3")
    page.keyboard.press("Enter")
    wait_count(page, "2 / 10")
    assert sorted(v for _, v in labels(live_server)) == [30.0, 50.0]
    with live_server.as_annotator() as c:
        mine = c.get("/api/labels/progress", params={"campaign_id": live_server.campaign_id}).json()
        newest = c.get(f"/api/labels/progress/{mine[0]['id']}").json()
    edits = [(e["old_value"], e["new_value"]) for e in newest["history"] if e["action"] == "edited"]
    assert edits == [(20.0, 30.0)]


def test_a_campaign_without_clips_is_flagged_and_takes_no_label(  # type: ignore[no-untyped-def]
    page, live_server: LiveServer, rendered: tuple[Path, Path], tmp_path: Path
) -> None:
    admin = live_server.admin
    bare = tmp_path / "noclips.hdf5"
    shutil.copy(rendered[0], bare)
    ds = admin.post("/api/datasets", json={"path": str(bare), "name": "noclips"}).raise_for_status().json()
    body = {
        "name": "Blind clips",
        "dataset_id": ds["id"],
        "demo_names": ["demo_0"],
        "members": [live_server.annotator_id],
    }
    camp = admin.post("/api/campaigns", json=body).raise_for_status().json()
    assert camp["segments_without_clip"] == 10
    assert camp["warnings"] and "no clip" in camp["warnings"][0]
    page.goto(f"{live_server.url}/?campaign={camp['id']}#token={live_server.annotator_token}")
    page.locator("#campaign-name", has_text="Blind clips").wait_for()
    page.locator("#status.error", has_text="no clip").wait_for()
    page.keyboard.press("5")
    page.keyboard.press("Enter")
    page.wait_for_timeout(300)
    assert page.locator("#submit").get_attribute("aria-disabled") == "true"
    with live_server.as_annotator() as c:
        got = c.get("/api/labels/progress", params={"campaign_id": camp["id"]}).json()
    assert got == []
