"""Engine and session factories; SQLite gets WAL, foreign keys and a busy timeout on every
connection, PostgreSQL (psycopg 3, the `postgres` extra) a lock timeout of the same length, and
both a pool as large as the threads that may hold a session at once."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from sqlalchemy import Engine, create_engine, event
from sqlalchemy.orm import Session, sessionmaker

MIGRATIONS_DIR = Path(__file__).resolve().parent.parent / "migrations"
# ids (and trial indices) are INTEGER columns: int4 on PostgreSQL, whose bound casts fail past
# it (a 500, issue 16); SQLite's int8 is wider. A larger id can never name a row on either.
ROW_ID_MAX = 2**31 - 1
BUSY_TIMEOUT_S = 30.0


def make_engine(url: str, pool_size: int = 8, busy_timeout_s: float = BUSY_TIMEOUT_S) -> Engine:
    """Create an engine whose pool holds `pool_size` connections (the app passes its thread
    count: a request thread waiting on the pool while a finished one waits on a thread for
    its commit is a deadlock that only the pool timeout ends). SQLite: WAL (readers never
    block the worker), FKs, and a busy timeout so that concurrent writers queue."""
    if url.startswith("sqlite"):
        engine = create_engine(
            url,
            connect_args={"check_same_thread": False, "timeout": busy_timeout_s},
            pool_size=pool_size,
            max_overflow=pool_size,
        )

        @event.listens_for(engine, "connect")
        def _sqlite_pragmas(dbapi_conn, _record) -> None:  # noqa: ANN001
            cur = dbapi_conn.cursor()
            cur.execute("PRAGMA journal_mode=WAL")
            cur.execute("PRAGMA foreign_keys=ON")
            cur.execute(f"PRAGMA busy_timeout={int(busy_timeout_s * 1000)}")
            cur.execute("PRAGMA synchronous=NORMAL")
            cur.close()

        return engine
    connect_args: dict[str, object] = {}
    if is_postgres(url):
        # the busy timeout's counterpart: a statement waiting longer than this for a row or
        # table lock fails with lock_not_available, which the queue retries as transient
        connect_args["options"] = f"-c lock_timeout={int(busy_timeout_s * 1000)}"
    return create_engine(
        url,
        pool_pre_ping=True,
        pool_size=pool_size,
        max_overflow=pool_size,
        connect_args=connect_args,
    )


def is_postgres(url: str) -> bool:
    """`postgresql://` or `postgresql+<driver>://` (psycopg 3 is the tested one)."""
    return url.split(":", 1)[0].split("+", 1)[0] == "postgresql"


def make_session_factory(engine: Engine) -> sessionmaker[Session]:
    return sessionmaker(bind=engine, expire_on_commit=False)


@contextmanager
def session_scope(factory: sessionmaker[Session]) -> Iterator[Session]:
    """A transaction: commit on success, roll back on error."""
    session = factory()
    try:
        yield session
        session.commit()
    except BaseException:
        session.rollback()
        raise
    finally:
        session.close()


def schema_problem(url: str) -> str | None:
    """Why the DB at `url` cannot serve this code (None when it is at the migrations' head).

    A data dir created by an older checkout has the tables but lacks later columns; checking the
    Alembic revision turns what would be a raw "no such column" deep inside a job into a message
    naming the fix.
    """
    from alembic.runtime.migration import MigrationContext
    from alembic.script import ScriptDirectory

    engine = make_engine(url)
    try:
        with engine.connect() as conn:
            current = MigrationContext.configure(conn).get_current_heads()
    finally:
        engine.dispose()
    head = ScriptDirectory.from_config(alembic_config(url)).get_heads()
    if not current:
        return "database not migrated: run `python -m app migrate`"
    if set(current) != set(head):
        return (
            f"database at migration {', '.join(current)}, this code needs {', '.join(head)}: "
            "run `python -m app migrate`"
        )
    return None


def alembic_config(url: str):  # noqa: ANN201 - alembic type imported lazily
    from alembic.config import Config

    cfg = Config()
    cfg.set_main_option("script_location", str(MIGRATIONS_DIR))
    cfg.set_main_option("sqlalchemy.url", url.replace("%", "%%"))
    return cfg


def upgrade_to_head(url: str) -> None:
    """Apply every Alembic migration; safe to call on an up-to-date DB."""
    from alembic import command

    command.upgrade(alembic_config(url), "head")
