"""A vision-language model as annotator: an OpenAI-compatible chat-completions endpoint.

The paper labelled online trajectories with a fine-tuned Gemma 3 12B; users serve their own model
(vLLM, Ollama, any server with ``POST /v1/chat/completions`` and image inputs). For each trajectory
the annotator renders the frame at every segment boundary, sends them in time order in one user
message after the prompt, and reads back a JSON array of progress values (0-100), one per frame.

A flaky endpoint must not end a long training run: each request is retried (``retries``, with
backoff); a trajectory that still cannot be labelled raises :class:`VLMError`, which the trainer
counts and skips for that round.
"""

from __future__ import annotations

import base64
import io
import json
import re
import time
import urllib.request
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from phirl.demos.hdf5 import Demo
from phirl.labels.progress import AnnotatorError, DemoProgress, Segment, equal_segments

#: ``source`` of the labels this annotator writes (the service's ``Source.vlm``).
SOURCE = "vlm"

DEFAULT_PROMPT = (
    "You are watching a robot try to {task}. The {count} images are frames of one attempt, in "
    "time order. For each frame, estimate the task progress from 0 (nothing done) to 100 "
    "(task complete). Answer with a JSON array of {count} numbers and nothing else."
)


class VLMError(AnnotatorError):
    """The endpoint could not be reached, or its answer was not the progress values asked for."""


@dataclass(frozen=True)
class VLMConfig:
    """Where the model is served and how it is asked."""

    #: Base URL of the OpenAI-compatible API, e.g. ``http://localhost:8001/v1``.
    url: str
    #: Model name the server knows.
    model: str
    #: Bearer token, if the server wants one.
    api_key: str | None = None
    #: Prompt template; ``{task}`` and ``{count}`` (number of frames) are filled in.
    prompt: str = DEFAULT_PROMPT
    #: Words for the task in the prompt.
    task: str = "grasp the cube and lift it"
    #: Seconds per request.
    timeout_s: float = 60.0
    #: Further attempts after a failed request or an unusable answer.
    retries: int = 2
    #: Side of the square frames sent (pixels).
    image_size: int = 224


def png_data_url(image: np.ndarray) -> str:
    """An ``(h, w, 3)`` uint8 image as a ``data:image/png;base64,...`` URL."""
    from matplotlib.image import imsave

    buf = io.BytesIO()
    imsave(buf, np.ascontiguousarray(image), format="png")
    return "data:image/png;base64," + base64.b64encode(buf.getvalue()).decode()


def parse_progress(content: str, count: int) -> list[float]:
    """The first JSON array of ``count`` numbers in 0-100 in a model's answer; VLMError otherwise."""
    for match in re.finditer(r"\[[^\[\]]*\]", content):
        try:
            values = json.loads(match.group(0))
        except json.JSONDecodeError:
            continue
        if (
            isinstance(values, list)
            and len(values) == count
            and all(isinstance(v, int | float) and not isinstance(v, bool) for v in values)
        ):
            if all(0.0 <= float(v) <= 100.0 for v in values):
                return [float(v) for v in values]
            raise VLMError(f"progress values outside 0-100 in the answer: {content[:200]!r}")
    raise VLMError(f"no JSON array of {count} numbers in the answer: {content[:200]!r}")


class VLMAnnotator:
    """Labels trajectories by asking a served VLM about their segment-boundary frames."""

    name = "vlm"
    source = SOURCE

    def __init__(
        self,
        config: VLMConfig,
        render: Callable[[np.ndarray, int], np.ndarray],
        num_segments: int = 10,
    ) -> None:
        """``render(state, size)`` draws a simulator state as an ``(size, size, 3)`` uint8 image."""
        self.config = config
        self.render = render
        self.num_segments = num_segments

    def request(self, images: list[np.ndarray]) -> list[float]:
        """One chat-completions call (with retries): progress for each image, in order."""
        cfg = self.config
        text = cfg.prompt.format(task=cfg.task, count=len(images))
        content: list[dict[str, object]] = [{"type": "text", "text": text}]
        content += [{"type": "image_url", "image_url": {"url": png_data_url(im)}} for im in images]
        body = json.dumps(
            {"model": cfg.model, "messages": [{"role": "user", "content": content}], "temperature": 0}
        ).encode()
        headers = {"Content-Type": "application/json"}
        if cfg.api_key:
            headers["Authorization"] = f"Bearer {cfg.api_key}"
        url = cfg.url.rstrip("/") + "/chat/completions"
        error: Exception | None = None
        for attempt in range(cfg.retries + 1):
            if attempt:
                time.sleep(min(8.0, 0.5 * 2**attempt))
            try:
                req = urllib.request.Request(url, data=body, headers=headers, method="POST")
                with urllib.request.urlopen(req, timeout=cfg.timeout_s) as resp:
                    answer = json.loads(resp.read())
                return parse_progress(str(answer["choices"][0]["message"]["content"]), len(images))
            except (OSError, KeyError, IndexError, ValueError, VLMError) as exc:  # URLError is an OSError
                error = exc
        raise VLMError(f"{url}: no usable answer after {cfg.retries + 1} attempts: {error}") from error

    def annotate(self, demo: Demo, frames: np.ndarray) -> DemoProgress:
        """Labels at the service's segments of the demo (``equal_segments(len(demo))``)."""
        bounds = equal_segments(len(demo), self.num_segments)
        images = [self.render(demo.states[b], self.config.image_size) for b in bounds]
        values = self.request(images)
        segments = [
            Segment(int(bounds[i]), int(bounds[i + 1]), values[i], values[i + 1])
            for i in range(len(bounds) - 1)
        ]
        return DemoProgress(
            demo=demo.name, segments=segments, meta={"annotator": self.name, "source": self.source}
        )
