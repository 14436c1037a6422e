"""Dataset statistics, including the study's Table I: how far the grippers' relative pose moves
from its lock-time value during transport.

For each lock interval (transport) of an episode, the reference is X_LR at the first
policy-rate sample of the interval; every sample in the interval contributes the position
error |p_LR - p_LR,ref| (cm) and the SO(3) geodesic angle of R_LR,ref^T R_LR (deg). `commanded`
uses the recorded joint commands (the actions, what a policy learns from); `measured` the
simulated joint angles (adds tracking error).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from control.vocab import ACTIONS, OBS_JOINTS, TELEOP_LOCK
from worker.robot.geometry import pose_error
from worker.robot.kinematics import X_LR_batch


def transport_mask(lock: np.ndarray) -> list[tuple[int, int]]:
    """Runs of True in a (T,) bool array as [start, stop) sample ranges."""
    lock = np.asarray(lock, dtype=bool)
    edges = np.flatnonzero(np.diff(np.concatenate([[0], lock.astype(np.int8), [0]])))
    return [(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2], strict=True)]


def action_lock(lock: np.ndarray) -> np.ndarray:
    """Action k is the command in force at t_{k+1}: it belongs to transport when the tick at
    t_{k+1} is locked, so the policy-rate lock flags shift by one for actions."""
    lock = np.asarray(lock, dtype=bool)
    return np.append(lock[1:], False)


def transport_errors(q14: np.ndarray, lock: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-sample (pos m, rot rad) errors of X_LR against its value at each interval's start,
    for samples inside lock intervals. q14: (T, 14); lock: (T,) bool."""
    pos, rot = [], []
    for a, b in transport_mask(lock):
        X = X_LR_batch(np.asarray(q14[a:b], dtype=float))
        p, r = pose_error(np.broadcast_to(X[0], X.shape), X)
        pos.append(p)
        rot.append(r)
    if not pos:
        return np.zeros(0), np.zeros(0)
    return np.concatenate(pos), np.concatenate(rot)


def episode_transport_error(data: dict[str, np.ndarray]) -> dict[str, dict[str, float] | None]:
    """Mean/max transport errors of one episode (cm, deg), commanded and measured."""
    lock = np.asarray(data[TELEOP_LOCK], dtype=bool)
    out: dict[str, dict[str, float] | None] = {}
    for name, key in (("commanded", ACTIONS), ("measured", OBS_JOINTS)):
        mask = action_lock(lock) if key == ACTIONS else lock
        pos, rot = transport_errors(np.asarray(data[key])[:, :14], mask)
        out[name] = (
            None
            if pos.size == 0
            else {
                "pos_cm_mean": float(pos.mean() * 100),
                "pos_cm_max": float(pos.max() * 100),
                "rot_deg_mean": float(np.degrees(rot.mean())),
                "rot_deg_max": float(np.degrees(rot.max())),
                "n": int(pos.size),
            }
        )
    return out


def episode_summary(data: dict[str, np.ndarray], attrs: dict[str, Any], hz: float) -> dict:
    """What the dataset page plots: joints, and the X_LR error over time, commanded and
    measured. The pose lock keeps the commanded error exact, so only the measured one (the same
    per-sample errors as Table I's measured column) shows the tracking error during transport;
    samples outside a transport are 0."""
    q = np.asarray(data[ACTIONS])[:, :14]
    T = len(q)
    lock = np.asarray(data[TELEOP_LOCK], dtype=bool)
    series: dict[str, list[float]] = {}
    for prefix, key, mask in (
        ("", ACTIONS, action_lock(lock)),
        ("measured_", OBS_JOINTS, lock),
    ):
        pos, rot = np.zeros(T), np.zeros(T)
        # transport_errors yields the locked samples in time order, so they scatter back by mask.
        pos[mask], rot[mask] = transport_errors(np.asarray(data[key])[:, :14], mask)
        series[f"{prefix}pos_err_cm"] = (pos * 100).round(6).tolist()
        series[f"{prefix}rot_err_deg"] = np.degrees(rot).round(6).tolist()
    from worker.analysis.trajectory import episode_curvature

    K = np.asarray(episode_curvature(q, lock)["K"])
    return {
        "t": (np.arange(T) / hz).round(4).tolist(),
        "K": [float(f"{k:.5g}") for k in K],
        OBS_JOINTS: np.asarray(data[OBS_JOINTS]).round(5).tolist(),
        **series,
        "lock_intervals": attrs.get("lock_intervals", []),
        "outcome": (attrs.get("outcome") or {}).get("outcome"),
    }
