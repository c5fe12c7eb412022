"""The dashboard's Labels view (issue 19, 9): review a campaign's labels with filters, sorting and
the clip beside the row; exclude one from training with a reason and take it back; export."""

from __future__ import annotations

import csv
import io
import json
import os
from pathlib import Path

import pytest

from tests.frontend.live import ADMIN, LiveServer

pytestmark = pytest.mark.browser

SHOTS = Path(__file__).resolve().parents[2] / "docs" / "img"


def test_review_exclude_include_and_export(page, live_server: LiveServer, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    camp = live_server.campaign_id
    with live_server.as_annotator() as c:
        for value in (10.0, 95.0, 30.0):
            item = c.get("/api/queue/next", params={"campaign_id": camp}).json()
            body = {"segment_id": item["segment"]["id"], "campaign_id": camp, "value": value}
            c.post("/api/labels/progress", json=body).raise_for_status()
    page.goto(f"{live_server.url}/dashboard.html#token={ADMIN}")
    page.get_by_role("link", name="Labels").click()
    page.wait_for_function("document.getElementById('label-table').dataset.rows === '3'")
    table = page.locator("#label-table tbody tr")

    def column(n: int) -> list[str]:
        return page.locator(f"#label-table tbody tr td:nth-child({n})").all_inner_texts()

    assert column(3) == ["10", "95", "30"]  # demo order
    assert set(column(4)) == {""}  # no gap to a model: no other demo's labels to fit one on
    assert set(column(5)) == {"human"}  # the source
    page.get_by_role("button", name="Value").click()  # sort by value, then the other way
    assert column(3) == ["10", "30", "95"]
    page.get_by_role("button", name="Value").click()
    assert column(3) == ["95", "30", "10"]
    assert page.locator("th[aria-sort=descending]").inner_text() == "Value"
    page.locator("#label-filters").get_by_label("Demo").fill("no-such-demo")
    page.wait_for_function("document.getElementById('label-table').dataset.rows === '0'")
    page.locator("#label-filters").get_by_label("Demo").fill("")

    # the odd one: its clip beside the row, then excluded with a reason
    slip = table.filter(has_text="95")
    label_id = int(slip.get_attribute("data-label-id") or 0)
    page.get_by_role("button", name=f"Clip of label {label_id}").click()
    page.wait_for_function("document.getElementById('label-clip').readyState >= 2")
    page.get_by_role("button", name=f"Exclude label {label_id}").click()
    page.get_by_label("Why leave it out of training").fill("95 after 10: a slip")
    page.get_by_role("button", name="Exclude", exact=True).click()
    page.get_by_text("is left out of training").wait_for()
    table.filter(has_text="excluded: 95 after 10: a slip").wait_for()
    stored = live_server.admin.get(f"/api/labels/progress/{label_id}").json()
    assert stored["excluded"] and stored["history"][-1]["note"] == "95 after 10: a slip"
    shots = SHOTS if os.environ.get("PHIRL_UPDATE_SCREENSHOTS") else tmp_path
    page.screenshot(path=str(shots / "dashboard_labels.png"), full_page=True)
    page.get_by_label("Excluded only").check()
    page.wait_for_function("document.getElementById('label-table').dataset.rows === '1'")

    # export: JSON without the excluded label, CSV with it and why
    with page.expect_download() as saved:
        page.get_by_role("button", name="Export JSON").click()
    exported = json.loads(Path(saved.value.path()).read_text())
    assert sorted(s["end_progress"] for segs in exported.values() for s in segs) == [10.0, 30.0]
    with page.expect_download() as saved:
        page.get_by_role("button", name="Export CSV").click()
    rows = list(csv.DictReader(io.StringIO(Path(saved.value.path()).read_text())))
    assert len(rows) == 3 and {r["excluded_reason"] for r in rows} == {"", "95 after 10: a slip"}

    page.get_by_role("button", name=f"Include label {label_id}").click()
    page.get_by_text(f"Label {label_id} is used for training again.").wait_for()
    assert not live_server.admin.get(f"/api/labels/progress/{label_id}").json()["excluded"]


def test_preference_answers_are_reviewed_and_excluded_in_the_labels_view(
    page, live_server: LiveServer
) -> None:  # type: ignore[no-untyped-def]
    # issue 19, 9: a preference campaign's answers, as progress labels, can be left out with a reason
    from tests.frontend.screen import pair_campaign

    camp = pair_campaign(live_server, "Pairs to review", pairs=2)
    answered = []
    with live_server.as_annotator() as c:
        for choice in ("left", "right"):
            item = c.get("/api/queue/next-pair", params={"campaign_id": camp}).json()
            r = c.post("/api/labels/preference", json={"pair_id": item["pair_id"], "choice": choice})
            answered.append(r.raise_for_status().json()["id"])
    page.goto(f"{live_server.url}/dashboard.html#token={ADMIN}")
    page.get_by_role("link", name="Labels").click()
    page.wait_for_function("document.getElementById('answer-table').dataset.rows === '2'")
    rows = page.locator("#answer-table tbody tr")
    assert page.locator("#answer-table tbody tr td:nth-child(4)").all_inner_texts() == ["left", "right"]
    odd = answered[1]
    page.get_by_role("button", name=f"Clips of answer {odd}").click()
    page.wait_for_function("document.getElementById('answer-left-clip').readyState >= 2")
    page.wait_for_function("document.getElementById('answer-right-clip').readyState >= 2")
    page.get_by_role("button", name=f"Exclude answer {odd}").click()
    page.get_by_label("Why leave this answer out of training").fill("right, though left lifts")
    page.get_by_role("button", name="Exclude with this reason").click()
    page.get_by_text(f"Answer {odd} is left out of training").wait_for()
    rows.filter(has_text="excluded: right, though left lifts").wait_for()
    exported = live_server.admin.get(f"/api/campaigns/{camp}/preferences").json()["pairs"]
    assert [x["label"] for x in exported] == ["left"]  # training and the export leave it out
    page.get_by_label("Excluded answers only").check()
    page.wait_for_function("document.getElementById('answer-table').dataset.rows === '1'")
    page.get_by_role("button", name=f"Include answer {odd}").click()
    page.get_by_text(f"Answer {odd} is used for training again").wait_for()
    page.wait_for_function(
        "document.getElementById('answer-table').dataset.rows === '0'"
    )  # none excluded now
    exported = live_server.admin.get(f"/api/campaigns/{camp}/preferences").json()["pairs"]
    assert [x["label"] for x in exported] == ["left", "right"]


def test_the_labels_most_at_odds_with_a_progress_model_come_first(page, live_server: LiveServer) -> None:  # type: ignore[no-untyped-def]
    # issue 20: each label against a model fitted on the campaign's other demos' labels
    admin = live_server.admin
    ds = admin.get("/api/datasets").json()[0]
    body = {"name": "both", "dataset_id": ds["id"], "fraction": 1.0, "members": [live_server.annotator_id]}
    camp = admin.post("/api/campaigns", json=body).json()["id"]
    with live_server.as_annotator() as c:
        for _ in range(20):
            item = c.get("/api/queue/next", params={"campaign_id": camp}).json()
            value = 10.0 * (item["segment"]["index"] + 1)
            if item["demo"]["name"] == "demo_1" and item["segment"]["index"] == 1:
                value = 100.0  # a slip: 100 at the second of ten segments
            body = {"segment_id": item["segment"]["id"], "campaign_id": camp, "value": value}
            c.post("/api/labels/progress", json=body).raise_for_status()
    gaps = admin.get(f"/api/campaigns/{camp}/model-gaps").json()["labels"]
    assert len(gaps) == 20
    page.goto(f"{live_server.url}/dashboard.html#token={ADMIN}")
    page.get_by_role("link", name="Labels").click()
    page.locator("#label-filters").get_by_label("Campaign").select_option(label="both")
    page.wait_for_function("document.getElementById('label-table').dataset.rows === '20'")
    page.get_by_role("button", name="Gap to model").click()
    first = page.locator("#label-table tbody tr").first.locator("td").all_inner_texts()
    assert first[0] == "demo_1, segment 2" and first[2] == "100"
    worst = max(gaps.values(), key=lambda g: abs(g["gap"]))
    assert first[3].startswith(f"+{worst['gap']:.1f}")
    # annotators never see a model's opinion
    with live_server.as_annotator() as c:
        assert c.get(f"/api/campaigns/{camp}/model-gaps").status_code == 403
