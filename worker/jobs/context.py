"""What a job handler sees: progress reporting, cancellation, storage, the DB."""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

from sqlalchemy.orm import Session, sessionmaker

from control.queue import JobQueue, LeaseLost
from control.settings import Settings


class JobCancelled(Exception):
    """Raised inside a handler when the user cancelled its job."""


class JobInterrupted(Exception):
    """Raised inside a handler when the worker is shutting down: the job is released."""


@dataclass
class JobContext:
    """Handed to every job handler. `progress()` is cheap to call often: it writes to the DB at
    most every `min_interval` seconds (the lease is also kept alive by a background thread)."""

    job_id: int
    worker_id: str
    queue: JobQueue
    settings: Settings
    stop_event: threading.Event
    min_interval: float = 0.2
    cancelled: threading.Event = field(default_factory=threading.Event)
    _last_write: float = 0.0
    _fraction: float = 0.0
    _message: str = ""
    _live: dict | None = None

    @property
    def data_dir(self) -> Path:
        return self.settings.data_dir

    @property
    def sessions(self) -> sessionmaker[Session]:
        return self.queue.sessions

    def check(self) -> None:
        """Raise if the job should stop (cancelled by the user or worker shutting down)."""
        if self.cancelled.is_set():
            raise JobCancelled(f"job {self.job_id} cancelled")
        if self.stop_event.is_set():
            raise JobInterrupted(f"worker {self.worker_id} shutting down")

    def progress(self, fraction: float, message: str = "", force: bool = False) -> None:
        """Report progress in [0, 1] with a short message; raises JobCancelled/Interrupted."""
        self._fraction, self._message = fraction, message
        now = time.monotonic()
        if force or now - self._last_write >= self.min_interval or fraction >= 1.0:
            self._last_write = now
            self.beat()
        self.check()

    def set_live(self, live: dict) -> None:
        """What a running job shows (a session's URL, say): written with the next beat."""
        self._live = dict(live)

    def beat(self) -> None:
        """Write progress and extend the lease; record a cancel request."""
        try:
            reply = self.queue.heartbeat(
                self.job_id, self.worker_id, self._fraction, self._message, self._live
            )
        except LeaseLost:
            # Another worker took over after our lease expired: stop doing duplicate work.
            self.stop_event.set()
            raise
        if reply.cancel_requested:
            self.cancelled.set()
