"""The dashboard's experiments view with a real worker: submit a grid, follow it, read its report."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from tests.frontend.live import ADMIN, LiveServer

pytestmark = [pytest.mark.browser, pytest.mark.slow]


def test_submit_a_grid_follow_it_and_read_the_report(page, live_server: LiveServer, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    with live_server.as_annotator() as c:  # demo_0 fully labelled, so phirl has labels to align to
        for value in range(10, 101, 10):
            item = c.get("/api/queue/next", params={"campaign_id": live_server.campaign_id}).json()
            body = {
                "segment_id": item["segment"]["id"],
                "campaign_id": live_server.campaign_id,
                "value": value,
            }
            assert c.post("/api/labels/progress", json=body).status_code == 201
    env = {
        **os.environ,
        "PHIRL_DATA_DIR": str(tmp_path / "data"),
        "PHIRL_DATABASE_URL": f"sqlite:///{tmp_path / 'phirl.db'}",
    }
    log = open(tmp_path / "worker.log", "w")  # noqa: SIM115
    worker = subprocess.Popen(
        [sys.executable, "-m", "backend.cli", "worker"], env=env, stdout=log, stderr=log
    )
    try:
        page.goto(f"{live_server.url}/dashboard.html?token={ADMIN}")
        page.get_by_role("link", name="Experiments").click()
        form = page.locator("#new-experiment")
        form.locator("[name=dataset_id_0] option").first.wait_for(state="attached")
        form.get_by_label("Name").fill("ui grid")
        form.get_by_label("Steps per run").fill("512")
        form.get_by_label("Seeds (0 .. n-1)").fill("1")
        form.get_by_label("Annotated shares (%, the first is phirl's default)").fill("50")
        form.get_by_label("delta").check()

        # phirl without a progress campaign: the API's reason on screen, nothing queued
        form.get_by_role("button", name="Submit experiment").click()
        page.get_by_text("give campaign_id").wait_for()
        assert live_server.admin.get("/api/experiments").json() == []

        form.get_by_label("Labels from campaign").select_option(str(live_server.campaign_id))
        form.get_by_role("button", name="Submit experiment").click()
        page.get_by_text("runs.").wait_for()
        exp = live_server.admin.get("/api/experiments").json()[0]
        assert {(r["variant"], r["seed"]) for r in exp["runs"]} == {
            ("phirl", 0),
            ("phirl-no-delta", 0),
            ("airl", 0),
        }
        spec = live_server.admin.get(f"/api/jobs/{exp['runs'][0]['job_id']}").json()["spec"]
        assert spec["steps"] == 512 and spec["annotated_fraction"] == 0.5

        row = page.locator(f"#experiments tbody tr[data-experiment-id='{exp['id']}']")
        row.wait_for()
        page.get_by_role("button", name=f"Report of experiment {exp['id']}").click()
        page.wait_for_function(
            "id => document.querySelector(`#experiments tr[data-experiment-id='${id}']`)"
            "?.dataset.finished === '3'",
            arg=exp["id"],
            timeout=180_000,
        )
        # the open report follows the runs as they finish: three rows and the figure
        page.wait_for_function("document.getElementById('report').dataset.rows === '3'", timeout=30_000)
        # the figure drawn from those three rows (an older, slower request must not overwrite it)
        page.wait_for_function(
            "(f => f.dataset.rows === '3' && f.complete && f.naturalWidth > 100)"
            "(document.getElementById('report-figure'))"
        )
        text = page.locator("#report").inner_text()
        assert "phirl-no-delta" in text and "airl" in text and "3 succeeded" in row.inner_text()
        report = live_server.admin.get(f"/api/experiments/{exp['id']}/report").json()
        phirl = next(r for r in report["rows"] if r["variant"] == "phirl")
        assert f"{phirl['return_mean']:.1f} +- 0.0" in text
        assert "100.0%" in row.inner_text()  # every run finished
        # a run's job links to its experiment
        run_job = exp["runs"][0]["job_id"]
        page.get_by_role("link", name="Jobs").click()
        job_row = page.locator(f"#jobs tbody tr[data-job-id='{run_job}']")
        job_row.get_by_role("link", name=f"experiment {exp['id']}").click()
        assert page.url.endswith("#experiments")
        page.locator("#report-title", has_text="ui grid").wait_for()
    finally:
        worker.terminate()
        worker.wait(timeout=20)
        log.close()
