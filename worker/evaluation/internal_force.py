"""The internal force the two grippers exert on the box (docs/specs/internal_force.md).

Each arm's contact wrench on the box, W_a = [f_a; tau_a] about the box centre in W
(worker/sim/contact_forces.py), splits into the part that carries the box and the part that
cancels between the grippers:

    net       f_L + f_R, tau_L + tau_R      = m (a - g) + whatever else touches the box
    internal  f_int = (f_L - f_R) / 2,  tau_int = (tau'_L - tau'_R) / 2

with tau'_a the torque of arm a about its own contact centroid c_a (the virtual-linkage
convention: each gripper's share of the load is half the net force and half the net moment
at its own grip point, so two grippers lifting equal halves of the weight exert no internal
moment although their forces have opposite moments about the centre). f_int is read along the
grip axis u (from c_L to c_R): tension T = (f_R - f_L) . u / 2 > 0 stretches the box, T < 0
squeezes it; shear is what is left of f_int across u; twist = tau_int . u, bend is the rest.
The grip squeeze inside each gripper (its two fingers pinching) cancels within f_a and is
reported apart (pad normal forces).

`ForceMeter` samples every physics step during which the two grippers alone carry the box (the
force swings within one knot period; pressing the box onto the table or the shelf is not
internal force and is left out) and reduces each knot's segment to `COLUMNS`; `force_summary`
reduces a trial's held knots, `run_force` a run's trials.

Older records: before the issue-18 commit (d4f1de5) the meter counted every step in which both
grippers touched the box, on the table and at placing too (100-280 N of pushing against a
board). Such a record's `force` has no `filter` mark and its `internal_force` rows are finite
at held knots where the box rests on the table; `trial_force` recognises it and recomputes
the summary from the trial arrays at knot resolution (`on_board`), marked `FILTER_KNOTS`.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from worker.evaluation.constraint import error_stats
from worker.sim import layout
from worker.sim.contact_forces import GripperBoxContact, gripper_box_contact
from worker.sim.scene import Scene

# Per-knot reduction over the physics steps of the segment ending at the knot (N, N m).
COLUMNS = ("f_mean", "f_max", "tension_max", "squeeze_max", "tau_mean", "tau_max")
SUMMARY_MEAN = ("f_mean", "tau_mean")  # time means (mean over held knots)
SUMMARY_MAX = ("f_max", "tension_max", "squeeze_max", "tau_max")  # peaks (max over held knots)
FILTER_CARRIED = "carried"  # physics steps in which the grippers alone carry the box
FILTER_KNOTS = "recomputed: held knots with the box off every board"  # an older record's
BOARD_TOL = 0.005  # m: a box centre this close above a board's resting height rests on it


def internal_wrench(
    wrench: np.ndarray, centroid: np.ndarray, p_WO: np.ndarray
) -> dict[str, np.ndarray]:
    """Decompose wrenches (..., 2, 6) about the box centre p_WO (..., 3) with contact
    centroids (..., 2, 3), all in W.

    Returns f_int, tau_int, net (..., 3 / 3 / 6; net about the box centre), axis u (..., 3),
    tension, shear, twist and bend (...,): tension signed (+ stretch).
    """
    W = np.asarray(wrench, dtype=np.float64)
    c = np.asarray(centroid, dtype=np.float64)
    r = c - np.asarray(p_WO, dtype=np.float64)[..., None, :]
    tau_c = W[..., 3:] - np.cross(r, W[..., :3])  # about each arm's own contact centroid
    f_int = 0.5 * (W[..., 0, :3] - W[..., 1, :3])
    tau_int = 0.5 * (tau_c[..., 0, :] - tau_c[..., 1, :])
    d = c[..., 1, :] - c[..., 0, :]
    n = np.linalg.norm(d, axis=-1, keepdims=True)
    u = d / np.where(n > 0.0, n, 1.0)
    f_ax = np.sum(f_int * u, axis=-1)
    t_ax = np.sum(tau_int * u, axis=-1)
    return {
        "f_int": f_int,
        "tau_int": tau_int,
        "net": W[..., 0, :] + W[..., 1, :],
        "axis": u,
        "tension": -f_ax,
        "shear": np.linalg.norm(f_int - f_ax[..., None] * u, axis=-1),
        "twist": t_ax,
        "bend": np.linalg.norm(tau_int - t_ax[..., None] * u, axis=-1),
    }


def carried(contact: GripperBoxContact) -> bool:
    """Both fingers of both grippers press on the box and nothing else touches it (so the
    net gripper wrench is what accelerates the box against gravity)."""
    return bool(np.all(contact.pad_normal > 0.0)) and not contact.env_contact


class ForceMeter:
    """Per-physics-step internal force of one trial, reduced per knot segment."""

    def __init__(self, scene: Scene) -> None:
        self.scene = scene
        self.last: GripperBoxContact | None = None
        self._f: list[float] = []
        self._T: list[float] = []
        self._tau: list[float] = []

    def stepped(self) -> None:
        g = gripper_box_contact(self.scene)
        self.last = g
        if not carried(g):
            return
        d = internal_wrench(g.wrench, g.centroid, g.p_WO)
        self._f.append(float(np.linalg.norm(d["f_int"])))
        self._T.append(float(d["tension"]))
        self._tau.append(float(np.linalg.norm(d["tau_int"])))

    def segment(self) -> np.ndarray:
        """`COLUMNS` (6,) of the steps since the last call (NaN where not carried)."""
        f, T, tau = np.asarray(self._f), np.asarray(self._T), np.asarray(self._tau)
        self._f, self._T, self._tau = [], [], []
        if f.size == 0:
            return np.full(len(COLUMNS), np.nan)
        return np.array(
            [f.mean(), f.max(), max(T.max(), 0.0), max(-T.min(), 0.0), tau.mean(), tau.max()]
        )

    def knot(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(wrench (2, 6), pad normal (2, 2), centroid (2, 3)) after the knot's last step."""
        g = self.last if self.last is not None else gripper_box_contact(self.scene)
        return g.wrench, g.pad_normal, g.centroid


def _nanmean(x: np.ndarray) -> float | None:
    x = x[np.isfinite(x)]
    return float(x.mean()) if x.size else None


def _nanmax(x: np.ndarray) -> float | None:
    x = x[np.isfinite(x)]
    return float(x.max()) if x.size else None


def force_summary(internal: np.ndarray, held: np.ndarray, pad_normal: np.ndarray,
                  wrench: np.ndarray) -> dict:  # fmt: skip
    """A trial's internal force while held: time means and peaks of `COLUMNS` over the held
    knots (N+1 rows), the grip squeeze (mean pad normal force per finger) and the carried
    load (mean |net force| of the knot samples)."""
    held = np.asarray(held, dtype=bool)
    rows = np.asarray(internal, dtype=np.float64)[held]
    ok = np.all(np.isfinite(rows), axis=1) if rows.size else np.zeros(0, dtype=bool)
    rows = rows[ok]
    out: dict = {"n_knots": int(len(rows))}
    for k in SUMMARY_MEAN:
        out[k] = _nanmean(rows[:, COLUMNS.index(k)]) if len(rows) else None
    for k in SUMMARY_MAX:
        out[k] = _nanmax(rows[:, COLUMNS.index(k)]) if len(rows) else None
    pads = np.asarray(pad_normal, dtype=np.float64)[held][ok]
    out["pad_normal_mean"] = float(pads.mean()) if pads.size else None
    net = np.asarray(wrench, dtype=np.float64)[held][ok]
    out["net_mean"] = (
        float(np.linalg.norm(net[:, 0, :3] + net[:, 1, :3], axis=-1).mean()) if net.size else None
    )
    out["filter"] = FILTER_CARRIED
    return out


def on_board(box_pose: np.ndarray) -> np.ndarray:
    """(N+1,) bool: the box centre rests on the table or on a shelf board at that knot (within
    `BOARD_TOL` of its resting height there; a shelf board only under the tower)."""
    b = np.asarray(box_pose, dtype=np.float64)
    z, y = b[:, 2], b[:, 1]
    out = np.abs(z - layout.BOX_HALF_Z) < BOARD_TOL
    under = np.abs(y - layout.SHELF_Y) < 0.5 * (layout.SHELF_BOARD[1] + layout.BOX_SIZE[1])
    for top in layout.SHELF_TOPS:
        out |= under & (np.abs(z - (top + layout.BOX_HALF_Z)) < BOARD_TOL)
    return out


def predates_carried_filter(arrays: dict[str, np.ndarray]) -> bool:
    """The record's force rows were sampled with the older filter: some held knot whose whole
    segment had the box on a board (at that knot and the one before) still has a finite row
    (the carried filter leaves such a segment NaN)."""
    if "internal_force" not in arrays:
        return False
    board = on_board(arrays["box_pose"])
    whole = board & np.concatenate([[True], board[:-1]])
    rows = np.asarray(arrays["internal_force"], dtype=np.float64)
    finite = np.all(np.isfinite(rows), axis=1)
    return bool(np.any(np.asarray(arrays["knot_held"], dtype=bool) & whole & finite))


def recompute_force(arrays: dict[str, np.ndarray]) -> dict:
    """`force_summary` of an older record over the held knots whose segment ends and starts
    with the box off every board (knot resolution: the per-step samples are not stored)."""
    board = on_board(arrays["box_pose"])
    touched = board | np.concatenate([[True], board[:-1]])
    held = np.asarray(arrays["knot_held"], dtype=bool) & ~touched
    out = force_summary(arrays["internal_force"], held, arrays["pad_normal"],
                        arrays["grip_wrench"])  # fmt: skip
    out["filter"] = FILTER_KNOTS
    return out


def trial_force(meta: dict, arrays: dict[str, np.ndarray]) -> dict | None:
    """A committed trial's force summary as it should be reported: the stored one when it is
    marked or was sampled with the carried filter (then marked), recomputed from the arrays
    when it predates that filter; None for a record without force (format 1)."""
    stored = meta.get("force")
    if stored is None or "internal_force" not in arrays:
        return stored
    if stored.get("filter"):
        return stored
    if predates_carried_filter(arrays):
        return recompute_force(arrays)
    return {**stored, "filter": FILTER_CARRIED}


def run_force(trials: Sequence[dict]) -> dict:
    """A run's internal force from the trials' `force_summary`s: the pooled time mean
    (weighted by held knots), the largest peak, and the distribution over trials."""
    trials = [t for t in trials if t and t.get("n_knots")]
    n = np.array([t["n_knots"] for t in trials], dtype=np.float64)
    filters = sorted({t.get("filter") or "unmarked" for t in trials})
    mark = ", ".join(filters) if len(filters) < 2 else "mixed: " + ", ".join(filters)
    out: dict = {"n_trials": len(trials), "n_knots": int(n.sum()), "filter": mark or None}
    for k in (*SUMMARY_MEAN, "pad_normal_mean", "net_mean"):
        v = np.array([t[k] if t[k] is not None else np.nan for t in trials], dtype=np.float64)
        m = np.isfinite(v)
        out[k] = float(np.sum(v[m] * n[m]) / n[m].sum()) if m.any() else None
    for k in SUMMARY_MAX:
        v = [t[k] for t in trials if t[k] is not None]
        out[k] = float(max(v)) if v else None
    out["per_trial"] = {
        k: error_stats([t[k] for t in trials if t[k] is not None])
        for k in (*SUMMARY_MEAN, *SUMMARY_MAX)
    }
    return out
