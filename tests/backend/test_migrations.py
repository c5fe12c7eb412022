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
