"""Shared fixtures: temporary data dirs with a migrated DB, live servers on free ports, and
worker processes. Everything listens on 127.0.0.1 and stops by itself."""

from __future__ import annotations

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


@pytest.fixture
def data_dir(tmp_path: Path) -> Path:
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
