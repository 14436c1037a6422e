"""`python -m app serve`: migrate the DB, start worker process(es), serve the app.

This is what `make run` calls: the whole system on one machine with embedded defaults.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys

import uvicorn

from app.main import create_app
from control.db import upgrade_to_head
from control.settings import Settings


def start_workers(n: int) -> list[subprocess.Popen]:
    """Worker processes that also exit by themselves if this process dies (--parent-pid)."""
    env = dict(os.environ)
    cmd = [sys.executable, "-m", "worker", "run", "--parent-pid", str(os.getpid())]
    return [subprocess.Popen(cmd, env=env) for _ in range(n)]


def _exit_on_sigterm(signum: int, _frame: object) -> None:
    # uvicorn restores the previous SIGTERM handler after its graceful shutdown and re-raises
    # the signal: with this handler that becomes SystemExit, so `finally` stops the workers.
    raise SystemExit(0)


def stop_workers(procs: list[subprocess.Popen], timeout: float = 20.0) -> None:
    """SIGTERM lets each worker release its job; SIGKILL only if it does not stop in time."""
    for p in procs:
        if p.poll() is None:
            p.send_signal(signal.SIGTERM)
    for p in procs:
        try:
            p.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            p.kill()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m app", description=__doc__)
    sub = parser.add_subparsers(dest="cmd", required=True)
    serve = sub.add_parser("serve", help="migrate, start workers, serve the dashboard")
    serve.add_argument("--workers", type=int, default=1, help="worker processes (0: none)")
    sub.add_parser("migrate", help="upgrade the DB to the latest migration")
    args = parser.parse_args(argv)

    try:
        settings = Settings()
    except ValueError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    settings.ensure_dirs()
    upgrade_to_head(settings.db_url)
    if args.cmd == "migrate":
        print(f"database at head: {settings.db_url}")
        return 0

    signal.signal(signal.SIGTERM, _exit_on_sigterm)
    procs = start_workers(args.workers)
    print(
        f"Constraint Lab: http://{settings.host}:{settings.port}/  "
        f"(data dir {settings.data_dir.resolve()}, {args.workers} worker(s))",
        flush=True,
    )
    try:
        uvicorn.run(create_app(settings), host=settings.host, port=settings.port, log_level="info")
    finally:
        stop_workers(procs)
    return 0
