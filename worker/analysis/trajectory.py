"""Curvature and constraint error along a joint trajectory of the bimanual task.

For each configuration q_t: the Kretschmann scalar of the level set of X_LR through q_t
(docs/specs/curvature.md §7, the study's choice for off-manifold policy states) and the constraint
error of X_LR(q_t) against the reference X0 = X_LR(q0).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from worker.analysis.constraint_manifold import X_LR, kretschmann_task
from worker.robot.geometry import pose_error

SINGULAR_SIGMA_RATIO = 1e-6
"""Flag points whose s_6 / s_1 is below this: the level set is not a manifold there."""


@dataclass(frozen=True)
class TrajectoryCurvature:
    """Per-configuration results, all (T,).

    K: Kretschmann scalar (rad^-4); sigma_ratio: s_6 / s_1 of the relative twist Jacobian;
    singular: sigma_ratio < SINGULAR_SIGMA_RATIO (K is then not meaningful);
    pos_err (m) and rot_err (rad): X_LR(q_t) against X_LR(q0) (Euclidean, SO(3) geodesic).
    """

    K: np.ndarray
    sigma_ratio: np.ndarray
    singular: np.ndarray
    pos_err: np.ndarray
    rot_err: np.ndarray

    def to_dict(self) -> dict[str, list]:
        """Plain lists, JSON-able (non-finite values become None)."""
        out = {}
        for k, v in asdict(self).items():
            a = np.asarray(v)
            if a.dtype.kind == "f":
                out[k] = [float(x) if np.isfinite(x) else None for x in a]
            else:
                out[k] = a.tolist()
        return out


def curvature_along_trajectory(q: np.ndarray, q0: np.ndarray) -> TrajectoryCurvature:
    """q (T, 14) joint trajectory [left 7, right 7] in rad; q0 (14,) the grasp configuration."""
    q = np.atleast_2d(np.asarray(q, dtype=np.float64))
    res = kretschmann_task(q)
    X0 = X_LR(np.asarray(q0, dtype=np.float64))
    pos, rot = pose_error(np.broadcast_to(X0, (q.shape[0], 4, 4)), X_LR(q))
    return TrajectoryCurvature(
        K=res.K,
        sigma_ratio=res.sigma_ratio,
        singular=res.sigma_ratio < SINGULAR_SIGMA_RATIO,
        pos_err=pos,
        rot_err=rot,
    )


def episode_curvature(q14: np.ndarray, lock: np.ndarray) -> dict:
    """K of the level set of X_LR through each commanded configuration, and the constraint
    error against X_LR at the first locked sample (the grasp); all samples of the episode."""
    locked = np.flatnonzero(np.asarray(lock, dtype=bool))
    q0 = q14[locked[0]] if locked.size else q14[0]
    res = curvature_along_trajectory(q14, q0)
    return {
        "K": res.K.tolist(),
        "singular": res.singular.tolist(),
        "pos_err_cm": (res.pos_err * 100).tolist(),
        "rot_err_deg": np.degrees(res.rot_err).tolist(),
        "locked": np.asarray(lock, dtype=bool).tolist(),
    }
