"""`python -m app serve`: migrate the DB, start worker process(es), serve the app.

This is what `make run` calls: the whole system on one machine with embedded defaults. The
workers are supervised: one that dies (killed, crashed) is restarted with backoff and logged,
and its job's lease expires and the new worker takes the job up again.
"""

from __future__ import annotations

import argparse
import logging
import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field

import uvicorn

from app.main import create_app
from control.db import upgrade_to_head
from control.settings import Settings

log = logging.getLogger("app.serve")


def start_worker() -> subprocess.Popen:
    """A worker process that also exits by itself if this process dies (--parent-pid)."""
    cmd = [sys.executable, "-m", "worker", "run", "--parent-pid", str(os.getpid())]
    return subprocess.Popen(cmd, env=dict(os.environ))


@dataclass
class Slot:
    """One supervised worker: its process, when it started, and its next restart delay."""

    proc: subprocess.Popen
    started: float
    backoff: float = 1.0
    restart_at: float | None = None


@dataclass
class Supervisor:
    """Keeps `n` workers alive: a worker that exits while serving is restarted after a delay
    that doubles on each quick death (1 s to `max_backoff`) and resets after `stable_s` of
    uptime, so a worker that crashes at start cannot spin."""

    n: int
    poll_s: float = 0.5
    max_backoff: float = 30.0
    stable_s: float = 60.0
    slots: list[Slot] = field(default_factory=list)
    stopping: threading.Event = field(default_factory=threading.Event)
    lock: threading.Lock = field(default_factory=threading.Lock)  # no restart during stop()
    restarts: int = 0

    def start(self) -> None:
        self.slots = [Slot(start_worker(), time.monotonic()) for _ in range(self.n)]
        threading.Thread(target=self._watch, name="worker-supervisor", daemon=True).start()

    @property
    def procs(self) -> list[subprocess.Popen]:
        return [slot.proc for slot in self.slots]

    def check(self, now: float) -> None:
        for i, slot in enumerate(self.slots):
            code = slot.proc.poll()  # also reaps: no zombie stays behind
            if code is None or self.stopping.is_set():
                continue
            if slot.restart_at is None:
                if now - slot.started >= self.stable_s:
                    slot.backoff = 1.0
                slot.restart_at = now + slot.backoff
                log.warning(
                    "worker %d (pid %d) exited with code %s; restarting in %.0f s",
                    i, slot.proc.pid, code, slot.backoff,
                )  # fmt: skip
            elif now >= slot.restart_at:
                proc = start_worker()
                log.warning("worker %d restarted as pid %d", i, proc.pid)
                self.slots[i] = Slot(proc, now, min(slot.backoff * 2, self.max_backoff))
                self.restarts += 1

    def _watch(self) -> None:
        while not self.stopping.wait(self.poll_s):
            with self.lock:
                self.check(time.monotonic())

    def stop(self, timeout: float = 20.0) -> None:
        with self.lock:
            self.stopping.set()
        stop_workers(self.procs, timeout)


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
    logging.basicConfig(level=logging.INFO, format="%(levelname)s:     %(name)s: %(message)s")
    supervisor = Supervisor(args.workers)
    supervisor.start()
    print(
        f"Constraint Lab: http://{settings.host}:{settings.port}/  "
        f"(data dir {settings.data_dir.resolve()}, {args.workers} worker(s))",
        flush=True,
    )
    try:
        uvicorn.run(create_app(settings), host=settings.host, port=settings.port, log_level="info")
    finally:
        supervisor.stop()
    return 0
