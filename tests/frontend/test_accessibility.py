"""An automated accessibility audit of the annotator's two modes and the dashboard (axe-core).

axe-core 4.14.1 (MPL-2.0, from the npm registry) is vendored under ``tests/frontend/vendor``; it
is a test tool and is never served by the app. The audit runs the WCAG 2.0/2.1 A and AA rules and
fails on any violation axe rates serious or critical.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from tests.frontend.live import LiveServer
from tests.frontend.screen import open_app, open_campaign, pair_campaign, wait_count, wait_seen

pytestmark = pytest.mark.browser

AXE = Path(__file__).resolve().parent / "vendor" / "axe-4.14.1.min.js"
RULES = ["wcag2a", "wcag2aa", "wcag21a", "wcag21aa"]


def audit(page) -> list[dict[str, Any]]:  # type: ignore[no-untyped-def]
    """axe's serious and critical violations on the page as it is now: rule, impact, targets."""
    page.add_script_tag(path=str(AXE))
    result = page.evaluate("rules => axe.run(document, { runOnly: { type: 'tag', values: rules } })", RULES)
    return [
        {"rule": v["id"], "impact": v["impact"], "targets": [n["target"] for n in v["nodes"]]}
        for v in result["violations"]
        if v["impact"] in ("serious", "critical")
    ]


def test_progress_mode_has_no_serious_violations(page, live_server: LiveServer) -> None:  # type: ignore[no-untyped-def]
    open_app(page, live_server)
    wait_count(page, "0 / 10")
    wait_seen(page)
    page.keyboard.press("5")
    page.keyboard.press("Enter")  # a toast on screen too
    wait_count(page, "1 / 10")
    assert audit(page) == []


def test_preference_mode_has_no_serious_violations(page, live_server: LiveServer) -> None:  # type: ignore[no-untyped-def]
    open_campaign(page, live_server, pair_campaign(live_server, pairs=2), "Pairs")
    wait_seen(page, "prefer")
    assert audit(page) == []


def test_sign_in_and_dashboard_have_no_serious_violations(page, live_server: LiveServer) -> None:  # type: ignore[no-untyped-def]
    page.goto(live_server.url)
    page.locator("#sign-in").wait_for()
    assert audit(page) == []
    pair_campaign(live_server, pairs=2)  # the Labels view's preference answers card shows too
    page.goto(f"{live_server.url}/dashboard.html#token=phirl_browser-admin")
    page.locator("#campaigns tbody tr").first.wait_for()
    assert audit(page) == []
    for view in ("people", "labels", "datasets", "jobs", "experiments"):  # each view of the dashboard
        page.goto(f"{live_server.url}/dashboard.html#{view}")
        page.locator(f"[data-view={view}]:not([hidden])").first.wait_for()
        page.locator("#people tbody tr").first.wait_for(state="attached")
        assert audit(page) == [], view
