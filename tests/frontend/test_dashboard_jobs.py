"""The dashboard's jobs view with a real worker: a job's progress and learning curve; cancel."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from tests.frontend.live import ADMIN, LiveServer

pytestmark = [pytest.mark.browser, pytest.mark.slow]

SHOTS = Path(__file__).resolve().parents[2] / "docs" / "img"


def wait_status(page, job_id: int, status: str, timeout: int) -> None:  # type: ignore[no-untyped-def]
    """Wait until the jobs table shows ``status`` for ``job_id`` (it refreshes every 5 s)."""
    page.wait_for_function(
        "([id, s]) => document.querySelector(`#jobs tr[data-job-id='${id}']`)?.dataset.status === s",
        arg=[job_id, status],
        timeout=timeout,
    )


def test_jobs_list_curve_submit_and_cancel(page, live_server: LiveServer, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    env = {
        **os.environ,
        "PHIRL_DATA_DIR": str(tmp_path / "data"),
        "PHIRL_DATABASE_URL": f"sqlite:///{tmp_path / 'phirl.db'}",
    }
    log = open(tmp_path / "worker.log", "w")  # noqa: SIM115
    cmd = [sys.executable, "-m", "backend.cli", "worker"]
    worker = subprocess.Popen(cmd, env=env, stdout=log, stderr=log)
    try:
        admin = live_server.admin
        ds = admin.get("/api/datasets").json()[0]
        tiny = {
            "kind": "train",
            "algo": "airl",
            "dataset_id": ds["id"],
            "steps": 512,
            "n_envs": 2,
            "eval_episodes": 2,
            "ppo": {"n_steps": 128, "batch_size": 64, "n_epochs": 1},
        }
        job_id = admin.post("/api/jobs", json=tiny).raise_for_status().json()["id"]
        page.goto(f"{live_server.url}/dashboard.html?token={ADMIN}")
        page.get_by_role("link", name="Jobs").click()
        assert page.url.endswith("/dashboard.html#jobs")
        row = page.locator(f"#jobs tbody tr[data-job-id='{job_id}']")
        row.wait_for()
        wait_status(page, job_id, "succeeded", 90_000)
        assert "return" in row.inner_text() and "100.0%" in row.inner_text()
        what = row.locator("td").nth(1).inner_text()
        assert "train airl" in what and "fl2" in what and "512 steps" in what and "seed 0" in what
        assert row.locator("td").nth(3).inner_text()  # when it started
        with page.expect_download() as saved:  # its files, fetched with the token
            page.get_by_role("button", name=f"Reward net of job {job_id}").click()
        assert saved.value.suggested_filename == f"job{job_id}-reward_net.pt"
        assert Path(saved.value.path()).stat().st_size > 1000
        page.get_by_role("button", name=f"Learning curve of job {job_id}").click()
        page.wait_for_function("Number(document.getElementById('curve').dataset.rounds) >= 2")
        legend = page.locator("#curve .u-legend").all_inner_texts()
        assert len(legend) == 2  # returns; the learner's diagnostics
        assert "training return" in legend[0] and "discriminator accuracy" in legend[1]
        assert "accuracy" in page.locator("#curve").inner_text()  # the right axis is labelled
        from tests.frontend.test_accessibility import audit

        assert audit(page) == []  # the jobs view with its charts
        shots = SHOTS if os.environ.get("PHIRL_UPDATE_SCREENSHOTS") else tmp_path
        page.screenshot(path=str(shots / "dashboard_jobs.png"), full_page=True)

        # evaluate its policy from the list: a new evaluate job, its score in the row
        page.get_by_role("button", name=f"Evaluate job {job_id}").click()
        page.get_by_text("queued.").wait_for()
        eval_job = admin.get("/api/jobs").json()[0]
        assert eval_job["kind"] == "evaluate" and eval_job["spec"]["train_job_id"] == job_id
        wait_status(page, eval_job["id"], "succeeded", 90_000)
        eval_row = page.locator(f"#jobs tbody tr[data-job-id='{eval_job['id']}']")
        assert f"job {job_id}" in eval_row.inner_text() and "return" in eval_row.inner_text()
        assert admin.get(f"/api/jobs/{eval_job['id']}").json()["result"]["eval_episodes"] == 100

        # the demo view draws the job's learned reward under the labels
        with live_server.as_annotator() as c:
            item = c.get("/api/queue/next", params={"campaign_id": live_server.campaign_id}).json()
            body = {"segment_id": item["segment"]["id"], "campaign_id": live_server.campaign_id, "value": 40}
            assert c.post("/api/labels/progress", json=body).status_code == 201
        page.reload()
        page.get_by_role("link", name="Campaigns").click()
        page.get_by_role("button", name="Agreement of Lift progress").click()
        page.locator("#heatmap tr").nth(1).get_by_role("button").click()
        page.wait_for_function("document.getElementById('timeline').dataset.curves === '1'")
        assert page.evaluate("document.getElementById('timeline').dataset.labels") == "1"

        # submit through the form, then cancel it from the list
        page.get_by_role("link", name="Jobs").click()
        form = page.locator("#new-job")
        form.get_by_label("Algorithm").select_option("airl")
        form.get_by_label("Steps").fill("10000000")
        form.get_by_role("button", name="Submit job").click()
        page.get_by_text("queued.").wait_for()
        jobs = admin.get("/api/jobs").json()
        new_id = jobs[0]["id"]
        assert new_id not in (job_id, eval_job["id"]) and jobs[0]["spec"]["steps"] == 10_000_000
        wait_status(page, new_id, "running", 60_000)
        # its curve grows as rounds arrive, without asking again (issue 19, 11)
        page.get_by_role("button", name=f"Learning curve of job {new_id}").click()
        page.wait_for_function("Number(document.getElementById('curve').dataset.rounds) >= 1", timeout=60_000)
        seen = int(page.locator("#curve").get_attribute("data-rounds") or 0)
        page.wait_for_function(
            f"Number(document.getElementById('curve').dataset.rounds) > {seen}", timeout=30_000
        )
        page.get_by_role("button", name=f"Cancel job {new_id}").click()
        wait_status(page, new_id, "cancelled", 60_000)
        assert admin.get(f"/api/jobs/{new_id}").json()["status"] == "cancelled"

        # online options: refused for airl with the API's reason; sent as a block for phirl
        form.get_by_label("Every n rounds (0: off)").fill("5")
        form.get_by_label("Labelled by").select_option("human")
        form.get_by_role("button", name="Submit job").click()
        page.get_by_text("phirl option").wait_for()
        live_server.label_one()  # a phirl job takes the campaign's labels: it needs one
        form.get_by_label("Algorithm").select_option("phirl")
        form.get_by_label("Labels from campaign").select_option(str(live_server.campaign_id))
        form.get_by_label("At most, in all (0: no limit)").fill("8")
        form.get_by_role("button", name="Submit job").click()
        page.wait_for_function(f"document.querySelectorAll('#jobs tbody tr').length === {len(jobs) + 1}")
        online = admin.get("/api/jobs").json()[0]
        assert online["spec"]["online"] == {"every": 5, "trajectories": 4, "limit": 8, "annotator": "human"}
        admin.post(f"/api/jobs/{online['id']}/cancel").raise_for_status()
    finally:
        worker.terminate()
        worker.wait(timeout=20)
        log.close()
