"""Migrations go up and down on both databases, and the models agree with the migration head."""

from __future__ import annotations

import pytest
from alembic.autogenerate import compare_metadata
from alembic.migration import MigrationContext
from sqlalchemy import inspect

from backend.core import db as dbmod
from backend.core.db import Base
from backend.core.models import Base as ModelsBase  # noqa: F401  (registers the tables)


@pytest.fixture
def fresh_url(db_kind, tmp_path, create_pg_database) -> str:
    if db_kind == "sqlite":
        return f"sqlite:///{tmp_path / 'fresh.db'}"
    return create_pg_database("exo_test_migr")


def _tables(url: str) -> set[str]:
    engine = dbmod.make_engine(url)
    try:
        return set(inspect(engine).get_table_names())
    finally:
        engine.dispose()


def test_upgrade_downgrade_upgrade(fresh_url):
    dbmod.upgrade(fresh_url)
    model_tables = set(Base.metadata.tables)
    assert model_tables <= _tables(fresh_url)
    engine = dbmod.make_engine(fresh_url)
    assert dbmod.current_revision(engine) == dbmod.head_revision()
    engine.dispose()
    dbmod.downgrade(fresh_url, "base")
    assert _tables(fresh_url) - {"alembic_version"} == set()
    dbmod.upgrade(fresh_url)
    assert model_tables <= _tables(fresh_url)


def test_every_revision_steps_down_and_up(fresh_url):
    from alembic.script import ScriptDirectory

    script = ScriptDirectory.from_config(dbmod.alembic_config(fresh_url))
    revisions = [r.revision for r in script.walk_revisions("base", "heads")]
    dbmod.upgrade(fresh_url)
    for _ in revisions:  # head first
        dbmod.downgrade(fresh_url, "-1")
        dbmod.upgrade(fresh_url, "+1")
        dbmod.downgrade(fresh_url, "-1")
    engine = dbmod.make_engine(fresh_url)
    assert dbmod.current_revision(engine) is None
    engine.dispose()


def test_models_match_migration_head(db_url):
    """Autogenerate against a database at the head finds nothing to do: no model change lacks a migration."""
    engine = dbmod.make_engine(db_url)
    try:
        with engine.connect() as conn:
            ctx = MigrationContext.configure(conn, opts={"compare_type": True})
            diffs = compare_metadata(ctx, Base.metadata)
    finally:
        engine.dispose()
    assert diffs == [], f"models and migrations differ (write a migration): {diffs}"
