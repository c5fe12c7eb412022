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
    assert "cdn.jsdelivr.net" in docs.text  # what that policy allows is what the page loads
