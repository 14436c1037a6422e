"""A hardware session's time series for the replay page's plots, decoded from its LCM log.

What a researcher at the real cell asks of a session, on the replay's own clock (seconds from
where both arms first reported valid status, the grid `session_log.status_grid` samples):
- the measured joints of each arm;
- tracking: how far each arm's measured joints lag what the driver was commanded
  (max over joints of |q_commanded - q_measured|, from the status itself);
- the joint torques: measured (norm per arm) and the external torque as a share of the
  driver's stop threshold (`protocol.EXT_TORQUE_LIMIT`: kuka_driver stops the arm at 1);
- each gripper's measured finger separation;
- the status age: the longest time each arm went without a new valid status within each grid
  interval (what the watchdog measures), beside the session's watchdog window, so a near
  e-stop is visible.

The grid is coarser for long sessions (at most `MAX_SAMPLES` samples) so the page stays light;
the time base is the same, so the replay's cursor lands where it should.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from control.job_kinds import hardware_log_name, hardware_series_name
from worker.data.artifacts import write_atomic
from worker.hardware import protocol as proto
from worker.hardware import session_log

SERIES_HZ = 50.0  # the replay's grid
MAX_SAMPLES = 6000


def series_hz(log: session_log.SessionLog, suffixes: tuple[str, str]) -> float:
    """SERIES_HZ, or less so the session's span fits MAX_SAMPLES samples."""
    spans = [
        (s.t_log[-1] - s.t_log[0]) * 1e-6
        for ch in proto.channels(suffixes)
        if len((s := log.stream(ch.iiwa_status)).t_log) > 1
    ]
    span = max(spans, default=0.0)
    return min(SERIES_HZ, MAX_SAMPLES / span) if span > 0 else SERIES_HZ


def peak_status_age_ms(t_status: np.ndarray, grid_utime: np.ndarray) -> np.ndarray:
    """(T,) ms: the longest time without a new status (the watchdog's measure) within each grid
    interval (grid[k-1], grid[k]], the first interval one grid step long. Within an interval the
    age peaks just before a status arrives (the gap it ends) or at the interval's end."""
    step = grid_utime[1] - grid_utime[0] if len(grid_utime) > 1 else 0
    newest = np.searchsorted(t_status, grid_utime, side="right") - 1
    out = np.where(newest >= 0, grid_utime - t_status[np.clip(newest, 0, None)], 0) * 1e-3
    ends = t_status[1:]
    k = np.searchsorted(grid_utime, ends, side="left")  # the interval each gap ends in
    keep = (k < len(grid_utime)) & (ends > grid_utime[0] - step)
    np.maximum.at(out, k[keep], np.diff(t_status)[keep] * 1e-3)
    return out


def session_series(
    log: session_log.SessionLog,
    suffixes: tuple[str, str] = proto.SUFFIXES,
    hz: float | None = None,
) -> dict:
    """The plots' series (JSON-ready lists): t (T,), joints (T, 14), tracking_deg (T, 2),
    torque_nm (T, 2), ext_torque_share (T, 2), separation_mm (T, 2), status_age_ms (T, 2)."""
    grid = session_log.status_grid(log, suffixes, hz or series_hz(log, suffixes))
    cols: dict[str, list[np.ndarray]] = {k: [] for k in ("joints", "track", "tau", "ext", "age")}
    for t, msgs in grid.arms:
        q = np.asarray([m.joint_position_measured for m in msgs], dtype=float)
        q_cmd = np.asarray([m.joint_position_commanded for m in msgs], dtype=float)
        tau = np.asarray([m.joint_torque_measured for m in msgs], dtype=float)
        ext = np.asarray([m.joint_torque_external for m in msgs], dtype=float)
        cols["joints"].append(grid.newest(t, q))
        cols["track"].append(grid.newest(t, np.degrees(np.abs(q_cmd - q).max(axis=1))))
        cols["tau"].append(grid.newest(t, np.linalg.norm(tau, axis=1)))
        cols["ext"].append(grid.newest(t, (np.abs(ext) / proto.EXT_TORQUE_LIMIT).max(axis=1)))
        cols["age"].append(peak_status_age_ms(t, grid.utime))

    def pair(key: str, digits: int) -> list:
        return np.stack(cols[key], axis=1).round(digits).tolist()

    return {
        "t": grid.t.round(4).tolist(),
        "joints": np.concatenate(cols["joints"], axis=1).round(5).tolist(),
        "tracking_deg": pair("track", 4),
        "torque_nm": pair("tau", 3),
        "ext_torque_share": pair("ext", 4),
        "separation_mm": session_log.separations_mm(log, grid, suffixes).round(3).tolist(),
        "status_age_ms": pair("age", 3),
    }


def write_session_series(
    log_path: Path, out_path: Path, suffixes: tuple[str, str], status_timeout_ms: float
) -> dict:
    """Decode the log at `log_path`, write its series to `out_path` (atomically) with the
    session's watchdog window; returns what was written."""
    series = session_series(session_log.read(log_path, suffixes), suffixes)
    series["status_timeout_ms"] = float(status_timeout_ms)
    write_atomic(out_path, json.dumps(series, separators=(",", ":")).encode())
    return series


def write_series(
    data_dir: Path, job_id: int, suffixes: tuple[str, str], status_timeout_ms: float
) -> str:
    """Write session `job_id`'s series next to its log; what its result records: the series'
    path, or why there is none (no valid status from one of the arms)."""
    rel = hardware_series_name(job_id)
    try:
        write_session_series(data_dir / hardware_log_name(job_id), data_dir / rel, suffixes,
                             status_timeout_ms)  # fmt: skip
    except Exception as err:  # noqa: BLE001 - a plot artifact never fails the session it plots
        # typically a log without both arms' valid status, or one cut short
        return f"no series: {err}"
    return rel
