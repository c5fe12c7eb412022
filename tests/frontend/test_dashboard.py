"""The researcher dashboard in headless Chromium: create a campaign, watch its coverage move."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from tests.frontend.live import ADMIN, LiveServer, tab_through

pytestmark = pytest.mark.browser

SHOTS = Path(__file__).resolve().parents[2] / "docs" / "img"


def test_researcher_creates_a_campaign_and_sees_coverage_move(
    page, live_server: LiveServer, tmp_path: Path
) -> None:  # type: ignore[no-untyped-def]
    page.goto(f"{live_server.url}/dashboard.html?token={ADMIN}")
    page.get_by_role("heading", name="Campaigns").wait_for()
    assert "token=" not in page.url
    page.get_by_role("link", name="Datasets").click()  # one view at a time, named in the address
    page.locator("#datasets tbody tr", has_text="fl2").wait_for()
    assert page.url.endswith("#datasets") and not page.locator("#campaigns").is_visible()
    page.go_back()
    page.get_by_role("heading", name="Campaigns").wait_for()

    form = page.locator("#new-campaign")
    form.get_by_label("Name").fill("Half the demos")
    form.get_by_label("Share of demos (%)").fill("50")
    form.get_by_role("checkbox", name="ann", exact=True).check()  # members by name
    form.get_by_role("button", name="Create campaign").click()
    row = page.locator("#campaigns tbody tr", has_text="Half the demos")
    row.wait_for()
    assert "0.0%" in row.inner_text()
    created = [c for c in live_server.admin.get("/api/campaigns").json() if c["name"] == "Half the demos"]
    assert len(created) == 1 and len(created[0]["demo_ids"]) == 1
    assert created[0]["member_ids"] == [live_server.annotator_id] and created[0]["blind"] is True

    # the annotator labels two of its ten segments; the dashboard's coverage follows (5 s refresh)
    with live_server.as_annotator() as c:
        for value in (30.0, 60.0):
            item = c.get("/api/queue/next", params={"campaign_id": created[0]["id"]}).json()
            body = {"segment_id": item["segment"]["id"], "campaign_id": created[0]["id"], "value": value}
            assert c.post("/api/labels/progress", json=body).status_code == 201
    page.wait_for_function(
        "[...document.querySelectorAll('#campaigns tbody tr')].some("
        "r => r.textContent.includes('Half the demos') && r.textContent.includes('20.0%'))",
        timeout=15_000,
    )
    # agreement: the heatmap has the campaign's demo with two labelled cells; the fits table one row
    page.get_by_role("button", name="Agreement of Half the demos").click()
    page.locator("#agreement-title", has_text="Half the demos").wait_for()
    assert "at least two annotators" in page.locator("#alpha").inner_text()
    heat = page.locator("#heatmap tr").nth(1)
    assert [t for t in heat.locator("td").all_inner_texts()[1:] if t] == ["1", "1"]
    assert page.locator("#fits tbody tr").count() == 1
    # the demo view: its clip, and both labels drawn under the timeline
    heat.get_by_role("button").click()
    page.locator("#demo-view:not([hidden])").wait_for()
    page.wait_for_function("document.getElementById('timeline').dataset.labels === '2'")
    page.wait_for_function("document.getElementById('demo-clip').readyState >= 2")
    legend = page.locator("#timeline .u-legend").inner_text()
    assert "ann" in legend  # the annotator's series, drawn with the chart library
    from tests.frontend.test_accessibility import audit

    assert audit(page) == []  # the agreement and demo views open, their charts included
    # a bad form is refused with the server's message, and nothing is created
    form.get_by_label("Name").fill("Nobody's")
    form.get_by_label("Example for 0 (demo:segment)").fill("demo_99:1")
    form.get_by_role("button", name="Create campaign").click()
    page.locator("#status.error").wait_for()
    assert not [c for c in live_server.admin.get("/api/campaigns").json() if c["name"] == "Nobody's"]
    # every control is reachable with Tab and shows where the focus is
    stops = tab_through(page)
    assert all(outline != "none" for _, outline in stops), stops
    reached = {name for name, _ in stops}
    for wanted in (
        "Agreement of Half the demos",
        "name",
        "dataset_id",
        "members",
        "Create campaign",
        "People",
    ):
        assert wanted in reached, reached
    shots = SHOTS if os.environ.get("PHIRL_UPDATE_SCREENSHOTS") else tmp_path
    shots.mkdir(parents=True, exist_ok=True)
    page.screenshot(path=str(shots / "dashboard.png"), full_page=True)


def test_a_dataset_still_importing_is_marked_and_offered_to_no_form(
    page, live_server: LiveServer, tmp_path: Path
) -> None:  # type: ignore[no-untyped-def]
    # issue 17, 5: a large file is imported by a worker; until then nothing may build on it
    from backend.db.session import make_engine, make_session_factory, session_scope
    from backend.services.datasets import reserve_dataset

    with session_scope(make_session_factory(make_engine(f"sqlite:///{tmp_path / 'phirl.db'}"))) as session:
        reserve_dataset(session, "big-import").import_job_id = 7
    page.goto(f"{live_server.url}/dashboard.html#token={ADMIN}")
    page.get_by_role("link", name="Datasets").click()
    row = page.locator("#datasets tbody tr", has_text="big-import")
    row.wait_for()
    assert "importing, job 7" in row.inner_text()
    for select in ("#new-campaign [name=dataset_id]", "#new-job [name=dataset_id]"):
        offered = page.locator(f"{select} option").all_inner_texts()
        assert "big-import" not in offered and "fl2" in offered, (select, offered)


def test_no_view_is_wider_than_a_laptop_or_a_tablet(page, live_server: LiveServer) -> None:  # type: ignore[no-untyped-def]
    # issue 19, 13: the job form's "Labelled by" select was 1317 px wide; agreement buttons were cut
    page.goto(f"{live_server.url}/dashboard.html#token={ADMIN}")
    page.get_by_role("button", name="Agreement of Lift progress").click()
    page.locator("#agreement:not([hidden])").wait_for()
    # issue 20's campaign views too: the queue's choices and the gold panel with its chart
    page.get_by_role("button", name="Queue of Lift progress").click()
    page.locator("#choices:not([hidden])").wait_for()
    page.get_by_role("button", name="Gold of Lift progress").click()
    page.locator("#gold:not([hidden])").wait_for()
    for width in (1280, 768):
        page.set_viewport_size({"width": width, "height": 900})
        for view in ("campaigns", "people", "labels", "datasets", "jobs", "experiments"):
            page.goto(f"{live_server.url}/dashboard.html#{view}")
            page.locator(f"[data-view={view}]:not([hidden])").first.wait_for()
            page.locator("#people tbody tr").first.wait_for(state="attached")  # a refresh drew it
            wide = page.evaluate(
                "W => [...document.querySelectorAll('body *')].filter(e => e.getBoundingClientRect().right"
                " > W + 1).map(e => `${e.tagName}#${e.id} ${Math.round(e.getBoundingClientRect().right)}`)",
                width,
            )
            assert page.evaluate("document.documentElement.scrollWidth") <= width and not wide, (
                width,
                view,
                wide,
            )


def test_forms_follow_the_method_and_a_preference_campaign_has_its_pairs(
    page, live_server: LiveServer
) -> None:  # type: ignore[no-untyped-def]
    # issue 19, 12-13: the job form's campaigns follow the algorithm; preference pairs and coverage
    page.goto(f"{live_server.url}/dashboard.html#token={ADMIN}")
    form = page.locator("#new-campaign")
    form.get_by_label("Name").fill("Which is further")
    form.get_by_label("Mode").select_option("preference")
    form.get_by_label("Pairs to judge (preferences)").fill("7")
    form.get_by_label("Labels per item (k)").fill("2")
    form.get_by_role("button", name="Create campaign").click()
    row = page.locator("#campaigns tbody tr", has_text="Which is further")
    row.wait_for()
    assert "0.0%" in row.inner_text()  # preference campaigns show coverage too
    made = next(c for c in live_server.admin.get("/api/campaigns").json() if c["name"] == "Which is further")
    assert live_server.admin.get(f"/api/campaigns/{made['id']}/coverage").json()["wanted"] == 14  # 7 x k

    page.get_by_role("link", name="Jobs").click()
    job = page.locator("#new-job")
    job.locator(f"[name=preference_campaign_id] option[value='{made['id']}']").wait_for(state="attached")
    expected = {
        "phirl": (str(live_server.campaign_id), ""),
        "airl": ("", ""),
        "airlpref": ("", str(made["id"])),
        "ppo": ("", ""),
    }
    for algo, (progress, preference) in expected.items():
        job.get_by_label("Algorithm").select_option(algo)
        assert job.get_by_label("Labels from campaign").input_value() == progress, algo
        assert job.get_by_label("Preferences from campaign").input_value() == preference, algo


def test_an_active_campaign_from_the_form_shows_its_queue_and_reasons(page, live_server: LiveServer) -> None:  # type: ignore[no-untyped-def]
    # issue 20: "Which demos: active" reaches the API; the Queue view lists the demos with why
    page.goto(f"{live_server.url}/dashboard.html#token={ADMIN}")
    form = page.locator("#new-campaign")
    form.get_by_label("Name").fill("Chosen as we go")
    form.get_by_label("Share of demos (%)").fill("100")
    form.get_by_label("Which demos (progress)").select_option("active")
    form.get_by_role("button", name="Create campaign").click()
    row = page.locator("#campaigns tbody tr", has_text="Chosen as we go")
    row.wait_for()
    made = next(c for c in live_server.admin.get("/api/campaigns").json() if c["name"] == "Chosen as we go")
    assert made["selection"] == "active" and made["budget"] == 2 and len(made["demo_ids"]) == 2
    assert "2 of 2 (active)" in row.inner_text()
    page.get_by_role("button", name="Queue of Chosen as we go").click()
    page.locator("#choices-title", has_text="Chosen as we go").wait_for()
    rows = page.locator("#choices-table tbody tr")
    assert rows.count() == 2
    first = rows.nth(0).locator("td").all_inner_texts()
    assert first[0] == "1" and first[2] == "random" and first[4] == "0" and first[5] == "0 of 10"
    from tests.frontend.test_accessibility import audit

    assert audit(page) == []


def test_gold_from_the_researcher_s_labels_scores_the_annotator(page, live_server: LiveServer) -> None:  # type: ignore[no-untyped-def]
    # issue 20, quality control: the researcher's own labels become gold; the annotator is scored
    admin, cid = live_server.admin, live_server.campaign_id
    me = admin.get("/api/me").json()
    segments = admin.get(
        f"/api/demos/{admin.get(f'/api/campaigns/{cid}').json()['demo_ids'][0]}/segments"
    ).json()
    for seg in segments[:4]:
        body = {"segment_id": seg["id"], "campaign_id": cid, "value": 10.0 * (seg["index"] + 1)}
        assert admin.post("/api/labels/progress", json=body).status_code == 201
    page.goto(f"{live_server.url}/dashboard.html#token={ADMIN}")
    page.get_by_role("button", name=f"Gold of {admin.get(f'/api/campaigns/{cid}').json()['name']}").click()
    form = page.locator("#gold-form")
    form.get_by_label("Reference labels from").select_option(label=me["name"])
    form.get_by_label("Share of each queue that is gold (%)").fill("20")
    form.get_by_role("button", name="Save gold").click()
    page.locator("#gold-summary", has_text="4 gold items; 20%").wait_for()
    assert admin.get(f"/api/campaigns/{cid}").json()["gold_rate"] == 0.2
    # the annotator labels two of the gold segments 15 too high; the table and the chart show it
    with live_server.as_annotator() as c:
        for seg in segments[:2]:
            body = {"segment_id": seg["id"], "campaign_id": cid, "value": 10.0 * (seg["index"] + 1) + 15}
            assert c.post("/api/labels/progress", json=body).status_code == 201
    form.get_by_role("button", name="Save gold").click()  # saving again redraws the view
    row = page.locator("#gold-table tbody tr", has_text="ann")
    row.wait_for()
    assert row.locator("td").all_inner_texts()[1:4] == ["2", "15.0", "15.0"]
    # one line: the researcher's own labels, the reference, are not scored against themselves
    page.wait_for_function("document.getElementById('gold-drift').dataset.series === '1'")
    assert "ann" in page.locator("#gold-drift .u-legend").inner_text()
    assert page.locator("#gold-drift-table tbody tr").all_inner_texts()[0].split("\t")[:3] == [
        "ann",
        "1-2",
        "15.0",
    ]
    from tests.frontend.test_accessibility import audit

    assert audit(page) == []


def test_reference_files_become_gold_from_the_dashboard(
    page, live_server: LiveServer, tmp_path: Path
) -> None:  # type: ignore[no-untyped-def]
    # issue 20: a researcher gives the paper's reference format (one demo_N.json per demo) as gold
    import json

    admin, cid = live_server.admin, live_server.campaign_id
    campaign = admin.get(f"/api/campaigns/{cid}").json()
    names = {d["id"]: d["name"] for d in admin.get(f"/api/datasets/{campaign['dataset_id']}/demos").json()}
    demo_id = campaign["demo_ids"][0]
    segments = admin.get(f"/api/demos/{demo_id}/segments").json()
    good = tmp_path / f"{names[demo_id]}.json"
    good.write_text(
        json.dumps(
            [
                {
                    "start_step": s["start_frame"],
                    "end_step": s["end_frame"],
                    "start_progress": 0,
                    "end_progress": 10 * s["index"] + 7,
                }
                for s in segments
            ]
        )
    )
    broken = tmp_path / "broken.json"
    broken.write_text("{not json")
    one_segment = tmp_path / "one_segment.json"  # a segment object, not a list of them
    one_segment.write_text(
        json.dumps({"start_step": 0, "end_step": 5, "start_progress": 0, "end_progress": 5})
    )
    both = tmp_path / "all.json"  # the {demo: [segments]} form, holding the same demo again
    both.write_text(json.dumps({names[demo_id]: json.loads(good.read_text())}))
    page.goto(f"{live_server.url}/dashboard.html#token={ADMIN}")
    page.get_by_role("button", name=f"Gold of {campaign['name']}").click()
    form = page.locator("#gold-form")
    files = form.get_by_label("Reference JSON files (optional)")
    files.set_input_files([str(good), str(broken)])
    form.get_by_role("button", name="Save gold").click()
    page.locator("#status", has_text="broken.json is not JSON").wait_for()
    files.set_input_files([str(one_segment)])
    form.get_by_role("button", name="Save gold").click()
    page.locator("#status", has_text="one_segment.json: expected a list of segments").wait_for()
    files.set_input_files([str(good), str(both)])
    form.get_by_role("button", name="Save gold").click()
    page.locator("#status", has_text=f"{names[demo_id]} is in both {good.name} and all.json").wait_for()
    assert admin.get(f"/api/campaigns/{cid}/gold").json() == []  # nothing sent
    files.set_input_files([str(both)])  # the object form alone is taken
    form.get_by_role("button", name="Save gold").click()
    page.locator("#gold-summary", has_text="10 gold items").wait_for()
    admin.delete(f"/api/campaigns/{cid}/gold/{segments[0]['id']}")
    files.set_input_files([str(good)])
    form.get_by_label("Share of each queue that is gold (%)").fill("10")
    form.get_by_role("button", name="Save gold").click()
    page.locator("#gold-summary", has_text="10 gold items; 10%").wait_for()
    gold = {g["segment_id"]: g["value"] for g in admin.get(f"/api/campaigns/{cid}/gold").json()}
    assert gold == {s["id"]: 10.0 * s["index"] + 7 for s in segments}
    assert files.evaluate("el => el.files.length") == 0  # saved: not sent again with the next save
    files.focus()  # the file field is reached and labelled like the rest of the form
    assert page.evaluate("document.activeElement.name") == "reference"
    from tests.frontend.test_accessibility import audit

    assert audit(page) == []


def test_upload_a_dataset_and_render_its_clips_from_the_dashboard(
    page, live_server: LiveServer, tmp_path: Path
) -> None:  # type: ignore[no-untyped-def]
    # issue 19: a researcher's day without curl starts with demonstrations
    from phirl.demos.generate import generate_fastlift
    from phirl.demos.hdf5 import write_dataset

    demos = tmp_path / "my_demos.hdf5"
    write_dataset(demos, generate_fastlift("mh", 4, seed=7))
    page.goto(f"{live_server.url}/dashboard.html#token={ADMIN}")
    page.get_by_role("link", name="Datasets").click()
    form = page.locator("#upload-dataset")
    form.get_by_label("Demonstrations (robomimic HDF5)").set_input_files(str(demos))
    form.get_by_role("button", name="Upload").click()
    page.get_by_text("Dataset my_demos registered: 4 demos.").wait_for()
    row = page.locator("#datasets tbody tr", has_text="my_demos")
    row.wait_for()
    made = next(d for d in live_server.admin.get("/api/datasets").json() if d["name"] == "my_demos")
    assert made["num_demos"] == 4
    page.get_by_role("button", name="Render clips of my_demos").click()
    page.get_by_text("queued for my_demos").wait_for()
    job = live_server.admin.get("/api/jobs").json()[0]
    assert job["kind"] == "render" and job["spec"]["dataset_id"] == made["id"]
    form.get_by_label("Demonstrations (robomimic HDF5)").set_input_files(str(demos))  # the same name
    form.get_by_role("button", name="Upload").click()
    page.locator("#status.error").wait_for()  # refused with the server's reason
    assert "my_demos" in page.locator("#status").inner_text()
