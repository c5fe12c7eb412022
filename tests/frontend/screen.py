"""What the annotator-screen browser tests share: reading labels, opening the app, waiting for the
screen's states, making campaigns, and losing a reply on the way back."""

from __future__ import annotations

import json

from tests.frontend.live import LiveServer


def labels(server: LiveServer) -> list[tuple[int, float]]:
    """The annotator's live labels as (segment id, value), oldest first, from the API."""
    with server.as_annotator() as c:
        got = c.get("/api/labels/progress", params={"campaign_id": server.campaign_id}).raise_for_status()
    return sorted((x["segment_id"], x["value"]) for x in got.json())


def answers(server: LiveServer, campaign: int) -> list[str]:
    """A preference campaign's live answers, as the researcher exports them."""
    return [p["label"] for p in server.admin.get(f"/api/campaigns/{campaign}/preferences").json()["pairs"]]


def open_app(page, server: LiveServer) -> None:  # type: ignore[no-untyped-def]
    """The annotator's sign-in link, on the seeded campaign."""
    page.goto(f"{server.url}/#token={server.annotator_token}")
    page.locator("#campaign-name", has_text="Lift progress").wait_for()


def open_campaign(page, server: LiveServer, campaign: int, name: str) -> None:  # type: ignore[no-untyped-def]
    """The annotator's screen on one campaign."""
    page.goto(f"{server.url}/?campaign={campaign}#token={server.annotator_token}")
    page.locator("#campaign-name", has_text=name).wait_for()


def count(page) -> str:  # type: ignore[no-untyped-def]
    return page.locator("#queue-count").inner_text()


def wait_count(page, text: str) -> None:  # type: ignore[no-untyped-def]
    page.wait_for_function(f"document.getElementById('queue-count').textContent === {json.dumps(text)}")


def wait_seen(page, section: str = "annotate") -> None:  # type: ignore[no-untyped-def]
    """Until the item on screen has been seen to its end (the screen then takes an answer)."""
    page.wait_for_function(f"document.getElementById({json.dumps(section)}).dataset.ready === 'true'")


def new_campaign(server: LiveServer, name: str, demos: list[str], **settings: object) -> int:
    """A campaign (progress unless ``mode`` says otherwise) for the seeded annotator; its id."""
    ds = server.admin.get("/api/datasets").json()[0]
    body = {"name": name, "dataset_id": ds["id"], "demo_names": demos, "members": [server.annotator_id]}
    body.update(settings)
    return int(server.admin.post("/api/campaigns", json=body).raise_for_status().json()["id"])


def pair_campaign(server: LiveServer, name: str = "Pairs", pairs: int = 3) -> int:
    """A preference campaign over demo_0 and demo_1 for the seeded annotator; returns its id."""
    return new_campaign(server, name, ["demo_0", "demo_1"], mode="preference", pairs=pairs)


def drop_replies(page, path: str) -> None:  # type: ignore[no-untyped-def]
    """Requests to ``path`` reach the server (which stores them); their replies never arrive."""

    def drop(route) -> None:  # type: ignore[no-untyped-def]
        route.fetch()
        route.abort("connectionreset")

    page.route(path, drop)
