"""Alembic: upgrade from empty creates the schema, downgrade removes it, upgrade again works."""

from __future__ import annotations

from pathlib import Path

import pytest
from pydantic import ValidationError
from sqlalchemy import create_engine, inspect, text

from backend.core.config import Settings
from backend.db.migrate import downgrade, upgrade
from backend.db.models import Base
from backend.db.session import make_engine
from backend.services.label_writer import writer_engine


def test_upgrade_downgrade_upgrade(db_url: str) -> None:
    upgrade(db_url)
    engine = create_engine(db_url)
    try:
        tables = set(inspect(engine).get_table_names())
        assert set(Base.metadata.tables) <= tables and "alembic_version" in tables
        downgrade(db_url)
        assert set(inspect(engine).get_table_names()) <= {"alembic_version"}
        upgrade(db_url)
        assert set(Base.metadata.tables) <= set(inspect(engine).get_table_names())
    finally:
        engine.dispose()


def test_a_downgrade_past_0007_is_refused_while_a_dataset_is_importing(db_url: str) -> None:
    """Without ``status`` a half-imported dataset would pass for a ready one."""
    upgrade(db_url)
    engine = create_engine(db_url)
    try:
        with engine.begin() as conn:
            conn.execute(
                text(
                    "INSERT INTO datasets (name, status, env_name, env_type, path, num_demos, summary,"
                    " created_at) VALUES ('half', 'importing', '', 0, '', 0, '{}', CURRENT_TIMESTAMP)"
                )
            )
        with pytest.raises(RuntimeError, match="'half' are still being imported"):
            downgrade(db_url, "0006")
        with engine.connect() as conn:
            # (SQLite's DDL is not rolled back: the later revisions are undone, 0007 is not)
            from alembic.script import ScriptDirectory

            from backend.db.migrate import alembic_config

            head = ScriptDirectory.from_config(alembic_config(db_url)).get_current_head()
            assert conn.execute(text("SELECT version_num FROM alembic_version")).scalar() in {"0007", head}
            assert conn.execute(text("SELECT status FROM datasets")).scalar() == "importing"
            conn.execute(text("DELETE FROM datasets"))
            conn.commit()
        downgrade(db_url, "0006")
        assert "status" not in {c["name"] for c in inspect(engine).get_columns("datasets")}
    finally:
        engine.dispose()


def test_the_migrations_build_exactly_the_models(db_url: str) -> None:
    """Alembic's autogenerate finds nothing to add, drop or change after ``upgrade``."""
    from alembic.autogenerate import compare_metadata
    from alembic.migration import MigrationContext

    upgrade(db_url)
    engine = create_engine(db_url)
    try:
        with engine.connect() as conn:
            diff = compare_metadata(MigrationContext.configure(conn), Base.metadata)
        assert diff == []
    finally:
        engine.dispose()


def test_sqlite_syncs_every_commit_unless_told_otherwise(tmp_path: Path) -> None:
    # issue 17: NORMAL keeps acknowledged labels through a killed process, not an OS crash: FULL
    url = f"sqlite:///{tmp_path / 'phirl.db'}"
    for engine, expected in [
        (make_engine(url), 2),  # FULL
        (make_engine(url, Settings(data_dir=tmp_path).sqlite_synchronous), 2),
        (writer_engine(url), 2),
        (make_engine(url, "NORMAL"), 1),
        (writer_engine(url, "NORMAL"), 1),
    ]:
        with engine.connect() as conn:
            assert conn.execute(text("PRAGMA synchronous")).scalar() == expected
        engine.dispose()
    with pytest.raises(ValueError, match="synchronous"):
        make_engine(url, "OFF")
    with pytest.raises(ValidationError, match="sqlite_synchronous"):
        Settings(data_dir=tmp_path, sqlite_synchronous="OFF")  # type: ignore[arg-type]


def test_0012_records_why_the_demos_of_earlier_campaigns_were_chosen(db_url: str) -> None:
    """Campaigns made before active selection: a fraction's demos are "random", a list's "named"."""
    upgrade(db_url, "0011")
    engine = create_engine(db_url)
    try:
        with engine.begin() as conn:
            conn.execute(
                text(
                    "INSERT INTO annotators (id, name, role, active, created_at) "
                    "VALUES (1, 'r', 'researcher', true, CURRENT_TIMESTAMP)"
                )
            )
            conn.execute(
                text(
                    "INSERT INTO datasets (id, name, status, env_name, env_type, path, num_demos, summary,"
                    " created_at) VALUES (1, 'd', 'ready', '', 0, '', 2, '{}', CURRENT_TIMESTAMP)"
                )
            )
            for i in (1, 2):
                conn.execute(
                    text("INSERT INTO demos (id, dataset_id, name, length) VALUES (:i, 1, :n, 10)"),
                    {"i": i, "n": f"demo_{i}"},
                )
            for cid, fraction in ((1, 0.5), (2, None), (3, 1.0)):
                conn.execute(
                    text(
                        "INSERT INTO campaigns (id, name, dataset_id, mode, fraction, seed, k, blind,"
                        " slider_start, created_by, created_at) VALUES (:c, 'c', 1, 'progress', :f, 0, 1,"
                        " true, 'previous', 1, CURRENT_TIMESTAMP)"
                    ),
                    {"c": cid, "f": fraction},
                )
                conn.execute(
                    text("INSERT INTO campaign_demos (campaign_id, demo_id) VALUES (:c, :d)"),
                    {"c": cid, "d": min(cid, 2)},
                )
        upgrade(db_url)
        with engine.connect() as conn:
            rows = conn.execute(
                text(
                    "SELECT campaign_id, criterion, round, position FROM campaign_demos ORDER BY campaign_id"
                )
            ).all()
            expected = [(1, "random", 0, None), (2, "named", 0, None), (3, "all", 0, None)]
            assert [tuple(r) for r in rows] == expected
            selections = conn.execute(text("SELECT selection, budget FROM campaigns ORDER BY id")).all()
            assert [tuple(r) for r in selections] == [("random", 1), ("random", 1), ("random", 1)]
    finally:
        engine.dispose()
