"""A small local OpenAI-compatible chat-completions server for the VLM annotator's tests."""

from __future__ import annotations

import base64
import json
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any


class FakeVLM:
    """Answers each request with the next of ``replies`` (the last one repeats).

    A reply is an int (an HTTP error status) or a string (the assistant message's content); the
    default content is ``{values}``, filled with ``[0, 100/(k-1), ..., 100]`` for k images.
    """

    def __init__(self, replies: list[Any] | None = None, key: str | None = "sk-test") -> None:
        self.replies = replies or ["Progress: {values}"]
        self.key = key
        self.requests: list[dict[str, Any]] = []
        self.url = ""

    def answer(self, body: dict[str, Any], auth: str | None) -> tuple[int, dict[str, Any]]:
        self.requests.append({"body": body, "auth": auth})
        reply = self.replies[min(len(self.requests) - 1, len(self.replies) - 1)]
        if self.key and auth != f"Bearer {self.key}":
            return 401, {"error": {"message": "bad key"}}
        if isinstance(reply, int):
            return reply, {"error": {"message": "down"}}
        k = sum(1 for part in body["messages"][0]["content"] if part["type"] == "image_url")
        values = [round(100 * i / max(1, k - 1), 3) for i in range(k)]
        content = reply.replace("{values}", json.dumps(values))
        return 200, {"choices": [{"message": {"role": "assistant", "content": content}}]}

    @staticmethod
    def images(request: dict[str, Any]) -> list[bytes]:
        """The PNG bytes a request carried, in order."""
        parts = request["body"]["messages"][0]["content"]
        urls = [p["image_url"]["url"] for p in parts if p["type"] == "image_url"]
        return [base64.b64decode(u.split(",", 1)[1]) for u in urls]


@contextmanager
def serve(fake: FakeVLM) -> Iterator[FakeVLM]:
    """Serve ``fake`` on 127.0.0.1 at a free port; ``fake.url`` is its ``/v1`` base URL."""

    class Handler(BaseHTTPRequestHandler):
        def do_POST(self) -> None:
            if self.path != "/v1/chat/completions":
                self.send_error(404)
                return
            body = json.loads(self.rfile.read(int(self.headers["Content-Length"])))
            code, answer = fake.answer(body, self.headers.get("Authorization"))
            data = json.dumps(answer).encode()
            self.send_response(code)
            self.send_header("Content-Type", "application/json")
            self.send_header("Content-Length", str(len(data)))
            self.end_headers()
            self.wfile.write(data)

        def log_message(self, *args: Any) -> None:
            pass

    server = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
    fake.url = f"http://127.0.0.1:{server.server_address[1]}/v1"
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        yield fake
    finally:
        server.shutdown()
        server.server_close()
