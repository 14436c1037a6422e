"""The task constraint through pinocchio's analytic kinematic Hessians (third route).

Uses worker.robot's ``BimanualPinocchio`` (one 14-joint tree, bases at X_WL0 / X_WR0, G
frames). One configuration at a time, as pinocchio's Python API is. J_w = J_R^W - J_L^W
(WORLD twists); its derivative is H_R - H_L from ``kinematic_hessians``, which returns
H[k, j, i] = dJ[k, j] / dq_i after fixing pinocchio 4.1's scrambled memory layout
(docs/pitfalls.md; tests/analysis/test_task_constraint.py re-checks the layout against finite
differences, because a wrong layout gives plausible-looking garbage).
"""

from __future__ import annotations

import numpy as np

from worker.analysis.curvature import CurvatureResult, kretschmann, kretschmann_single

TASK_RANK = 6


class PinocchioTask:
    """Per-configuration derivatives of J_w for the bimanual constraint (not thread-safe)."""

    def __init__(self) -> None:
        from worker.robot.pinocchio_model import BimanualPinocchio

        self.robot = BimanualPinocchio()

    def derivatives(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """J_w (6, 14) and H (6, 14, 14) with H[k, i, j] = d J_w[k, j] / d q_i at q (14,)."""
        J_l, J_r = self.robot.jacobians(q, "WORLD")
        H_l, H_r = self.robot.kinematic_hessians(q, "WORLD")  # [k, j, i]
        return J_r - J_l, np.swapaxes(H_r - H_l, 1, 2)

    def kretschmann_one(self, q: np.ndarray) -> float:
        """K (rad^-4) of the level set through q (14,), low-overhead single path."""
        return kretschmann_single(*self.derivatives(q), TASK_RANK)

    def kretschmann(self, q: np.ndarray) -> CurvatureResult:
        """K of the level sets through the rows of q (B, 14), with rank diagnostics."""
        JH = [self.derivatives(qi) for qi in np.atleast_2d(q)]
        return kretschmann(
            np.stack([j for j, _ in JH]), np.stack([h for _, h in JH]), rank=TASK_RANK
        )
