"""Issue 17, 9-10: the pages pass their own Content-Security-Policy, carry the security headers,
and a sign-in link's token reaches neither the server (query, Referer) nor the history."""

from __future__ import annotations

import json
import logging
import time
from pathlib import Path
from urllib.parse import urlparse

import pytest

from backend.api.headers import ScrubTokens
from tests.frontend.live import ADMIN, LiveServer

pytestmark = pytest.mark.browser

#: Collects every CSP violation the page reports (set before any of its scripts run).
WATCH_CSP = """
window.__csp = [];
document.addEventListener("securitypolicyviolation", (e) => {
  window.__csp.push(e.violatedDirective + " " + e.blockedURI);
});
"""


def poll(page, expression: str, timeout: float = 20.0) -> None:  # type: ignore[no-untyped-def]
    """Wait until ``expression`` is true (page.evaluate: CDP's, which the page's CSP allows)."""
    end = time.monotonic() + timeout
    while not page.evaluate(expression):
        assert time.monotonic() < end, f"timed out waiting for {expression}"
        time.sleep(0.05)


def _a_finished_job(root: Path) -> int:
    """A succeeded training job with a learning curve on disk, as a worker leaves one."""
    from backend.db.models import Job, JobKind, JobStatus
    from backend.db.session import make_engine, make_session_factory, session_scope

    out = root / "job-out"
    out.mkdir()
    rows = [
        {"round": r, "steps": 512 * r, "train_env_return": 10.0 + r, "disc_acc": 0.5 + 0.04 * r}
        | ({"eval_return": 20.0 + r} if r % 2 == 0 else {})
        for r in range(1, 7)
    ]
    (out / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    with session_scope(make_session_factory(make_engine(f"sqlite:///{root / 'phirl.db'}"))) as session:
        job = Job(
            kind=JobKind.train,
            status=JobStatus.succeeded,
            spec={"algo": "airl", "dataset_id": 1},
            out_dir=str(out),
            progress=1.0,
        )
        session.add(job)
        session.flush()
        return int(job.id)


def test_pages_pass_their_csp_and_the_token_link_stays_in_the_browser(
    strict_page, live_server: LiveServer, tmp_path: Path
) -> None:  # type: ignore[no-untyped-def]
    page = strict_page
    job_id = _a_finished_job(tmp_path)
    sent: list[tuple[str, str | None]] = []
    page.on("request", lambda r: sent.append((r.url, r.headers.get("referer"))))
    page.add_init_script(WATCH_CSP)
    response = page.goto(f"{live_server.url}/#token={live_server.annotator_token}")
    assert response is not None
    headers = response.headers
    assert "script-src" not in headers["content-security-policy"]  # 'self' only, from default-src
    assert "'unsafe-inline'" not in headers["content-security-policy"]
    assert headers["x-content-type-options"] == "nosniff" and headers["x-frame-options"] == "DENY"
    assert headers["referrer-policy"] == "no-referrer"
    page.locator("#campaign-name", has_text="Lift progress").wait_for()
    poll(page, "document.getElementById('clip').readyState >= 2")  # a blob: clip plays
    strip = "[...document.querySelectorAll('#strip img')].filter(i => i.complete && i.naturalWidth)"
    poll(page, f"{strip}.length === 10")
    assert page.evaluate("window.__csp") == []
    assert "token" not in page.url  # out of the address bar and the history entry
    assert page.evaluate("history.length") == 2  # about:blank, then the page: the link was replaced
    # the server saw no token in any URL, and no request carried a Referer at all
    assert sent and all("token" not in urlparse(url).query and not referer for url, referer in sent)

    page.goto(f"{live_server.url}/dashboard.html#token={ADMIN}")
    page.locator("#campaigns").wait_for()
    for view in ("People", "Labels", "Datasets", "Jobs", "Experiments"):  # every view under the policy
        page.get_by_role("link", name=view).click()
        page.locator("nav.views a[aria-current=page]", has_text=view).wait_for()
    page.get_by_role("link", name="Jobs").click()
    page.get_by_role("button", name=f"Learning curve of job {job_id}").click()  # the charts too
    page.locator("#curve .u-legend").nth(1).wait_for()
    assert "evaluation return" in page.locator("#curve .u-legend").first.inner_text()
    page.wait_for_timeout(500)
    assert page.evaluate("window.__csp") == []


def test_an_old_query_link_still_signs_in_and_the_access_log_hides_it() -> None:
    record = logging.LogRecord(
        "uvicorn.access",
        logging.INFO,
        "",
        0,
        '%s - "%s %s HTTP/%s" %d',
        ("127.0.0.1:5", "GET", "/?campaign=2&token=phirl_secret&x=1", "1.1", 200),
        None,
    )
    ScrubTokens().filter(record)
    assert record.getMessage() == '127.0.0.1:5 - "GET /?campaign=2&token=***&x=1 HTTP/1.1" 200'


def test_the_api_docs_render_offline_under_their_policy(strict_page, live_server: LiveServer) -> None:  # type: ignore[no-untyped-def]
    # issue 19, 4: /docs was blank without internet (Swagger UI came from a CDN)
    page = strict_page
    hosts: set[str] = set()
    page.on("request", lambda r: hosts.add(urlparse(r.url).netloc))
    page.add_init_script(WATCH_CSP)
    page.goto(f"{live_server.url}/docs")
    page.locator(".opblock").first.wait_for(timeout=30_000)  # operations drawn from /openapi.json
    assert page.locator(".opblock").count() > 40
    assert page.get_by_text("/api/jobs").first.is_visible()
    page.get_by_role("button", name="POST /api/jobs").first.click()  # an operation opens
    page.get_by_text("Queue a training, rendering or evaluation job").first.wait_for()
    assert page.evaluate("window.__csp") == []
    assert hosts == {urlparse(live_server.url).netloc}  # nothing from any other host
