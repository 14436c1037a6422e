"""A throwaway PostgreSQL server for the tests and the bench, and a fresh database per test.

Debian's `postgresql` package (binaries in /usr/lib/postgresql/<version>/bin); initdb and the
server refuse to run as root, so as root they run as the `postgres` user (`runuser -u postgres
--`) on a temporary directory it owns. The server listens on a free loopback port with trust
authentication and a socket in that directory (nothing of the system's cluster is touched), and
is stopped and deleted at the end.

`python -m tests.pg run -- CMD...` starts one, runs CMD with CLAB_TEST_DATABASE_URL set to its
admin URL (the `database_url` fixture in tests/conftest.py then gives every DB-facing test a
database of its own on it), stops it and exits with CMD's status: `make test-postgres`.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import tempfile
import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

from tests.conftest import free_port

PG_ROOT = Path("/usr/lib/postgresql")
PG_USER = "postgres"
TEST_DB_ENV = "CLAB_TEST_DATABASE_URL"
DRIVER = "postgresql+psycopg"
# a throwaway cluster: durability buys nothing, so commits do not wait for the disk
FAST = {"fsync": "off", "synchronous_commit": "off", "full_page_writes": "off"}


def find_bin_dir() -> Path:
    """The newest installed server's bin directory (or the one on PATH)."""
    versions = sorted(
        (p for p in PG_ROOT.glob("*/bin") if (p / "initdb").exists()),
        key=lambda p: int(p.parent.name) if p.parent.name.isdigit() else 0,
    )
    if versions:
        return versions[-1]
    initdb = shutil.which("initdb")
    if initdb:
        return Path(initdb).parent
    raise FileNotFoundError(
        "no PostgreSQL server found (apt-get install postgresql); looked in "
        f"{PG_ROOT}/*/bin and PATH"
    )


def _as_server_user() -> list[str]:
    return ["runuser", "-u", PG_USER, "--"] if os.geteuid() == 0 else []


@dataclass
class PostgresServer:
    """One running cluster: `root` holds its data, log and socket; `port` is on 127.0.0.1."""

    bin_dir: Path
    root: Path
    port: int

    @property
    def data(self) -> Path:
        return self.root / "data"

    @property
    def log(self) -> Path:
        return self.root / "server.log"

    def url(self, database: str = "postgres") -> str:
        return f"{DRIVER}://{PG_USER}@127.0.0.1:{self.port}/{database}"

    def _run(self, *args: str) -> None:
        cmd = [*_as_server_user(), str(self.bin_dir / args[0]), *args[1:]]
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
        if proc.returncode != 0:
            log = self.log.read_text()[-4000:] if self.log.exists() else ""
            raise RuntimeError(f"{' '.join(cmd)} failed:\n{proc.stdout}{proc.stderr}{log}")

    @classmethod
    def start(cls, settings: dict[str, str] | None = None) -> PostgresServer:
        """initdb a new cluster in a temporary directory and start it (waits until it accepts
        connections). `settings` are server options on top of FAST (e.g. {"fsync": "on"})."""
        root = Path(tempfile.mkdtemp(prefix="clab-pg-"))
        if os.geteuid() == 0:
            shutil.chown(root, PG_USER, PG_USER)
        server = cls(bin_dir=find_bin_dir(), root=root, port=free_port())
        options = {
            **FAST,
            "max_connections": "300",
            **(settings or {}),
            "listen_addresses": "127.0.0.1",
            "unix_socket_directories": str(root),
        }
        try:
            server._run(
                "initdb", "-D", str(server.data), "-U", PG_USER, "--auth=trust",
                "-E", "UTF8", "--locale=C", "--no-sync",
            )  # fmt: skip
            opts = " ".join(f"-c {k}={v}" for k, v in options.items())
            server._run(
                "pg_ctl", "start", "-w", "-t", "60", "-D", str(server.data), "-l",
                str(server.log), "-o", f"-p {server.port} {opts}",
            )  # fmt: skip
        except BaseException:
            shutil.rmtree(root, ignore_errors=True)
            raise
        return server

    def stop(self) -> None:
        """Stop the server (fast shutdown: open sessions are ended) and delete its files."""
        try:
            if (self.data / "postmaster.pid").exists():
                self._run("pg_ctl", "stop", "-w", "-t", "60", "-m", "fast", "-D", str(self.data))
        finally:
            shutil.rmtree(self.root, ignore_errors=True)

    def __enter__(self) -> PostgresServer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()


@contextmanager
def running_server(settings: dict[str, str] | None = None) -> Iterator[PostgresServer]:
    server = PostgresServer.start(settings)
    with server:
        yield server


@contextmanager
def fresh_database(admin_url: str) -> Iterator[str]:
    """A new, empty database on the server of `admin_url`; yields its URL and drops it after
    (WITH (FORCE): connections a test left open are ended, so the drop cannot hang)."""
    from sqlalchemy import create_engine, text
    from sqlalchemy.engine import make_url
    from sqlalchemy.pool import NullPool

    name = f"clab_t_{uuid.uuid4().hex[:16]}"
    engine = create_engine(admin_url, isolation_level="AUTOCOMMIT", poolclass=NullPool)
    try:
        with engine.connect() as conn:
            conn.execute(text(f'CREATE DATABASE "{name}"'))
        try:
            yield make_url(admin_url).set(database=name).render_as_string(hide_password=False)
        finally:
            with engine.connect() as conn:
                conn.execute(text(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)'))
    finally:
        engine.dispose()


def enqueue_noops(url: str, n: int) -> list[int]:
    """`n` queued noop jobs in one transaction (a race's or a bench's input); their ids."""
    from control.db import make_engine, make_session_factory, session_scope
    from control.models import Job
    from control.queue import validate_params

    params = validate_params("noop", {"seconds": 0.0, "steps": 1})
    engine = make_engine(url)
    try:
        with session_scope(make_session_factory(engine)) as s:
            jobs = [Job(kind="noop", params=params) for _ in range(n)]
            s.add_all(jobs)
            s.flush()
            return [j.id for j in jobs]
    finally:
        engine.dispose()


def claim_loop(url: str, worker_id: str, gate, out, finish: bool) -> None:  # noqa: ANN001
    """One worker process of a race: connect, wait at `gate` (a Barrier) with the others, then
    claim jobs (and mark each succeeded when `finish`) until none is left; puts (worker_id,
    claimed ids) on `out`."""
    from control.db import make_engine, make_session_factory
    from control.queue import JobQueue

    engine = make_engine(url, pool_size=1)
    queue = JobQueue(make_session_factory(engine), lease_seconds=600.0)
    with engine.connect():
        pass  # the connection is open before the start, so the race times claims only
    mine: list[int] = []
    gate.wait()
    while (job := queue.claim(worker_id)) is not None:
        mine.append(job.id)
        if finish:
            queue.succeed(job.id, worker_id)
    engine.dispose()
    out.put((worker_id, mine))


def claim_race(
    url: str, n_workers: int, finish: bool = True, timeout_s: float = 600.0
) -> tuple[dict[str, list[int]], float]:
    """Start `n_workers` processes running `claim_loop` at once (spawned: no inherited
    connections); returns {worker_id: claimed ids} and the seconds from the start to the
    last process's report."""
    import multiprocessing as mp
    import queue as stdlib_queue
    import threading
    import time

    ctx = mp.get_context("spawn")
    gate, out = ctx.Barrier(n_workers + 1), ctx.Queue()
    names = [f"racer-{i}" for i in range(n_workers)]
    procs = [ctx.Process(target=claim_loop, args=(url, n, gate, out, finish)) for n in names]
    for p in procs:
        p.start()
    try:
        gate.wait(timeout=timeout_s)
        t0 = time.perf_counter()
        claimed = dict(out.get(timeout=timeout_s) for _ in names)
        elapsed = time.perf_counter() - t0
        for p in procs:
            p.join(timeout=60)
        return claimed, elapsed
    except (stdlib_queue.Empty, threading.BrokenBarrierError) as err:
        raise RuntimeError(f"claim race: a process did not report ({err!r})") from err
    finally:
        for p in procs:
            if p.is_alive():
                p.kill()
                p.join(timeout=10)


def main(argv: list[str]) -> int:
    """`run -- CMD...`: CMD against a throwaway server (CLAB_TEST_DATABASE_URL set)."""
    if len(argv) < 3 or argv[:2] != ["run", "--"]:
        print("usage: python -m tests.pg run -- CMD [ARGS...]", file=sys.stderr)
        return 2
    # SIGTERM (e.g. from `timeout`) unwinds through running_server's cleanup instead of leaving
    # the server behind; the command gets the same signal from the terminal or timeout's group.
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))
    with running_server() as server:
        print(f"PostgreSQL on 127.0.0.1:{server.port} ({server.bin_dir})", flush=True)
        env = {**os.environ, TEST_DB_ENV: server.url()}
        return subprocess.call(argv[2:], env=env)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
