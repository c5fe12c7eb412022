"""Linking rendered clips (``phirl demos render`` output) to a dataset's segments."""

from __future__ import annotations

import json
from pathlib import Path

from sqlalchemy.orm import Session

from backend.db.models import Dataset


class ClipsError(ValueError):
    """A clips folder that does not fit the dataset (no manifest, other demos, missing files)."""


def link_clips(session: Session, dataset: Dataset, directory: Path) -> int:
    """Point the dataset's segments at the clips in ``directory``; returns how many were linked.

    Every manifest segment must match one of the demo's segments by frame range and its files
    must exist; otherwise nothing changes.
    """
    manifest_path = directory / "manifest.json"
    if not manifest_path.is_file():
        raise ClipsError(f"{directory}: no manifest.json (render with `phirl demos render` first)")
    try:
        manifest = json.loads(manifest_path.read_text())
        entries = dict(manifest["demos"])
    except (json.JSONDecodeError, KeyError, TypeError, ValueError) as exc:
        raise ClipsError(f"{manifest_path}: not a clips manifest ({exc})") from exc
    demos = {d.name: d for d in dataset.demos}
    unknown = sorted(set(entries) - set(demos))
    if unknown:
        raise ClipsError(f"the manifest has demos that dataset {dataset.name!r} lacks: {unknown[:5]}")
    updates = []
    root = directory.resolve()
    for name, entry in entries.items():
        by_frames = {(s.start_frame, s.end_frame): s for s in demos[name].segments}
        for seg in entry.get("segments", []):
            key = (int(seg["start_frame"]), int(seg["end_frame"]))
            if key not in by_frames:
                raise ClipsError(f"{name}: no segment with frames {key[0]}-{key[1]} in the dataset")
            for rel in (seg["clip"], seg["poster"]):
                _inside(root, rel, name)
            updates.append((by_frames[key], seg["clip"], seg["poster"]))
    for segment, clip, poster in updates:
        segment.clip, segment.poster = clip, poster
    dataset.clips_dir = str(directory.resolve())
    session.flush()
    return len(updates)


def _inside(root: Path, rel: object, demo: str) -> None:
    """A manifest's file must be a plain file under the clips folder: no ``..``, absolute path or link."""
    if not isinstance(rel, str) or not rel or Path(rel).is_absolute() or ".." in Path(rel).parts:
        raise ClipsError(f"{demo}: clip paths must be relative and inside the clips folder, got {rel!r}")
    path = root / rel
    if path.is_symlink() or any(p.is_symlink() for p in path.parents if p != root and p.is_relative_to(root)):
        raise ClipsError(f"{demo}: {rel} is a symbolic link; clips must be plain files in the folder")
    if not path.resolve().is_relative_to(root) or not path.is_file():
        raise ClipsError(f"{demo}: missing file {rel}")
