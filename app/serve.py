"""`python -m app serve`: migrate the DB, start worker process(es), serve the app.

This is what `make run` calls: the whole system on one machine with embedded defaults. The
workers are supervised: one that dies (killed, crashed) is restarted with backoff and logged,
and its job's lease expires and the new worker takes the job up again.

Two pools: `--workers N` batch workers (training, generation, evaluation, ...) and
`--session-slots K` workers that claim only the interactive kinds (teleop, replay, the cell;
`interactive` in control/job_kinds.py), so a long batch job never holds up a session and K
sessions run side by side. With K = 0 the N workers claim every kind, as before.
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


def start_worker(pool: str = "all") -> subprocess.Popen:
    """A worker process of `pool` (worker/runner.py) that also exits by itself if this
    process dies (--parent-pid)."""
    cmd = [sys.executable, "-m", "worker", "run", "--parent-pid", str(os.getpid())]
    return subprocess.Popen([*cmd, "--pool", pool], env=dict(os.environ))


def worker_pools(n: int, session_slots: int) -> list[str]:
    """The pool of each supervised worker: N batch and K interactive ones, or N of every kind
    when there are no session slots (nothing would run a session otherwise)."""
    if session_slots <= 0:
        return ["all"] * n
    return ["batch"] * n + ["interactive"] * session_slots


@dataclass
class Slot:
    """One supervised worker: its process, when it started, and its next restart delay."""

    proc: subprocess.Popen
    started: float
    backoff: float = 1.0
    restart_at: float | None = None
    pool: str = "all"


@dataclass
class Supervisor:
    """Keeps `n` batch workers and `session_slots` session workers alive (`worker_pools`): a
    worker that exits while serving is restarted in its pool after a delay that doubles on
    each quick death (1 s to `max_backoff`) and resets after `stable_s` of uptime, so a worker
    that crashes at start cannot spin."""

    n: int
    session_slots: int = 0
    poll_s: float = 0.5
    max_backoff: float = 30.0
    stable_s: float = 60.0
    slots: list[Slot] = field(default_factory=list)
    stopping: threading.Event = field(default_factory=threading.Event)
    lock: threading.Lock = field(default_factory=threading.Lock)  # no restart during stop()
    restarts: int = 0

    def start(self) -> None:
        now = time.monotonic()
        self.slots = [
            Slot(start_worker(pool), now, pool=pool)
            for pool in worker_pools(self.n, self.session_slots)
        ]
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
                    "worker %d (%s, pid %d) exited with code %s; restarting in %.0f s",
                    i, slot.pool, slot.proc.pid, code, slot.backoff,
                )  # fmt: skip
            elif now >= slot.restart_at:
                proc = start_worker(slot.pool)
                log.warning("worker %d (%s) restarted as pid %d", i, slot.pool, proc.pid)
                backoff = min(slot.backoff * 2, self.max_backoff)
                self.slots[i] = Slot(proc, now, backoff, pool=slot.pool)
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
    serve.add_argument("--workers", type=int, default=1, help="batch worker processes (0: none)")
    serve.add_argument(
        "--session-slots",
        type=int,
        default=2,
        help="worker processes for interactive sessions (teleop, replay, hardware); 0: the "
        "batch workers run them too",
    )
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
    slots = max(args.session_slots, 0)
    supervisor = Supervisor(args.workers, slots)
    supervisor.start()
    print(
        f"Constraint Lab: http://{settings.host}:{settings.port}/  "
        f"(data dir {settings.data_dir.resolve()}, {args.workers} worker(s), "
        f"{slots} session slot(s))",
        flush=True,
    )
    app = create_app(settings)
    app.state.session_slots = slots  # the pages say "N of K in use" for a waiting session
    try:
        uvicorn.run(app, host=settings.host, port=settings.port, log_level="info")
    finally:
        supervisor.stop()
    return 0
