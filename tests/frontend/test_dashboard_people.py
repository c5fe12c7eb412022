"""The dashboard's People view (issue 19, 8): accounts, sign-in links shown once, revoking, members
by name and each person's progress per campaign; the views are named in the address bar."""

from __future__ import annotations

import os
from pathlib import Path

import httpx
import pytest

from tests.frontend.live import ADMIN, LiveServer

pytestmark = pytest.mark.browser

SHOTS = Path(__file__).resolve().parents[2] / "docs" / "img"


def me(server: LiveServer, link: str) -> object:
    """Who a sign-in link's token signs in as (its name), or the status code."""
    token = link.split("#token=")[1]
    r = httpx.get(f"{server.url}/api/me", headers={"Authorization": f"Bearer {token}"})
    return r.json()["name"] if r.status_code == 200 else r.status_code


def test_people_links_members_and_progress(page, live_server: LiveServer, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    page.context.grant_permissions(["clipboard-read", "clipboard-write"], origin=live_server.url)
    page.goto(f"{live_server.url}/dashboard.html#token={ADMIN}")
    page.get_by_role("link", name="People").click()
    assert page.url.endswith("/dashboard.html#people")
    page.reload()  # a reload opens the same view
    page.locator("#people tbody tr", has_text="ann").wait_for()
    assert page.locator("nav.views a[aria-current=page]").inner_text() == "People"

    # a new annotator: the link is shown once, copies, and signs in as them
    form = page.locator("#new-person")
    form.get_by_label("Name").fill("Bea")
    form.get_by_role("button", name="Add person").click()
    page.get_by_text("Added annotator Bea").wait_for()
    link = page.locator("#new-link-url").input_value()
    assert link.startswith(f"{live_server.url}/#token=phirl_") and me(live_server, link) == "Bea"
    page.get_by_role("button", name="Copy").click()
    page.get_by_text("Copied the sign-in link.").wait_for()
    assert page.evaluate("navigator.clipboard.readText()") == link
    bea = next(a for a in live_server.admin.get("/api/annotators").json() if a["name"] == "Bea")

    # members by name: Bea joins the seeded campaign, shows there with her progress, and leaves
    camp = live_server.admin.get(f"/api/campaigns/{live_server.campaign_id}").json()
    page.locator("#members-campaign").select_option(str(camp["id"]))
    page.locator("#add-member [name=annotator_id]").select_option(label="Bea (annotator)")
    page.get_by_role("button", name="Add member").click()
    page.get_by_text(f"Bea now labels in {camp['name']}").wait_for()
    assert bea["id"] in live_server.admin.get(f"/api/campaigns/{camp['id']}").json()["member_ids"]
    segments = len(camp["demo_ids"]) * 10
    row = page.locator("#people tbody tr", has_text="Bea")
    row.get_by_text(f"{camp['name']} 0 / {segments}").wait_for()
    auth = {"Authorization": f"Bearer {link.split('#token=')[1]}"}
    with httpx.Client(base_url=live_server.url, headers=auth) as c:
        item = c.get("/api/queue/next", params={"campaign_id": camp["id"]}).json()
        body = {"segment_id": item["segment"]["id"], "campaign_id": camp["id"], "value": 50}
        c.post("/api/labels/progress", json=body).raise_for_status()
    row.get_by_text(f"{camp['name']} 1 / {segments}").wait_for(timeout=15_000)  # the 5 s refresh
    page.get_by_role("button", name=f"Remove Bea from {camp['name']}").click()
    page.get_by_text("Bea no longer labels").wait_for()
    assert bea["id"] not in live_server.admin.get(f"/api/campaigns/{camp['id']}").json()["member_ids"]
    row.get_by_text("(not a member) 1 / ").wait_for()  # her label stays and counts

    # revoke (asked first; a "no" changes nothing), then a new link that works again
    page.once("dialog", lambda dialog: dialog.dismiss())
    page.get_by_role("button", name="Revoke sign-in of Bea").click()
    page.wait_for_timeout(200)
    assert me(live_server, link) == "Bea"
    page.once("dialog", lambda dialog: dialog.accept())
    page.get_by_role("button", name="Revoke sign-in of Bea").click()
    page.get_by_text("Revoked 1 token(s) of Bea").wait_for()
    assert me(live_server, link) == 401
    assert not page.locator("#new-link").is_visible()  # a dead link is not left on screen
    page.get_by_role("button", name="New link for Bea").click()
    page.get_by_text("A new sign-in link for Bea").wait_for()
    fresh = page.locator("#new-link-url").input_value()
    assert fresh != link and me(live_server, fresh) == "Bea"

    # the 5 s refresh redraws the rows; the button one had focused keeps the focus
    page.get_by_role("button", name="Revoke sign-in of ann").focus()
    first_row = page.evaluate_handle("document.querySelector('#people tbody tr')")
    page.wait_for_function("row => !row.isConnected", arg=first_row, timeout=15_000)  # redrawn
    assert page.evaluate("document.activeElement.getAttribute('aria-label')") == "Revoke sign-in of ann"

    shots = SHOTS if os.environ.get("PHIRL_UPDATE_SCREENSHOTS") else tmp_path
    page.screenshot(path=str(shots / "dashboard_people.png"), full_page=True)

    # a tablet: nothing wider than the screen on this view
    page.set_viewport_size({"width": 768, "height": 1024})
    assert page.evaluate("document.documentElement.scrollWidth <= window.innerWidth")


def test_a_researcher_manages_members_but_not_accounts(page, live_server: LiveServer) -> None:  # type: ignore[no-untyped-def]
    made = live_server.admin.post("/api/annotators", json={"name": "res", "role": "researcher"}).json()
    page.goto(f"{live_server.url}/dashboard.html#token={made['token']}")
    page.get_by_role("link", name="People").click()
    page.locator("#people tbody tr", has_text="ann").wait_for()
    assert not page.locator("#new-person").is_visible()
    assert "an admin's" in page.locator("#people-note").inner_text()
    assert page.get_by_role("button", name="Revoke sign-in of ann").count() == 0
    page.locator("#add-member [name=annotator_id]").select_option(label="res (researcher)")
    page.get_by_role("button", name="Add member").click()
    page.get_by_text("res now labels in").wait_for()
    campaign = live_server.admin.get(f"/api/campaigns/{live_server.campaign_id}").json()
    assert made["id"] in campaign["member_ids"]
