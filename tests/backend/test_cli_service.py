"""The service's commands: db upgrade / downgrade, seed, and `demos import` adding to the database."""

from __future__ import annotations

from pathlib import Path

import pytest
from sqlalchemy import create_engine, func, select
from typer.testing import CliRunner

from backend.cli import app
from backend.core.config import get_settings
from backend.db.models import Annotator, Campaign, Dataset, Demo, ProgressLabel, Segment, Source
from phirl.demos.hdf5 import read_dataset
from phirl.tasks import resolve_task


@pytest.fixture
def env(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    monkeypatch.setenv("PHIRL_DATA_DIR", str(tmp_path / "data"))
    monkeypatch.delenv("PHIRL_DATABASE_URL", raising=False)
    monkeypatch.delenv("PHIRL_ADMIN_TOKEN", raising=False)
    get_settings.cache_clear()
    yield tmp_path / "data"
    get_settings.cache_clear()


def _count(db: Path, model: type) -> int:
    engine = create_engine(f"sqlite:///{db}")
    with engine.connect() as conn:
        n = conn.scalar(select(func.count()).select_from(model))
    engine.dispose()
    return int(n or 0)


def test_upgrade_seed_import(env: Path, demo_file: Path) -> None:
    runner = CliRunner()
    r = runner.invoke(app, ["demos", "import", str(demo_file), "--name", "early"])
    assert r.exit_code == 0 and "phirl db upgrade" in r.output  # no database yet: says what to do
    assert runner.invoke(app, ["db", "upgrade"]).exit_code == 0
    db = env / "phirl.db"
    first = runner.invoke(app, ["seed", "--demos", "6"])
    assert first.exit_code == 0 and "token (shown once)" in first.output
    assert "http://127.0.0.1:8000/#token=phirl_" in first.output  # the annotator's sign-in link
    assert len(list((env / "clips" / "demo-fastlift-mh").glob("demo_*/seg_*.mp4"))) == 6 * 10
    again = runner.invoke(app, ["seed", "--demos", "6"])
    assert again.exit_code == 0 and "already seeded" in again.output and "token" not in again.output
    assert (_count(db, Dataset), _count(db, Campaign), _count(db, Annotator)) == (1, 1, 2)
    # simulated labels for the campaign's segments (issue 19, 1): the oracle's progress, rounded
    labelled = runner.invoke(app, ["seed", "--simulated-labels"])
    assert labelled.exit_code == 0 and "10 simulated labels added" in labelled.output, labelled.output
    assert "0 simulated labels added" in runner.invoke(app, ["seed", "--simulated-labels"]).output
    engine = create_engine(f"sqlite:///{db}")
    with engine.connect() as conn:
        rows = conn.execute(
            select(Demo.name, Segment.end_frame, ProgressLabel.value, ProgressLabel.source, Annotator.name)
            .join(Segment, Segment.id == ProgressLabel.segment_id)
            .join(Demo, Demo.id == Segment.demo_id)
            .join(Annotator, Annotator.id == ProgressLabel.annotator_id)
        ).all()
        path = conn.scalar(select(Dataset.path))
    engine.dispose()
    demos = {d.name: d for d in read_dataset(path, load_obs=False).demos}
    oracle = resolve_task("fastlift").progress_from_state
    assert oracle is not None and len(rows) == 10 and {r[3] for r in rows} == {Source.simulated}
    assert {r[4] for r in rows} == {"simulated"}
    for name, end, value, _source, _who in rows:
        assert value == min(100.0, max(0.0, round(oracle(demos[name].states[end]))))
    r = runner.invoke(app, ["demos", "import", str(demo_file), "--name", "fl"])
    assert r.exit_code == 0 and "added to the service database" in r.output
    assert _count(db, Dataset) == 2
    r = runner.invoke(app, ["demos", "import", str(demo_file), "--name", "fl", "--force"])
    assert r.exit_code == 0 and "already has a dataset named 'fl'" in r.output
    assert runner.invoke(app, ["db", "downgrade"]).exit_code == 0
