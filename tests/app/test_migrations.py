"""Migrations reach head on an empty DB, agree with the ORM models, and go down and up again."""

from __future__ import annotations

import pytest
from alembic import command
from alembic.autogenerate import compare_metadata
from alembic.migration import MigrationContext
from alembic.script import ScriptDirectory
from sqlalchemy import inspect

from control.db import alembic_config, make_engine, schema_problem, upgrade_to_head
from control.models import Base
from control.settings import Settings
from tests.conftest import worker_cli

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


@pytest.mark.sqlite
def test_sqlite_pragmas_wal_and_foreign_keys(settings):
    engine = make_engine(settings.db_url)
    with engine.connect() as conn:
        assert conn.exec_driver_sql("PRAGMA journal_mode").scalar() == "wal"
        assert conn.exec_driver_sql("PRAGMA foreign_keys").scalar() == 1
    engine.dispose()


def test_0002_backfills_worlds_from_the_old_grip_force_floats(data_dir):
    """A 0001 database: a 16 N scripted dataset, its subset, a default one, a policy on the
    subset and a 25 N run; after 0002 each row holds the WorldConfig its float described."""
    from sqlalchemy import text

    from control.world import WORLDS, WorldConfig

    url = Settings(data_dir=data_dir).db_url
    cfg = alembic_config(url)
    command.upgrade(cfg, "0001")
    engine = make_engine(url)
    now = "2026-12-15 00:00:00"
    with engine.begin() as conn:
        conn.execute(text(
            "INSERT INTO datasets (id, name, kind, parent_id, params, stats, created_at) VALUES "
            "(1, 'src16', 'scripted', NULL, '{\"grip_force_n\": 16.0}', '{}', :t),"
            "(2, 'sub', 'subset', 1, '{\"n\": 3}', '{}', :t),"
            "(3, 'plain', 'scripted', NULL, '{}', '{}', :t)"
        ), {"t": now})  # fmt: skip
        conn.execute(text(
            "INSERT INTO policies (id, name, dataset_id, preset, config, step, metrics, "
            "created_at) VALUES (1, 'p', 2, 'smoke', '{}', 0, '{}', :t)"
        ), {"t": now})  # fmt: skip
        conn.execute(text(
            "INSERT INTO eval_runs (id, policy_id, n_trials, seed, params, summary, created_at)"
            " VALUES (1, 1, 5, 0, '{\"grip_force_n\": 25.0}', '{}', :t)"
        ), {"t": now})  # fmt: skip
    command.upgrade(cfg, "0002")
    with engine.connect() as conn:
        ds = dict(conn.execute(text("SELECT id, world FROM datasets")).all())
        pol = conn.execute(text("SELECT world FROM policies")).scalar()
        run = conn.execute(text("SELECT world FROM eval_runs")).scalar()
    engine.dispose()
    import json

    def world(raw: str | dict) -> WorldConfig:  # SQLite returns JSON text, PostgreSQL a dict
        return WorldConfig.model_validate(json.loads(raw) if isinstance(raw, str) else raw)

    assert world(ds[1]) == WORLDS["firm-16N"] and world(ds[2]) == WORLDS["firm-16N"]
    assert world(ds[3]) == WORLDS["tight-9N"]
    assert world(pol) == WORLDS["firm-16N"]
    assert world(run).grip_force_n == 25.0 and world(run).name == "tight-9N*"


def test_worker_commands_refuse_a_database_behind_the_code(data_dir):
    """A data dir made by an older checkout has the tables but not the later columns: the CLI
    names the revision and the fix instead of failing deep inside a job on a missing column."""
    url = Settings(data_dir=data_dir).db_url
    cfg = alembic_config(url)
    assert "not migrated" in schema_problem(url)
    (head,) = ScriptDirectory.from_config(cfg).get_heads()
    previous = ScriptDirectory.from_config(cfg).get_revision(head).down_revision
    command.upgrade(cfg, previous)
    problem = schema_problem(url)
    assert f"at migration {previous}" in problem and f"needs {head}" in problem
    out = worker_cli(data_dir, "train", "--dataset", "1")
    assert out.returncode == 2
    assert f"error: database at migration {previous}" in out.stderr
    assert "python -m app migrate" in out.stderr and "Traceback" not in out.stderr
    upgrade_to_head(url)
    assert schema_problem(url) is None
