"""Shared fixtures: temporary data dirs with a migrated DB, live servers on free ports, and
worker processes. Everything listens on 127.0.0.1 and stops by itself."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_until(predicate, timeout: float = 30.0, interval: float = 0.05, what: str = "condition"):
    """Poll `predicate` until it returns a truthy value; fail the test with `what` on timeout."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(interval)
    raise AssertionError(f"timed out after {timeout:.0f}s waiting for {what}")


TEST_DB_ENV = "CLAB_TEST_DATABASE_URL"  # a server's admin URL: DB-facing tests run on it


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line(
        "markers", "db: uses the database (a data dir, settings or queue); `make test-postgres`"
    )
    config.addinivalue_line(
        "markers", "sqlite: tests SQLite itself (pragmas, its file locks); not run on PostgreSQL"
    )


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Every test that reaches the DB through the fixtures below is marked `db`: the
    selection `make test-postgres` runs, so a new DB-facing test cannot be forgotten."""
    for item in items:
        if "database_url" in getattr(item, "fixturenames", ()):
            item.add_marker(pytest.mark.db)


@pytest.fixture
def database_url(monkeypatch: pytest.MonkeyPatch) -> Iterator[str | None]:
    """None (SQLite in the data dir) unless CLAB_TEST_DATABASE_URL names a server: then a fresh
    database on it for this test, exported as CLAB_DATABASE_URL so that every Settings, the app
    and worker processes started with `worker_env` use it; dropped afterwards."""
    admin_url = os.environ.get(TEST_DB_ENV)
    if not admin_url:
        yield None
        return
    from tests.pg import fresh_database

    with fresh_database(admin_url) as url:
        monkeypatch.setenv("CLAB_DATABASE_URL", url)
        yield url


@pytest.fixture(scope="session")
def postgres_admin_url() -> Iterator[str]:
    """A PostgreSQL server for the tests of PostgreSQL itself (SKIP LOCKED, its locks): the one
    CLAB_TEST_DATABASE_URL names, else a throwaway one for this session, so that they run in
    the default suite too (.ci/run installs Debian's `postgresql`)."""
    admin_url = os.environ.get(TEST_DB_ENV)
    if admin_url:
        yield admin_url
        return
    from tests.pg import running_server

    with running_server() as server:
        yield server.url()


@pytest.fixture
def data_dir(tmp_path: Path, database_url: str | None) -> Path:
    d = tmp_path / "var"
    d.mkdir()
    return d


@pytest.fixture
def settings(data_dir: Path):
    from control.db import upgrade_to_head
    from control.settings import Settings

    s = Settings(data_dir=data_dir, lease_seconds=2.0, worker_poll_seconds=0.05)
    upgrade_to_head(s.db_url)
    return s


@pytest.fixture
def queue(settings):
    from control.db import make_engine, make_session_factory
    from control.queue import JobQueue

    engine = make_engine(settings.db_url)
    yield JobQueue(make_session_factory(engine), settings.lease_seconds, settings.max_attempts)
    engine.dispose()


def worker_env(data_dir: Path, **extra: str) -> dict[str, str]:
    env = dict(os.environ)
    env.update(
        CLAB_DATA_DIR=str(data_dir),
        CLAB_LEASE_SECONDS="2",
        CLAB_WORKER_POLL_SECONDS="0.05",
        PYTHONPATH=str(REPO),
        **extra,
    )
    return env


def serving(url: str) -> bool:
    """The app at `url` answers its health check (False while it starts)."""
    import httpx

    try:
        return httpx.get(f"{url}/api/health", timeout=1).status_code == 200
    except httpx.HTTPError:
        return False


def worker_cli(data_dir: Path, *args: str) -> subprocess.CompletedProcess:
    """`python -m worker ARGS` against `data_dir`, as a user would run it."""
    return subprocess.run(
        [sys.executable, "-m", "worker", *args],
        cwd=REPO, env=worker_env(data_dir), capture_output=True, text=True, timeout=600,
    )  # fmt: skip


def json_out(text: str) -> dict:
    """A command's JSON result (pybullet prints its build banner to stdout first)."""
    return json.loads(text[text.index("{") :])


def add_rows(db_url: str, *rows) -> list[int]:  # noqa: ANN002 - ORM rows
    """Insert ORM rows the API cannot make cheaply; their ids, in order."""
    from control.db import make_engine, make_session_factory, session_scope

    engine = make_engine(db_url)
    with session_scope(make_session_factory(engine)) as s:
        for r in rows:
            s.add(r)
            s.flush()
        ids = [r.id for r in rows]
    engine.dispose()
    return ids


class WorkerProcs:
    """Starts `python -m worker` processes against a data dir; kills leftovers at teardown."""

    def __init__(self, data_dir: Path) -> None:
        self.data_dir = data_dir
        self.procs: list[subprocess.Popen] = []

    def start(self, *args: str, **env: str) -> subprocess.Popen:
        proc = subprocess.Popen(
            [sys.executable, "-m", "worker", "run", *args],
            cwd=REPO,
            env=worker_env(self.data_dir, **env),
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
        )
        self.procs.append(proc)
        return proc

    def stop_all(self) -> None:
        for p in self.procs:
            if p.poll() is None:
                p.kill()
            p.wait(timeout=10)


@pytest.fixture
def workers(data_dir: Path) -> Iterator[WorkerProcs]:
    w = WorkerProcs(data_dir)
    yield w
    w.stop_all()


class ThreadedServer:
    """uvicorn serving an app on a free loopback port in a background thread."""

    def __init__(self, app) -> None:  # noqa: ANN001
        import uvicorn

        self.port = free_port()
        config = uvicorn.Config(app, host="127.0.0.1", port=self.port, log_level="warning")
        self.server = uvicorn.Server(config)
        self.thread = threading.Thread(target=self.server.run, daemon=True)

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def __enter__(self) -> ThreadedServer:
        self.thread.start()
        wait_until(lambda: self.server.started, timeout=20, what="uvicorn start")
        return self

    def __exit__(self, *exc: object) -> None:
        self.server.should_exit = True
        self.thread.join(timeout=10)


@pytest.fixture
def live_app(settings) -> Iterator[ThreadedServer]:
    """The real app over real HTTP, on a migrated temporary DB."""
    from app.main import create_app

    with ThreadedServer(create_app(settings)) as server:
        yield server
