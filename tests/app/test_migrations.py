"""Migrations reach head on an empty DB, agree with the ORM models, and go down and up again."""

from __future__ import annotations

from alembic import command
from alembic.autogenerate import compare_metadata
from alembic.migration import MigrationContext
from sqlalchemy import inspect

from app.config import Settings
from app.db import alembic_config, make_engine, upgrade_to_head
from app.models import Base

TABLES = {"jobs", "datasets", "episodes", "policies", "eval_runs", "eval_trials", "studies"}


def test_upgrade_empty_db_creates_all_tables(data_dir):
    url = Settings(data_dir=data_dir).db_url
    upgrade_to_head(url)
    engine = make_engine(url)
    names = set(inspect(engine).get_table_names())
    assert names >= TABLES
    assert "alembic_version" in names
    engine.dispose()


def test_models_and_migrations_agree(data_dir):
    url = Settings(data_dir=data_dir).db_url
    upgrade_to_head(url)
    engine = make_engine(url)
    with engine.connect() as conn:
        diff = compare_metadata(MigrationContext.configure(conn), Base.metadata)
    engine.dispose()
    assert diff == [], f"models differ from migrations: {diff}"


def test_downgrade_to_base_and_back(data_dir):
    url = Settings(data_dir=data_dir).db_url
    cfg = alembic_config(url)
    command.upgrade(cfg, "head")
    command.downgrade(cfg, "base")
    engine = make_engine(url)
    assert not (TABLES & set(inspect(engine).get_table_names()))
    engine.dispose()
    command.upgrade(cfg, "head")


def test_sqlite_pragmas_wal_and_foreign_keys(settings):
    engine = make_engine(settings.db_url)
    with engine.connect() as conn:
        assert conn.exec_driver_sql("PRAGMA journal_mode").scalar() == "wal"
        assert conn.exec_driver_sql("PRAGMA foreign_keys").scalar() == 1
    engine.dispose()
