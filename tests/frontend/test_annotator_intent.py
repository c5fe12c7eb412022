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
from tests.frontend.screen import (
    answers,
    count,
    drop_replies,
    labels,
    open_app,
    pair_campaign,
    wait_count,
    wait_said,
    wait_seen,
)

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
    page.locator("#status", has_text="again to keep 30").wait_for()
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
    page.locator("#status", has_text="again to keep 40").wait_for()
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
    page.wait_for_timeout(400)  # a person looking at the first frame, then giving a value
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
    # The slowest rate Chromium plays (1/16): the segment's end frame is then over a second away.
    # Where the clip was when the screen became ready is recorded at that moment, in the page.
    page.add_init_script(
        """
        document.addEventListener('loadedmetadata', e => { e.target.playbackRate = 1 / 16; }, true);
        document.addEventListener('playing', () => { window.__playingAt ??= performance.now(); }, true);
        document.addEventListener('DOMContentLoaded', () => {
          const section = document.getElementById('annotate');
          if (!section) return;
          new MutationObserver(() => {
            if (section.dataset.ready !== 'true' || window.__readyAt) return;
            const v = document.getElementById('clip');
            window.__readyAt = {time: v.currentTime, duration: v.duration,
                                after_ms: performance.now() - window.__playingAt};
          }).observe(section, {attributes: true, attributeFilter: ['data-ready']});
        });
        """
    )
    page.goto(f"{live_server.url}/?campaign={camp['id']}#token={live_server.annotator_token}")
    page.locator("#campaign-name", has_text="Dwell").wait_for()
    wait_seen(page)
    at = page.evaluate("window.__readyAt")
    # Ready before the last frame (the end rule takes the last 1.5 frames), and not before the
    # dwell has passed since the clip began to play.
    assert at["duration"] - at["time"] > 1.5 / 20 and at["after_ms"] >= 295, at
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

    drop_replies(page, "**/api/labels/progress")  # stored by the server, the reply lost
    wait_seen(page)
    page.keyboard.press("5")
    page.keyboard.press("Enter")
    wait_said(page, "Connection problem", error=True)
    assert [v for _, v in labels(live_server)] == [50.0]
    page.unroute("**/api/labels/progress")
    page.keyboard.press("Enter")  # try again, no reload: the same key, the stored label comes back
    wait_count(page, "1 / 10")
    assert "labelled" not in status(page) and status(page).startswith("Saved 50")
    assert [v for _, v in labels(live_server)] == [50.0]
    assert page.evaluate("localStorage.getItem('phirl.pending')") is None

    # Lost again, and the person changes the value before trying again: one label, the new value.
    drop_replies(page, "**/api/labels/progress")
    wait_seen(page)
    page.keyboard.press("2")
    page.keyboard.press("Enter")
    wait_said(page, "Connection problem", error=True)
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
    # nothing here can be judged: the screen says so and why, instead of offering blind segments
    page.get_by_text("All done").wait_for()
    assert "10 segment(s) have no clip yet" in page.locator("#done-note").inner_text()
    page.keyboard.press("5")
    page.keyboard.press("Enter")
    page.wait_for_timeout(300)
    with live_server.as_annotator() as c:
        got = c.get("/api/labels/progress", params={"campaign_id": camp["id"]}).json()
    assert got == []


def test_preference_mode_a_held_enter_or_space_answers_nothing(page, live_server: LiveServer) -> None:  # type: ignore[no-untyped-def]
    camp = pair_campaign(live_server)
    page.goto(f"{live_server.url}/?campaign={camp}#token={live_server.annotator_token}")
    wait_count(page, "0 / 3")
    wait_seen(page, "prefer")
    hold_enter(page, seconds=1.0)
    page.keyboard.press(" ")  # Space plays or pauses both clips; it is not an answer
    page.wait_for_timeout(300)
    assert answers(live_server, camp) == [] and count(page) == "0 / 3"
    assert page.evaluate("document.getElementById('left-clip').paused")
    page.keyboard.press("2")
    wait_count(page, "1 / 3")
    assert answers(live_server, camp) == ["right"]


def test_a_retried_preference_answer_stores_the_choice_made_last(page, live_server: LiveServer) -> None:  # type: ignore[no-untyped-def]
    camp = pair_campaign(live_server)
    page.goto(f"{live_server.url}/?campaign={camp}#token={live_server.annotator_token}")
    wait_count(page, "0 / 3")
    wait_seen(page, "prefer")

    drop_replies(page, "**/api/labels/preference")  # stored by the server, the reply lost
    page.keyboard.press("1")  # stored as "left"; the reply is lost
    wait_said(page, "Connection problem", error=True)
    page.unroute("**/api/labels/preference")
    page.keyboard.press("2")  # the person now says "right"
    wait_count(page, "1 / 3")
    assert answers(live_server, camp) == ["right"]
    page.locator("#status", has_text="Answered right").wait_for()


def test_a_lost_answer_stays_with_its_own_campaign(page, live_server: LiveServer) -> None:  # type: ignore[no-untyped-def]
    ds = live_server.admin.get("/api/datasets").json()[0]
    body = {
        "name": "Second",
        "dataset_id": ds["id"],
        "demo_names": ["demo_0"],
        "members": [live_server.annotator_id],
    }
    second = live_server.admin.post("/api/campaigns", json=body).raise_for_status().json()["id"]
    open_app(page, live_server)
    wait_count(page, "0 / 10")

    drop_replies(page, "**/api/labels/progress")  # stored by the server, the reply lost
    wait_seen(page)
    page.keyboard.press("5")
    page.keyboard.press("Enter")
    wait_said(page, "Connection problem", error=True)
    page.unroute("**/api/labels/progress")
    # (the old item's "ready" must not pass for the new campaign's: mark it, and wait for the new)
    page.evaluate("document.getElementById('annotate').dataset.ready = 'before the switch'")
    page.get_by_label("Campaign").select_option(str(second))
    page.locator("#campaign-name", has_text="Second").wait_for()
    wait_count(page, "0 / 10")
    wait_seen(page)
    page.keyboard.press("8")
    page.keyboard.press("Enter")
    wait_count(page, "1 / 10")
    with live_server.as_annotator() as c:
        first = c.get("/api/labels/progress", params={"campaign_id": live_server.campaign_id}).json()
        theirs = c.get("/api/labels/progress", params={"campaign_id": second}).json()
    assert [x["value"] for x in first] == [50.0] and [x["value"] for x in theirs] == [80.0]


def test_enter_in_the_number_box_takes_only_a_typed_number(page, live_server: LiveServer) -> None:  # type: ignore[no-untyped-def]
    ds = live_server.admin.get("/api/datasets").json()[0]
    body = {
        "name": "Empty",
        "dataset_id": ds["id"],
        "demo_names": ["demo_1"],
        "members": [live_server.annotator_id],
        "slider_start": "empty",
    }
    camp = live_server.admin.post("/api/campaigns", json=body).raise_for_status().json()["id"]
    page.goto(f"{live_server.url}/?campaign={camp}#token={live_server.annotator_token}")
    wait_count(page, "0 / 10")
    wait_seen(page)
    box = page.get_by_label("Progress value")
    box.click()
    box.press("Enter")  # empty: refused, nothing stored
    page.locator("#status.error", has_text="Type a value").wait_for()
    box.fill("45")
    box.press("Enter")
    wait_count(page, "1 / 10")
    with live_server.as_annotator() as c:
        assert [x["value"] for x in c.get("/api/labels/progress", params={"campaign_id": camp}).json()] == [
            45.0
        ]


def test_a_digit_right_after_enter_is_not_the_next_clip_s_value(page, live_server: LiveServer) -> None:  # type: ignore[no-untyped-def]
    open_app(page, live_server)
    wait_count(page, "0 / 10")
    wait_seen(page)
    page.keyboard.press("3")
    page.keyboard.press("Enter")
    page.wait_for_timeout(40)
    page.keyboard.press("7")  # meant for the clip just labelled, not the (preloaded) next one
    wait_count(page, "1 / 10")
    wait_seen(page)
    assert page.get_by_label("Progress value").input_value() == "30"  # the starting value, not 70
    page.keyboard.press("Enter")
    page.locator("#status", has_text="again to keep 30").wait_for()
    assert [v for _, v in labels(live_server)] == [30.0]


def test_undo_after_a_lost_answer_takes_back_that_label(page, live_server: LiveServer) -> None:  # type: ignore[no-untyped-def]
    open_app(page, live_server)
    wait_count(page, "0 / 10")

    drop_replies(page, "**/api/labels/progress")  # stored by the server, the reply lost
    wait_seen(page)
    page.keyboard.press("5")
    page.keyboard.press("Enter")
    wait_said(page, "Connection problem", error=True)
    page.unroute("**/api/labels/progress")
    page.keyboard.press("u")  # settles the lost answer, then undoes it
    page.locator("#status", has_text="Undid your label 50").wait_for()
    assert labels(live_server) == []
    wait_seen(page)
    page.keyboard.press("6")
    page.keyboard.press("Enter")
    wait_count(page, "1 / 10")
    assert [v for _, v in labels(live_server)] == [60.0]


def test_lead_in_without_the_demo_s_clip_falls_back_to_the_segment_s(page, live_server: LiveServer) -> None:  # type: ignore[no-untyped-def]
    page.route("**/api/demos/*/clip", lambda route: route.fulfill(status=404, body="no clip"))
    open_app(page, live_server)
    wait_count(page, "0 / 10")
    wait_seen(page)
    page.get_by_role("button", name="1 s lead-in").click()
    page.locator("#status", has_text="playing the segment's own clip").wait_for()
    assert page.get_by_role("button", name="Segment").get_attribute("aria-pressed") == "true"
    wait_seen(page)
    page.keyboard.press("4")
    page.keyboard.press("Enter")
    wait_count(page, "1 / 10")


def test_a_mode_left_behind_does_not_count_for_the_next_one(page, live_server: LiveServer) -> None:  # type: ignore[no-untyped-def]
    camp = pair_campaign(live_server, "Slow pairs")
    # the pair's clips play at 1/16 speed: their ends are seconds away
    page.add_init_script(
        "document.addEventListener('loadedmetadata', e => { if (e.target.id !== 'clip')"
        " e.target.playbackRate = 0.0625; }, true)"
    )
    open_app(page, live_server)
    wait_count(page, "0 / 10")
    wait_seen(page)  # the progress clip keeps looping ...
    page.get_by_label("Campaign").select_option(str(camp))
    page.locator("#campaign-name", has_text="Slow pairs").wait_for()
    wait_count(page, "0 / 3")
    page.wait_for_timeout(1000)  # ... and must not make the slow pair count as seen
    assert page.evaluate("document.getElementById('prefer').dataset.ready") == "false"
    assert page.evaluate("!document.getElementById('clip').getAttribute('src')")  # stopped, emptied
    page.keyboard.press("2")
    page.wait_for_timeout(200)
    assert answers(live_server, camp) == []


def test_default_instructions_follow_the_campaign_s_mode(page, live_server: LiveServer) -> None:  # type: ignore[no-untyped-def]
    camp = pair_campaign(live_server)
    page.goto(f"{live_server.url}/?campaign={camp}#token={live_server.annotator_token}")
    wait_count(page, "0 / 3")
    page.keyboard.press("?")
    page.get_by_role("dialog", name="How to judge").wait_for()
    text = page.locator("#instructions-text").inner_text()
    assert "Left (1)" in text and "slider" not in text


def test_an_annotator_in_no_campaign_is_told_so_and_can_sign_out(page, live_server: LiveServer) -> None:  # type: ignore[no-untyped-def]
    body = {"name": "new", "role": "annotator"}
    who = live_server.admin.post("/api/annotators", json=body).raise_for_status().json()
    page.goto(f"{live_server.url}/#token={who['token']}")
    page.locator("#status.error", has_text="not in any campaign").wait_for()
    page.get_by_role("button", name="Sign out").click()
    page.locator("#sign-in").wait_for()
    assert page.evaluate("localStorage.getItem('phirl.token')") is None
