"""Shared fixtures: small generated datasets and labels (made fresh per test session)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from phirl.demos.generate import generate_fastlift
from phirl.demos.hdf5 import DemoDataset, write_dataset
from phirl.labels.reference_json import write_labels
from phirl.labels.simulated import SimulatedAnnotator
from phirl.tasks.fastlift import progress_from_state

# Before anything imports MuJoCo: headless rendering through EGL.
os.environ.setdefault("MUJOCO_GL", "egl")

REPO = Path(__file__).resolve().parents[1]
SHARED_REFERENCE = REPO.parent / "shared" / "reference-annotations"
DATA = Path(__file__).resolve().parent / "data"


@pytest.fixture(scope="session")
def mh_dataset() -> DemoDataset:
    return generate_fastlift("mh", 36, seed=0)


@pytest.fixture(scope="session")
def mh_files(tmp_path_factory: pytest.TempPathFactory, mh_dataset: DemoDataset) -> tuple[Path, Path]:
    root = tmp_path_factory.mktemp("mh")
    demos = root / "mh.hdf5"
    write_dataset(demos, mh_dataset)
    rng = np.random.default_rng(0)
    ann = SimulatedAnnotator(noise=3.0, rounding=5.0)
    write_labels(root / "labels", [ann.annotate(d, progress_from_state, rng) for d in mh_dataset.demos])
    return demos, root / "labels"
