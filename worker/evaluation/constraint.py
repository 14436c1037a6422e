"""Constraint error of predicted action chunks (docs/specs/scene.md, "Constraint error").

For a prediction made while both grippers hold the box, the reference is X_LR (pose of the
right tool frame G_r in the left one G_l) at the most recent observation's *measured* joints.
Each predicted knot point's joints (the 14 arm entries of an action row; never the
interpolated physics-rate commands) give X_LR_k by analytic FK, compared with the reference:

    position error    e_p = |p_LR_k - p_LR_ref|      (metres here; reported in cm)
    orientation error e_R = angle(R_LR_ref^T R_LR_k)  (SO(3) geodesic, rad; reported in deg)

Aggregated histograms take their range from the data (`data_edges`: 0 to a round number just
above the 99.5 % quantile, 50 bins, the rest counted as overflow), so sub-millimetre errors are
resolved and a few outliers do not squeeze the bulk into one bar; `histogram` on the fixed
edges below stays available for bin-by-bin comparisons.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from worker.robot.geometry import pose_error
from worker.robot.kinematics import X_LR, X_LR_batch

# Fixed histogram edges (cm, deg): 100 bins each, values past the last edge are counted apart.
POS_EDGES_CM = np.linspace(0.0, 10.0, 101)
ROT_EDGES_DEG = np.linspace(0.0, 20.0, 101)
QUANTILES = (0.05, 0.25, 0.5, 0.75, 0.95)
DATA_BINS = 50
DATA_QUANTILE = 0.995  # the range covers this share of the values; the rest is overflow


def knot_errors(q_ref14: np.ndarray, q_pred: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(position m (K,), orientation rad (K,)) of FK(q_pred (K, 14))'s X_LR against X_LR(q_ref).

    Computed in float64 whatever the prediction's dtype (policies emit float32).
    """
    q_ref14 = np.asarray(q_ref14, dtype=np.float64)
    q_pred = np.asarray(q_pred, dtype=np.float64)
    if q_pred.ndim != 2 or q_pred.shape[1] < 14:
        raise ValueError(f"q_pred must be (K, >=14), got {q_pred.shape}")
    X_ref = X_LR(q_ref14)
    X_k = X_LR_batch(q_pred[:, :14])
    e_pos, e_rot = pose_error(X_ref, X_k)
    return np.asarray(e_pos, dtype=np.float64), np.asarray(e_rot, dtype=np.float64)


def chunk_errors_cm_deg(q_ref14: np.ndarray, chunk: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """`knot_errors` of an action chunk (H, 16) in the reported units (cm, deg)."""
    e_pos, e_rot = knot_errors(q_ref14, np.asarray(chunk)[:, :14])
    return 100.0 * e_pos, np.degrees(e_rot)


@dataclass(frozen=True)
class HoldRule:
    """When a prediction counts as "made while both grippers hold the box".

    Decided at the prediction's most recent observation from two things the simulator
    reports there: (1) contact: both fingers of each gripper touch the box (the outcome
    monitor's definition of a hold), and (2) command: both gripper commands in force are at
    least `min_grip` (closing/closed, not releasing: a gripper being opened on the shelf
    still touches the box for a moment). With `require_lift`, the box centre must also be
    `lift_height` above its resting height (transport only, not the grasp on the table).
    """

    min_grip: float = 0.5
    require_lift: bool = False
    lift_height: float = 0.01

    def both_hold(self, holds: np.ndarray, grip_cmd: np.ndarray, box_z: float) -> bool:
        from worker.sim import layout

        ok = bool(np.all(holds)) and bool(np.all(np.asarray(grip_cmd) >= self.min_grip))
        if self.require_lift:
            ok = ok and box_z > layout.BOX_HALF_Z + self.lift_height
        return ok


def _f(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def error_stats(values: np.ndarray | Sequence[float]) -> dict:
    """n, mean, std (ddof 0), quantiles (5/25/50/75/95 %), min, max; None entries when empty."""
    v = np.asarray(values, dtype=np.float64).ravel()
    v = v[np.isfinite(v)]
    keys = ("mean", "std", "min", "max") + tuple(f"q{round(100 * q):02d}" for q in QUANTILES)
    if v.size == 0:
        return {"n": 0, **{k: None for k in keys}}
    qs = np.quantile(v, QUANTILES)
    out = {"n": int(v.size), "mean": _f(v.mean()), "std": _f(v.std()), "min": _f(v.min()),
           "max": _f(v.max())}  # fmt: skip
    out.update({f"q{round(100 * q):02d}": _f(x) for q, x in zip(QUANTILES, qs, strict=True)})
    return out


def histogram(values: np.ndarray | Sequence[float], edges: np.ndarray) -> dict:
    """Counts on fixed `edges` (last bin closed), plus the count beyond the last edge."""
    v = np.asarray(values, dtype=np.float64).ravel()
    v = v[np.isfinite(v)]
    counts, _ = np.histogram(v[v <= edges[-1]], bins=edges)
    return {
        "edges": [float(e) for e in edges],
        "counts": [int(c) for c in counts],
        "overflow": int(np.count_nonzero(v > edges[-1])),
    }


def nice_ceil(x: float) -> float:
    """The smallest of 1, 2, 2.5, 5 x 10^k that is >= x (x > 0)."""
    k = math.floor(math.log10(x))
    for m in (1.0, 2.0, 2.5, 5.0, 10.0):
        if m * 10.0**k >= x * (1 - 1e-12):
            return m * 10.0**k
    return 10.0 ** (k + 1)


def data_edges(values: np.ndarray | Sequence[float], n_bins: int = DATA_BINS) -> np.ndarray:
    """Edges 0 .. a round number just above the `DATA_QUANTILE` quantile of the finite values
    (errors are >= 0); 0 .. 1 for no values, 0 .. 1e-6 when every value is 0."""
    v = np.asarray(values, dtype=np.float64).ravel()
    v = v[np.isfinite(v)]
    if v.size == 0:
        return np.linspace(0.0, 1.0, n_bins + 1)
    top = float(np.quantile(v, DATA_QUANTILE))
    top = top if top > 0 else float(v.max())
    return np.linspace(0.0, nice_ceil(top) if top > 0 else 1e-6, n_bins + 1)


def error_summary(pos_cm: np.ndarray, rot_deg: np.ndarray) -> dict:
    """Stats and data-range histograms of pooled knot errors (cm, deg)."""
    return {
        "position_cm": error_stats(pos_cm),
        "orientation_deg": error_stats(rot_deg),
        "histogram_position_cm": histogram(pos_cm, data_edges(pos_cm)),
        "histogram_orientation_deg": histogram(rot_deg, data_edges(rot_deg)),
    }
