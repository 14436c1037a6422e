"""Dataset statistics, including the study's Table I: how far the grippers' relative pose moves
from its lock-time value during transport.

For each lock interval (transport) of an episode, the reference is X_LR at the first
policy-rate sample of the interval; every sample in the interval contributes the position
error |p_LR - p_LR,ref| (cm) and the SO(3) geodesic angle of R_LR,ref^T R_LR (deg). `commanded`
uses the recorded joint commands (the actions, what a policy learns from); `measured` the
simulated joint angles (adds tracking error).
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np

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
    lock = np.asarray(data["teleop_lock"], dtype=bool)
    out: dict[str, dict[str, float] | None] = {}
    for name, key in (("commanded", "actions"), ("measured", "joints")):
        mask = action_lock(lock) if key == "actions" else lock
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


def dataset_stats(
    lengths: Sequence[int],
    outcomes: Iterable[str | None],
    per_episode_errors: Sequence[dict[str, Any]],
    policy_hz: float = 10.0,
) -> dict[str, Any]:
    """Aggregate stats stored on the Dataset row (JSON). Errors are means over episodes of each
    episode's mean transport error (the study's Table I convention)."""
    lengths = np.asarray(lengths, dtype=float)
    stats: dict[str, Any] = {
        "episodes": int(lengths.size),
        "outcomes": dict(Counter(o for o in outcomes if o)),
        "length_mean": float(lengths.mean()) if lengths.size else None,
        "length_std": float(lengths.std()) if lengths.size else None,
        "duration_s_mean": float(lengths.mean() / policy_hz) if lengths.size else None,
    }
    for source in ("commanded", "measured"):
        rows = [e[source] for e in per_episode_errors if e.get(source)]
        prefix = "transport" if source == "commanded" else "measured_transport"
        for key, name in (("pos_cm_mean", "pos_err_cm"), ("rot_deg_mean", "rot_err_deg")):
            vals = np.array([r[key] for r in rows])
            stats[f"{prefix}_{name}_mean"] = float(vals.mean()) if vals.size else None
            stats[f"{prefix}_{name}_std"] = float(vals.std()) if vals.size else None
    return stats


def episode_summary(data: dict[str, np.ndarray], attrs: dict[str, Any], hz: float) -> dict:
    """What the dataset page plots: joints and the commanded X_LR error over time."""
    q = np.asarray(data["actions"])[:, :14]
    T = len(q)
    pos = np.zeros(T)
    rot = np.zeros(T)
    lock = np.asarray(data["teleop_lock"], dtype=bool)
    for a, b in transport_mask(action_lock(lock)):
        X = X_LR_batch(q[a:b])
        p, r = pose_error(np.broadcast_to(X[0], X.shape), X)
        pos[a:b], rot[a:b] = p * 100, np.degrees(r)
    from worker.cli_analysis import episode_curvature

    K = np.asarray(episode_curvature(q, lock)["K"])
    return {
        "t": (np.arange(T) / hz).round(4).tolist(),
        "K": [float(f"{k:.5g}") for k in K],
        "joints": np.asarray(data["joints"]).round(5).tolist(),
        "pos_err_cm": pos.round(6).tolist(),
        "rot_err_deg": rot.round(6).tolist(),
        "lock_intervals": attrs.get("lock_intervals", []),
        "outcome": (attrs.get("outcome") or {}).get("outcome"),
    }
