"""The reference progress-label format published with the PHIRL paper.

One JSON list per demo, in a file named after the demo (``demo_N.json``), one object per segment::

    {"start_step": 0, "end_step": 5, "start_progress": 0, "end_progress": 5.0}

Known quirks, all accepted: segment counts vary per demo; a segment's ``start_progress`` may differ
from the previous ``end_progress`` (hand edits); progress may decrease. Malformed files (not a list,
a missing or non-numeric field, progress outside 0-100, negative or reversed steps, segments that
overlap) are rejected with a message naming the file and the segment, every problem of a set of
files at once (:class:`LabelFormatError`'s ``problems``), so that one reading fixes them all.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

from phirl.demos.hdf5 import demo_sort_key
from phirl.labels.progress import DemoProgress, Segment

FIELDS = ("start_step", "end_step", "start_progress", "end_progress")


class LabelFormatError(ValueError):
    """Label files do not follow the reference format; every problem says where and why.

    ``problems`` lists them all; the message shows the first :data:`SHOWN` and how many more.
    """

    #: Problems the message shows (``problems`` has all of them).
    SHOWN = 20

    def __init__(self, problems: str | list[str]) -> None:
        self.problems = [problems] if isinstance(problems, str) else list(problems)
        shown = self.problems[: self.SHOWN]
        more = len(self.problems) - len(shown)
        text = "; ".join(shown) + (f"; and {more} more" if more else "")
        super().__init__(text if len(self.problems) == 1 else f"{len(self.problems)} problems: {text}")

    def every(self) -> str:
        """All the problems in one message (the service's refusal lists every one)."""
        if len(self.problems) == 1:
            return self.problems[0]
        return f"{len(self.problems)} problems: " + "; ".join(self.problems)


@dataclass
class ImportReport:
    """What reading a set of label files found, quirks included."""

    demos: int = 0
    segments: int = 0
    #: Segments whose ``start_progress`` differs from the previous segment's ``end_progress``.
    edited_starts: int = 0
    #: Segments whose progress decreases (end < start).
    decreasing: int = 0
    #: Segments whose ``start_step`` differs from the previous ``end_step``.
    gaps: int = 0
    segment_counts: dict[int, int] = field(default_factory=dict)

    def add(self, demo: DemoProgress) -> None:
        """Count one demo's segments and quirks."""
        self.demos += 1
        self.segments += len(demo.segments)
        self.segment_counts[len(demo.segments)] = self.segment_counts.get(len(demo.segments), 0) + 1
        for prev, seg in zip(demo.segments, demo.segments[1:], strict=False):
            self.edited_starts += seg.start_progress != prev.end_progress
            self.gaps += seg.start_step != prev.end_step
        self.decreasing += sum(s.end_progress < s.start_progress for s in demo.segments)


#: Largest step index accepted (what a database INTEGER holds).
MAX_STEP = 2**31 - 1


def _number(value: object, where: str, name: str) -> float:
    shown = (
        repr(value) if len(repr(value)) <= 40 else f"{repr(value)[:30]}... ({len(repr(value))} characters)"
    )
    try:
        ok = not isinstance(value, bool) and isinstance(value, int | float) and math.isfinite(value)
        number = float(value) if ok else math.nan  # type: ignore[arg-type]
    except OverflowError:  # an integer too large for a float (a 4,000-digit step)
        ok = False
    if not ok or abs(number) > 1e15:
        raise LabelFormatError(f"{where}: '{name}' must be a finite number, got {shown}")
    return number


def _segment(item: object, at: str) -> Segment:
    """One segment object, checked (the first thing wrong with it raises)."""
    if not isinstance(item, dict):
        raise LabelFormatError(f"{at}: expected an object, got {type(item).__name__}")
    missing = [k for k in FIELDS if k not in item]
    if missing:
        raise LabelFormatError(f"{at}: missing {', '.join(missing)}")
    start, end = (_number(item[k], at, k) for k in ("start_step", "end_step"))
    if start != int(start) or end != int(end) or start < 0 or end < start or end > MAX_STEP:
        raise LabelFormatError(
            f"{at}: steps must be whole numbers with 0 <= start_step <= end_step <= {MAX_STEP}"
        )
    p0, p1 = (_number(item[k], at, k) for k in ("start_progress", "end_progress"))
    for name, p in (("start_progress", p0), ("end_progress", p1)):
        if not 0.0 <= p <= 100.0:
            raise LabelFormatError(f"{at}: '{name}' must be within 0-100, got {p}")
    return Segment(int(start), int(end), p0, p1)


def parse_segments(payload: object, where: str) -> list[Segment]:
    """Validate one demo's JSON payload and return its segments.

    Raises :class:`LabelFormatError` listing every bad segment (and every overlap) of the demo.
    """
    if not isinstance(payload, list) or not payload:
        raise LabelFormatError(f"{where}: expected a non-empty JSON list of segments")
    segments: list[Segment] = []
    problems: list[str] = []
    previous: Segment | None = None
    for i, item in enumerate(payload):
        at = f"{where}: segment {i}"
        try:
            segment = _segment(item, at)
        except LabelFormatError as exc:
            problems.extend(exc.problems)
            previous = None
            continue
        if previous is not None and segment.start_step < previous.end_step:
            problems.append(
                f"{at}: starts at step {segment.start_step}, before segment {i - 1} ends "
                f"({previous.end_step}); segments must not overlap"
            )
        segments.append(segment)
        previous = segment
    if problems:
        raise LabelFormatError(problems)
    return segments


def parse_each(
    payloads: dict[str, object], where: str = "labels"
) -> tuple[dict[str, DemoProgress], list[str]]:
    """``{demo name: [segments]}`` demo by demo: the well-formed demos, and every problem of the others."""
    labels: dict[str, DemoProgress] = {}
    problems: list[str] = []
    for name, payload in payloads.items():
        try:
            labels[name] = DemoProgress(demo=name, segments=parse_segments(payload, f"{where}[{name!r}]"))
        except LabelFormatError as exc:
            problems.extend(exc.problems)
    return labels, problems


def parse_labels(payloads: dict[str, object], where: str = "labels") -> dict[str, DemoProgress]:
    """``{demo name: [segments]}`` checked whole: :class:`LabelFormatError` lists every problem."""
    labels, problems = parse_each(payloads, where)
    if problems:
        raise LabelFormatError(problems)
    return labels


def read_file(path: str | os.PathLike[str]) -> DemoProgress:
    """Read one ``demo_N.json`` file; the demo name is the file's stem."""
    path = Path(path)
    try:
        payload = json.loads(path.read_text(encoding="utf-8"))
    except UnicodeDecodeError as exc:
        raise LabelFormatError(f"{path}: not UTF-8 text ({exc.reason} at byte {exc.start})") from exc
    except (json.JSONDecodeError, ValueError) as exc:  # ValueError: an integer past Python's digit limit
        raise LabelFormatError(f"{path}: not valid JSON ({exc})") from exc
    return DemoProgress(demo=path.stem, segments=parse_segments(payload, str(path)))


def read_labels(path: str | os.PathLike[str]) -> tuple[dict[str, DemoProgress], ImportReport]:
    """Read a label file or a directory of them (``*.json``), sorted by demo number.

    Every file is validated before anything is returned, so a bad file means no labels at all.
    """
    path = Path(path)
    if path.is_dir():
        files = sorted(path.glob("*.json"), key=lambda p: demo_sort_key(p.stem))
        if not files:
            raise LabelFormatError(f"{path}: no *.json label files")
    elif path.is_file():
        files = [path]
    else:
        raise LabelFormatError(f"{path}: no such file or directory")
    labels: dict[str, DemoProgress] = {}
    report = ImportReport()
    problems: list[str] = []
    for file in files:
        try:
            demo = read_file(file)
        except LabelFormatError as exc:  # every file is read, so that all problems are listed
            problems.extend(exc.problems)
            continue
        labels[demo.demo] = demo
        report.add(demo)
    if problems:
        raise LabelFormatError(problems)
    return labels, report


def to_payload(demo: DemoProgress) -> list[dict[str, float | int]]:
    """The JSON-ready list for one demo."""
    return [
        {
            "start_step": s.start_step,
            "end_step": s.end_step,
            "start_progress": s.start_progress,
            "end_progress": s.end_progress,
        }
        for s in demo.segments
    ]


def write_labels(directory: str | os.PathLike[str], labels: Iterable[DemoProgress]) -> list[Path]:
    """Write one ``<demo>.json`` per demo into ``directory`` (created if needed)."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    written = []
    for demo in labels:
        out = directory / f"{demo.demo}.json"
        tmp = out.with_suffix(".json.tmp")
        tmp.write_text(json.dumps(to_payload(demo), indent=4))
        os.replace(tmp, out)
        written.append(out)
    return written
