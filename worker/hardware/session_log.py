"""Read a session's LCM EventLog back with the generated Drake types, and check it.

Decoding checks the fingerprints (lcm-gen's decode refuses a message whose 8-byte hash is not
the type's), so a log that decodes is Drake's protocol. `check` measures what the issue asks of
a session: both arms' channels present, commands at the configured rate, utime strictly
increasing, no command inside the start guard, every step within the velocity limits.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import lcm
import numpy as np

from worker.hardware import protocol as proto
from worker.hardware.lcmtypes.drake import (
    lcmt_iiwa_command,
    lcmt_iiwa_status,
    lcmt_iiwa_status_telemetry,
    lcmt_schunk_wsg_command,
    lcmt_schunk_wsg_status,
)


@dataclass
class Stream:
    """One channel: log timestamps (host us, when the bus heard it) and decoded messages."""

    t_log: list[int] = field(default_factory=list)
    messages: list = field(default_factory=list)

    @property
    def utime(self) -> np.ndarray:
        attr = "host_utime" if self.messages and hasattr(self.messages[0], "host_utime") else None
        return np.asarray([getattr(m, attr or "utime") for m in self.messages], dtype=np.int64)


@dataclass
class SessionLog:
    path: Path
    streams: dict[str, Stream]
    other: dict[str, int]  # channels outside the Drake protocol (e.g. the fake's fault control)

    def stream(self, channel: str) -> Stream:
        return self.streams.get(channel, Stream())


def _types(suffixes: tuple[str, str]) -> dict[str, type]:
    out: dict[str, type] = {}
    for ch in proto.channels(suffixes):
        out[ch.iiwa_command] = lcmt_iiwa_command
        out[ch.iiwa_status] = lcmt_iiwa_status
        out[ch.iiwa_telemetry] = lcmt_iiwa_status_telemetry
        out[ch.wsg_command] = lcmt_schunk_wsg_command
        out[ch.wsg_status] = lcmt_schunk_wsg_status
    return out


def read(path: Path | str, suffixes: tuple[str, str] = proto.SUFFIXES) -> SessionLog:
    types = _types(suffixes)
    streams: dict[str, Stream] = {}
    other: dict[str, int] = {}
    for event in lcm.EventLog(str(path), "r"):
        t = types.get(event.channel)
        if t is None:
            other[event.channel] = other.get(event.channel, 0) + 1
            continue
        s = streams.setdefault(event.channel, Stream())
        s.t_log.append(event.timestamp)
        s.messages.append(t.decode(event.data))
    return SessionLog(Path(path), streams, other)


def commanded_joints(log: SessionLog, suffix: str) -> tuple[np.ndarray, np.ndarray]:
    """(utime (N,), q (N, 7)) of one arm's commands in wire order."""
    s = log.stream(proto.Channels(suffix).iiwa_command)
    q = np.asarray([m.joint_position for m in s.messages], dtype=float).reshape(-1, 7)
    return s.utime, q


def paired_commands(
    log: SessionLog, suffixes: tuple[str, str] = proto.SUFFIXES
) -> tuple[np.ndarray, np.ndarray]:
    """(utime (N,), q14 (N, 14)) for the cycles that commanded both arms (one shared utime)."""
    (ul, ql), (ur, qr) = (commanded_joints(log, s) for s in suffixes)
    common, il, ir = np.intersect1d(ul, ur, return_indices=True)
    return common, np.concatenate([ql[il], qr[ir]], axis=1)


def check(
    log: SessionLog,
    suffixes: tuple[str, str] = proto.SUFFIXES,
    dt: float = proto.IIWA_PERIOD,
    guard: float = proto.START_GUARD,
) -> dict:
    """Figures of one session per arm; `ok` is True when every requirement holds."""
    report: dict = {"arms": {}, "missing": []}
    for ch in proto.channels(suffixes):
        names = (ch.iiwa_command, ch.iiwa_status, ch.wsg_command, ch.wsg_status)
        report["missing"] += [n for n in names if not log.stream(n).messages]
    ok = not report["missing"]
    for ch in proto.channels(suffixes):
        cmd, status = log.stream(ch.iiwa_command), log.stream(ch.iiwa_status)
        if not cmd.messages or not status.messages:
            continue
        t = np.asarray(cmd.t_log, dtype=float) * 1e-6
        intervals = np.diff(t)
        utime, q = commanded_joints(log, ch.suffix)
        steps = np.abs(np.diff(q, axis=0)) / (proto.V_MAX * dt)
        guard_margin = (cmd.t_log[0] - status.t_log[0]) * 1e-6 - guard
        arm = {
            "commands": len(cmd.messages),
            "rate_hz": (len(t) - 1) / (t[-1] - t[0]) if len(t) > 1 else float("nan"),
            "median_interval_ms": float(np.median(intervals) * 1e3) if len(t) > 1 else None,
            "p99_interval_ms": float(np.percentile(intervals, 99) * 1e3) if len(t) > 1 else None,
            "utime_increasing": bool(np.all(np.diff(utime) > 0)),
            "utime_never_invalid": bool(np.all(utime != proto.NO_TIME)),
            "guard_margin_s": guard_margin,
            "max_step_ratio": float(steps.max()) if len(steps) else 0.0,
            "in_limits": bool(np.all(np.abs(q) <= proto.Q_DRIVER_MAX + 1e-12)),
        }
        arm["ok"] = (
            arm["utime_increasing"]
            and arm["utime_never_invalid"]
            and guard_margin >= 0.0
            and arm["max_step_ratio"] <= 1.0 + 1e-9
            and arm["in_limits"]
        )
        ok = ok and arm["ok"]
        report["arms"][ch.suffix] = arm
    report["ok"] = ok and len(report["arms"]) == 2
    return report


@dataclass
class StatusGrid:
    """A regular grid of the log's clock (host us) over the span where both arms reported valid
    status, and each arm's valid statuses (log times, messages) to sample on it."""

    utime: np.ndarray  # (T,) host us
    arms: list[tuple[np.ndarray, list]]  # per arm: (t_log (N,), valid lcmt_iiwa_status (N))

    @property
    def t(self) -> np.ndarray:
        """Grid times in s from the grid's start (the replay's clock)."""
        return (self.utime - self.utime[0]) * 1e-6

    def newest(self, t: np.ndarray, values: np.ndarray) -> np.ndarray:
        """The newest of `values` (one per time in `t`) at or before each grid time."""
        idx = np.searchsorted(t, self.utime, side="right") - 1
        return values[np.clip(idx, 0, len(t) - 1)]


def status_grid(
    log: SessionLog,
    suffixes: tuple[str, str] = proto.SUFFIXES,
    hz: float = 50.0,
    window_utime: tuple[int, int] | None = None,
) -> StatusGrid:
    """The `hz` grid over both arms' valid statuses; `window_utime` keeps only that part of the
    log (an episode's or a trial's)."""
    arms = []
    for ch in proto.channels(suffixes):
        s = log.stream(ch.iiwa_status)
        valid = [i for i, m in enumerate(s.messages) if m.utime != proto.NO_TIME]
        if not valid:
            raise ValueError(f"{ch.iiwa_status}: no valid status in {log.path}")
        t = np.asarray([s.t_log[i] for i in valid], dtype=np.int64)
        arms.append((t, [s.messages[i] for i in valid]))
    t0 = max(t[0] for t, _ in arms)
    t1 = min(t[-1] for t, _ in arms)
    if window_utime is not None:
        t0, t1 = max(t0, int(window_utime[0])), min(t1, int(window_utime[1]))
    if t1 < t0:
        raise ValueError(f"{log.path}: the arms' valid statuses do not overlap that window")
    return StatusGrid(t0 + np.arange(0, t1 - t0 + 1, 1e6 / hz).astype(np.int64), arms)


def separations_mm(log: SessionLog, grid: StatusGrid, suffixes: tuple[str, str]) -> np.ndarray:
    """(T, 2) each gripper's newest measured finger separation on the grid (0 without status)."""
    sep = np.zeros((len(grid.utime), 2))
    for a, ch in enumerate(proto.channels(suffixes)):
        s = log.stream(ch.wsg_status)
        if s.messages:
            mm = np.asarray([m.actual_position_mm for m in s.messages], dtype=float)
            sep[:, a] = grid.newest(np.asarray(s.t_log, dtype=np.int64), mm)
    return sep


def measured_trajectory(
    log: SessionLog,
    suffixes: tuple[str, str] = proto.SUFFIXES,
    hz: float = 50.0,
    window_utime: tuple[int, int] | None = None,
) -> dict[str, np.ndarray]:
    """What the arms did, for the viewer, on `status_grid`: the newest measured joints of each
    arm ("joints" (T, 14)), each gripper's measured finger separation ("separation_mm" (T, 2))
    and the grid times in s from its start ("t" (T,))."""
    grid = status_grid(log, suffixes, hz, window_utime)
    joints = np.concatenate(
        [grid.newest(t, np.asarray([m.joint_position_measured for m in msgs], dtype=float))
         for t, msgs in grid.arms], axis=1,
    )  # fmt: skip
    return {"t": grid.t, "joints": joints, "separation_mm": separations_mm(log, grid, suffixes)}
