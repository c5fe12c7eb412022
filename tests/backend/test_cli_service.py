"""The service's commands: db upgrade / downgrade, seed, and `demos import` adding to the database."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from fastapi.testclient import TestClient
from sqlalchemy import create_engine, func, select
from typer.testing import CliRunner

from backend.cli import app
from backend.core.config import get_settings
from backend.db.models import Annotator, Campaign, Dataset, Demo, ProgressLabel, Segment, Source
from backend.main import create_app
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


def _token(output: str) -> str:
    """The token a command printed (one unbroken word, whatever the terminal's width)."""
    match = re.search(r"shown once\): (phirl_\S+)", output)
    assert match, output
    return match.group(1)


def test_printed_links_use_the_public_url(env: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # issue 19: a sign-in link always said 127.0.0.1:8000 unless each command was given --url
    monkeypatch.setenv("PHIRL_PUBLIC_URL", "https://phirl.lab.example/")
    get_settings.cache_clear()
    runner = CliRunner()
    assert runner.invoke(app, ["db", "upgrade"]).exit_code == 0
    seeded = runner.invoke(app, ["seed", "--demos", "4"])
    assert seeded.exit_code == 0, seeded.output
    assert re.search(r"https://phirl\.lab\.example/#token=phirl_\S+", seeded.output)  # one slash
    boss = runner.invoke(app, ["accounts", "add", "boss", "--role", "researcher"])
    assert f"https://phirl.lab.example/dashboard.html#token={_token(boss.output)}" in boss.output
    again = runner.invoke(app, ["accounts", "token", "boss", "--url", "http://lab:9000"])
    assert f"http://lab:9000/dashboard.html#token={_token(again.output)}" in again.output  # --url wins
    assert "127.0.0.1" not in seeded.output + boss.output + again.output


@pytest.mark.parametrize(
    ("variable", "value", "said"),
    [
        ("PHIRL_PUBLIC_URL", "lab:9000", "PHIRL_PUBLIC_URL='lab:9000': an http(s) address"),
        ("PHIRL_PUBLIC_URL", "https://lab/?next=x", "without ? or #"),
        ("PHIRL_ADMIN_TOKEN", "phirl_short", "PHIRL_ADMIN_TOKEN: String should have at least 16 characters"),
    ],
)
def test_a_bad_setting_is_one_clear_line(
    env: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
    variable: str,
    value: str,
    said: str,
) -> None:
    from backend.cli import main

    monkeypatch.setenv(variable, value)
    get_settings.cache_clear()
    monkeypatch.setattr("sys.argv", ["phirl", "accounts", "list"])
    with pytest.raises(SystemExit) as ended:
        main()
    out = capsys.readouterr()
    text = out.out + out.err
    assert ended.value.code == 2 and said in text and "Traceback" not in text
    if variable == "PHIRL_ADMIN_TOKEN":
        assert value not in text  # a secret is never echoed


def test_accounts_from_the_server_s_machine(env: Path) -> None:
    # issue 19, 3: a lost admin token could not be recovered; people had to be added with curl
    runner = CliRunner()
    r = runner.invoke(app, ["accounts", "list"])
    assert r.exit_code == 2 and "phirl db upgrade" in r.output  # no database yet: what to do
    assert runner.invoke(app, ["db", "upgrade"]).exit_code == 0
    first = runner.invoke(app, ["seed", "--demos", "4"])
    lost = _token(first.output)  # the admin's first token, say lost
    added = runner.invoke(app, ["accounts", "add", "ann", "--url", "http://lab:9000"])
    assert added.exit_code == 0, added.output
    ann = _token(added.output)
    assert f"http://lab:9000/#token={ann}" in added.output  # the annotator's screen
    boss = runner.invoke(app, ["accounts", "add", "boss", "--role", "researcher"])
    assert f"http://127.0.0.1:8000/dashboard.html#token={_token(boss.output)}" in boss.output
    recovered = runner.invoke(app, ["accounts", "token", "admin", "--expires-in-days", "7"])
    assert recovered.exit_code == 0 and "valid until" in recovered.output
    refused = {
        ("accounts", "add", "ann"): "an account named 'ann' exists",
        ("accounts", "add", "x", "--role", "boss"): "role must be one of",
        ("accounts", "add", "tab\there"): "printable",
        ("accounts", "token", "nobody"): "no account named 'nobody'",
        ("accounts", "revoke", "nobody"): "no account named 'nobody'",
    }
    for args, message in refused.items():
        r = runner.invoke(app, list(args))
        assert r.exit_code == 2 and message in r.output, (args, r.output)
    with TestClient(create_app(get_settings())) as client:

        def who(token: str) -> object:
            r = client.get("/api/me", headers={"Authorization": f"Bearer {token}"})
            return r.json()["name"] if r.status_code == 200 else r.status_code

        assert who(_token(recovered.output)) == "admin" and who(lost) == "admin"
        assert who(ann) == "ann" and who(_token(boss.output)) == "boss"
        revoked = runner.invoke(app, ["accounts", "revoke", "ann"])
        assert revoked.exit_code == 0 and "revoked 1 token of 'ann'" in revoked.output
        assert who(ann) == 401
        fresh = runner.invoke(app, ["accounts", "token", "admin", "--revoke-others"])
        assert "revoked 2 other tokens of 'admin'" in fresh.output  # the lost one, the recovered one
        assert who(lost) == 401 and who(_token(fresh.output)) == "admin"
    listed = runner.invoke(app, ["accounts", "list"]).output
    lines = [line for line in listed.splitlines() if line.count("│") > 5]
    cells = [[c.strip() for c in line.split("│")[1:-1]] for line in lines]
    rows = {c[1]: c for c in cells}  # id, name, role, active, tokens in use, campaigns
    assert set(rows) == {"admin", "demo-annotator", "ann", "boss"}
    assert rows["ann"][2:5] == ["annotator", "yes", "0"]  # no token in use after the revoke
    assert rows["admin"][4] == "1"  # only the newest after --revoke-others
    assert rows["demo-annotator"][5] == "1" and rows["boss"][2] == "researcher"
