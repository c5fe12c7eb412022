"""What the annotator-screen browser tests share: reading labels, opening the app, waiting for the
screen's states, making campaigns, and losing a reply on the way back."""

from __future__ import annotations

import json

from playwright.sync_api import TimeoutError as PlaywrightTimeout

from tests.frontend.live import LiveServer

# Every message the toast shows, in order, with whether it was an error: a message replaced before
# a poll would otherwise be missed, and a wait that times out can say what the screen said instead.
_TOAST_LOG = """
document.addEventListener("DOMContentLoaded", () => {
  const el = document.getElementById("status");
  if (!el) return;
  window.__said = [];
  new MutationObserver(() => {
    if (el.textContent) window.__said.push([el.textContent, el.classList.contains("error")]);
  }).observe(el, { childList: true, characterData: true, subtree: true, attributes: true });
});
"""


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


def record_what_the_page_says(page) -> None:  # type: ignore[no-untyped-def]
    """Keep the toast's messages (``window.__said``) and the console's lines (``page.phirl_console``)."""
    page.phirl_console = []
    page.on("console", lambda m: page.phirl_console.append(f"{m.type}: {m.text}"))
    page.on("pageerror", lambda e: page.phirl_console.append(f"pageerror: {e}"))
    page.on(
        "requestfailed",
        lambda r: page.phirl_console.append(f"request failed: {r.method} {r.url} {r.failure}"),
    )
    page.add_init_script(_TOAST_LOG)


def wait_said(page, text: str, *, error: bool = False, timeout: float = 30_000) -> None:  # type: ignore[no-untyped-def]
    """Until the toast has said something containing ``text`` (as an error, if ``error``) since
    the last such wait; that message and those before it are then forgotten.

    On a timeout the failure lists everything the toast said, the screen's readiness and the
    console, so that a failure says why."""
    js = """([t, e]) => {
      const said = window.__said || [];
      const i = said.findIndex(([m, isError]) => m.includes(t) && (!e || isError));
      if (i >= 0) said.splice(0, i + 1);
      return i >= 0;
    }"""
    try:
        page.wait_for_function(js, arg=[text, error], timeout=timeout)
    except PlaywrightTimeout:
        state = page.evaluate(
            """() => ({said: window.__said, status: document.getElementById('status')?.textContent,
               ready: [document.getElementById('annotate')?.dataset.ready,
                       document.getElementById('prefer')?.dataset.ready],
               focus: document.activeElement?.id || document.activeElement?.tagName})"""
        )
        console = getattr(page, "phirl_console", [])
        dropped = getattr(page, "phirl_dropped", [])
        raise AssertionError(
            f"the toast never said {text!r}: {state}; replies dropped: {dropped}; console: {console[-20:]}"
        ) from None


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


PROBE_HEADER = "x-phirl-route-probe"


def drop_replies(page, path: str) -> None:  # type: ignore[no-untyped-def]
    """Requests to ``path`` reach the server (which stores them); their replies never arrive.

    ``path`` is a glob such as ``**/api/labels/progress``. Returns only once the route is seen in
    force: Chromium may let a request through that starts just after ``page.route`` returns (seen
    in CI: a key press's POST went out unrouted), so a probe request to the same path is sent
    until the handler answers it.
    """
    probes: list[str] = []

    def drop(route) -> None:  # type: ignore[no-untyped-def]
        if route.request.headers.get(PROBE_HEADER):
            probes.append(route.request.url)
            route.fulfill(status=204)
            return
        dropped = getattr(page, "phirl_dropped", [])
        page.phirl_dropped = dropped
        what = f"{route.request.method} {route.request.url}"
        dropped.append(f"{what}: reached")
        reply = route.fetch()
        dropped.append(f"{what}: the server answered {reply.status}")
        route.abort("connectionreset")
        dropped.append(f"{what}: its reply dropped")

    page.route(path, drop)
    probe = """([url, header]) =>
        fetch(url, { method: "HEAD", headers: { [header]: "1" } }).then(() => true, () => false)"""
    for _ in range(100):
        page.evaluate(probe, [path.replace("**", ""), PROBE_HEADER])
        if probes:
            return
        page.wait_for_timeout(20)
    raise AssertionError(f"the route for {path} never came into force (100 probes went past it)")
