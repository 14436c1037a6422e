"""One LCM connection, the one thread that handles it, and the session's EventLog.

Every message the bus hears (statuses from the drivers and, through LCM's loopback, our own
commands) goes into the log, as `lcm-logger` would record it, so a session's log holds the
whole conversation. `memq://` is one instance's loopback: in-process tests share one `Bus`
between the simulated driver and the robot; separate processes use `udpm://`.

Periodic work (`every`) runs on the same thread, after every message already waiting has been
handled: a check of "no status for 50 ms" then never blames the driver for a stall of this
process (a long call holding the GIL), because the statuses that queued up in the socket
meanwhile are read first; only a driver that really went quiet leaves nothing to read.
"""

from __future__ import annotations

import select
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import lcm

from worker.hardware.protocol import now_utime
from worker.hardware.realtime import make_realtime

Handler = Callable[[bytes, float], None]  # (payload, monotonic receive time)
MAX_BEHIND = 4  # periods a timer may fall behind before it skips ahead instead of bursting


@dataclass
class Timer:
    period: float
    fn: Callable[[], None]
    next: float
    overruns: int = 0
    active: bool = True


class Bus:
    def __init__(
        self,
        url: str = "",
        log_path: Path | str | None = None,
        on_error: Callable[[BaseException], None] | None = None,
        realtime_priority: int | None = None,
    ) -> None:
        self.url = url
        self.realtime_priority = realtime_priority
        self._lc = lcm.LCM(url)
        self._handlers: dict[str, list[Handler]] = {}
        self._timers: tuple[Timer, ...] = ()
        self._publish_lock = threading.Lock()
        self._on_error: list[Callable[[BaseException], None]] = [on_error] if on_error else []
        self.log_path = Path(log_path) if log_path is not None else None
        self._log = None
        if self.log_path is not None:
            self.log_path.parent.mkdir(parents=True, exist_ok=True)
            self._log = lcm.EventLog(str(self.log_path), "w", overwrite=True)
        self._sub = self._lc.subscribe(".*", self._dispatch)
        self._running = False
        self._thread: threading.Thread | None = None
        self.received = 0

    def subscribe(self, channel: str, handler: Handler) -> None:
        self._handlers.setdefault(channel, []).append(handler)

    def add_error_handler(self, handler: Callable[[BaseException], None]) -> None:
        self._on_error.append(handler)

    def every(self, period: float, fn: Callable[[], None]) -> Timer:
        """Run `fn` every `period` s on the bus thread (absolute schedule); `cancel` stops it."""
        timer = Timer(period, fn, time.monotonic() + period)
        self._timers = (*self._timers, timer)
        return timer

    def cancel(self, timer: Timer) -> None:
        timer.active = False
        self._timers = tuple(t for t in self._timers if t is not timer)

    def publish(self, channel: str, data: bytes) -> None:
        with self._publish_lock:
            self._lc.publish(channel, data)

    def _dispatch(self, channel: str, data: bytes) -> None:
        t = time.monotonic()
        self.received += 1
        if self._log is not None:
            self._log.write_event(now_utime(), channel, data)
        for handler in self._handlers.get(channel, ()):
            try:
                handler(data, t)
            except Exception as err:  # a bad message must reach the owner, not kill the bus
                self._error(err)

    def _error(self, err: BaseException) -> None:
        for on_error in self._on_error:
            on_error(err)

    def start(self) -> Bus:
        if self._thread is None:
            self._running = True
            self._thread = threading.Thread(target=self._run, name="lcm-bus", daemon=True)
            self._thread.start()
        return self

    def _readable(self, fd: int, timeout: float) -> bool:
        return bool(select.select([fd], [], [], max(0.0, timeout))[0])

    def drain(self) -> None:
        """Handle every message already waiting (on the bus thread only: timers may call it)."""
        fd = self._lc.fileno()
        while self._readable(fd, 0.0):
            self._lc.handle_timeout(0)

    def _run(self) -> None:
        make_realtime(self.realtime_priority)
        fd = self._lc.fileno()
        while self._running:
            try:
                now = time.monotonic()
                due = [t for t in self._timers if t.next <= now]
                if not due:
                    wake = min((t.next for t in self._timers), default=now + 0.02)
                    if self._readable(fd, wake - now):
                        self._lc.handle_timeout(0)
                    continue
                self.drain()  # everything that queued up, first
                for timer in due:
                    self._fire(timer, now)
            except Exception as err:
                self._error(err)

    def _fire(self, timer: Timer, now: float) -> None:
        if not timer.active:
            return
        try:
            timer.fn()
        except Exception as err:
            self._error(err)
        timer.next += timer.period
        if now - timer.next > MAX_BEHIND * timer.period:
            timer.overruns += 1
            timer.next = now + timer.period

    def close(self, linger: float = 0.05) -> None:
        """Stop after `linger` s more of handling, so the log also gets the loopback of what
        was just published."""
        if self._thread is not None and linger > 0:
            time.sleep(linger)
        self._running = False
        if self._thread is not None:
            self._thread.join(timeout=1.0)
            self._thread = None
        if self._log is not None:
            self._log.close()
            self._log = None

    def __enter__(self) -> Bus:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()
