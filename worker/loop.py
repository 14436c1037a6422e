"""The worker loop: claim a job, run it with a lease-keeping heartbeat thread, record the end.

A worker belongs to a pool (worker/runner.py): `all` kinds (a standalone worker), the
`batch` kinds or the `interactive` ones (`app serve` starts both, so a long training never
holds up a teleop session).

SIGTERM/SIGINT set a stop event: the running handler sees it at its next progress()/check()
and the job is released back to the queue (not counted as an attempt); the loop then exits.
"""

from __future__ import annotations

import logging
import os
import signal
import socket
import threading
import traceback
import uuid

from control.db import make_engine, make_session_factory
from control.queue import JobQueue, LeaseLost
from control.settings import Settings
from worker.jobs.context import JobCancelled, JobContext, JobInterrupted
from worker.runner import Pool, pool_kinds, run_job

log = logging.getLogger("worker")


def make_worker_id() -> str:
    return f"{socket.gethostname()}:{os.getpid()}:{uuid.uuid4().hex[:6]}"


class Worker:
    def __init__(
        self,
        settings: Settings,
        worker_id: str | None = None,
        parent_pid: int | None = None,
        pool: Pool = "all",
    ) -> None:
        self.settings = settings
        self.kinds = pool_kinds(pool)
        self.parent_pid = parent_pid
        self.worker_id = worker_id or make_worker_id()
        self.engine = make_engine(settings.db_url)
        self.queue = JobQueue(
            make_session_factory(self.engine), settings.lease_seconds, settings.max_attempts
        )
        self.stop_event = threading.Event()

    def install_signal_handlers(self) -> None:
        def _stop(signum: int, _frame: object) -> None:
            log.info("worker %s: signal %s, stopping", self.worker_id, signum)
            self.stop_event.set()

        signal.signal(signal.SIGTERM, _stop)
        signal.signal(signal.SIGINT, _stop)

    def parent_alive(self) -> bool:
        return self.parent_pid is None or os.getppid() == self.parent_pid

    def run_forever(self, max_jobs: int | None = None, exit_when_idle: bool = False) -> int:
        """Drain the queue until stopped; returns the number of jobs handled."""
        handled = 0
        if self.parent_pid is not None:
            threading.Thread(target=self._watch_parent, daemon=True).start()
        while not self.stop_event.is_set():
            job = self.queue.claim(self.worker_id, kinds=self.kinds)
            if job is None:
                if exit_when_idle:
                    break
                self.stop_event.wait(self.settings.worker_poll_seconds)
                continue
            self.run_one(job.id, job.kind, job.params)
            handled += 1
            if max_jobs is not None and handled >= max_jobs:
                break
        self.engine.dispose()
        return handled

    def run_one(self, job_id: int, kind: str, params: dict) -> None:
        ctx = JobContext(job_id, self.worker_id, self.queue, self.settings, self.stop_event)
        done = threading.Event()
        beat = threading.Thread(target=self._keep_lease, args=(ctx, done), daemon=True)
        beat.start()
        log.info("worker %s: running job %s (%s)", self.worker_id, job_id, kind)
        try:
            result = run_job(ctx, kind, params)
            done.set()
            beat.join()
            self.queue.succeed(job_id, self.worker_id, result)
        except JobCancelled:
            done.set()
            beat.join()
            self.queue.mark_cancelled(job_id, self.worker_id)
        except JobInterrupted:
            done.set()
            beat.join()
            self.queue.release(job_id, self.worker_id)
        except LeaseLost:
            done.set()
            beat.join()
            log.warning("worker %s: lost the lease of job %s", self.worker_id, job_id)
        except Exception:  # noqa: BLE001 - any handler error fails the job with its traceback
            done.set()
            beat.join()
            try:
                self.queue.fail(job_id, self.worker_id, traceback.format_exc())
            except LeaseLost:
                log.warning("worker %s: lost job %s while failing it", self.worker_id, job_id)

    def _watch_parent(self) -> None:
        """Orphaned (the app that started us died): stop like on SIGTERM."""
        while not self.stop_event.wait(1.0):
            if not self.parent_alive():
                log.warning(
                    "worker %s: parent %s is gone, stopping", self.worker_id, self.parent_pid
                )
                self.stop_event.set()

    def _keep_lease(self, ctx: JobContext, done: threading.Event) -> None:
        """Heartbeat every lease/3 s so a handler that is busy between progress() calls keeps
        its job; notice cancellation even when the handler never reports."""
        interval = self.settings.lease_seconds / 3
        while not done.wait(interval):
            try:
                ctx.beat()
            except LeaseLost:
                return
            except Exception:  # noqa: BLE001 - a DB hiccup must not kill the heartbeat thread
                log.exception("heartbeat failed for job %s", ctx.job_id)
