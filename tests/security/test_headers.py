"""Issue 17, 10: the security headers are on every answer (pages, API, refusals, /docs)."""

from __future__ import annotations

from fastapi.testclient import TestClient

from backend.api.headers import APP_CSP, DOCS_CSP


def test_every_answer_carries_the_headers(client: TestClient) -> None:
    answers = {
        "page": client.get("/"),
        "api": client.get("/api/health"),
        "401": client.get("/api/datasets", headers={"Authorization": ""}),
        "413": client.post(
            "/api/jobs", content=b"x" * (2 << 20), headers={"Content-Type": "application/json"}
        ),
        "404": client.get("/api/jobs/999"),
    }
    assert [a.status_code for a in answers.values()] == [200, 200, 401, 413, 404]
    for name, answer in answers.items():
        h = answer.headers
        assert h["content-security-policy"] == APP_CSP, name
        assert h["x-content-type-options"] == "nosniff" and h["x-frame-options"] == "DENY", name
        assert h["referrer-policy"] == "no-referrer", name
    docs = client.get("/docs")
    assert docs.status_code == 200 and docs.headers["content-security-policy"] == DOCS_CSP
    # everything the page loads is this origin's (issue 19, 4: /docs was blank without internet)
    assert "/static-offline-docs/swagger-ui-bundle.js" in docs.text and "https://" not in docs.text
    assert client.get("/static-offline-docs/swagger-ui-bundle.js").status_code == 200
    assert client.get("/redoc").status_code == 404  # ReDoc's bundle fetches its logo from a CDN
    icon = client.get("/favicon.ico", follow_redirects=False)  # asked for by every browser
    assert icon.status_code == 301 and icon.headers["location"] == "/favicon.svg"
    assert client.get("/favicon.ico").headers["content-type"].startswith("image/svg+xml")
