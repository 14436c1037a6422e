"""Projection of joint commands onto the grasp constraint X_LR = X_LR_ref, by the analytic IK.

The explicit remedy for a policy's relative-pose error (docs/specs/scene.md, "Constraint
error"): a command q = (q_l, q_r) is replaced by the nearest configuration that keeps the
reference relative pose X_LR_ref (measured at the latest observation):

  leader "left":   X_WGr' = X_WGl(q_l) X_LR_ref; q_r' = SewIK(X_WGr', psi(q_r)) nearest q_r
  leader "right":  X_WGl' = X_WGr(q_r) X_LR_ref^-1; q_l' likewise, the right arm unchanged
  "symmetric":     both move half-way. With H = X_LR_ref^(1/2) (H H = X_LR_ref), each arm
                   proposes a middle frame, M_l = X_WGl H and M_r = X_WGr H^-1 (equal when the
                   constraint holds); M is their geodesic midpoint, X_WGl' = M H^-1,
                   X_WGr' = M H, and both arms are solved.

Each solve keeps the predicted elbow angle psi of the arm it replaces and takes the branch
nearest the predicted joints (the same `SewIK.nearest_floats` the commander uses). A solve
that fails (out of reach, limits, psi undefined, FK check, a joint jumping more than
`max_jump` from the prediction) leaves the command as predicted: a fallback, counted by reason.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from worker.robot import fastse3, model
from worker.robot.geometry import inverse, make_transform, so3_exp, so3_log
from worker.robot.ik import IKStatus, SewIK, reason
from worker.robot.kinematics import X_LR, fk_chain
from worker.robot.sew import psi_from_points

Leader = Literal["left", "right", "symmetric"]
LEADERS: tuple[str, ...] = ("left", "right", "symmetric")
MAX_JUMP = 0.3  # rad: a projected joint further than this from the prediction is refused
_T_WB = tuple(fastse3.from_matrix(X) for X in model.X_WB)
_T_BW = tuple(fastse3.inverse(T) for T in _T_WB)
_P_BS = (0.0, 0.0, model.D_BS)


def se3_sqrt(X: np.ndarray) -> np.ndarray:
    """H with H H = X (rotation angle below pi): R_H = exp(log(R)/2), p_H = (I + R_H)^-1 p."""
    R_h = so3_exp(0.5 * so3_log(X[:3, :3]))
    return make_transform(R_h, np.linalg.solve(np.eye(3) + R_h, X[:3, 3]))


@dataclass(frozen=True)
class ProjectionConfig:
    leader: Leader = "left"
    interpolation: bool = False  # also project the physics-rate first-order-hold commands
    max_jump: float = MAX_JUMP

    def __post_init__(self) -> None:
        if self.leader not in LEADERS:
            raise ValueError(f"leader: one of {LEADERS}, got {self.leader!r}")


class Projector:
    """Projects 14-joint commands onto X_LR = X_LR_ref."""

    def __init__(self, cfg: ProjectionConfig | None = None) -> None:
        self.cfg = cfg or ProjectionConfig()
        self.ik = SewIK()

    @staticmethod
    def reference(q14: np.ndarray) -> np.ndarray:
        """X_LR_ref of a (measured) configuration."""
        return X_LR(q14)

    def _tool_W(self, arm: int, q7: tuple[float, ...]) -> tuple[fastse3.T12, float]:
        """(X_WG as a 12-tuple, psi) of one arm's joints."""
        f = fk_chain(q7)
        psi = psi_from_points(_P_BS, f[12:15], f[15:18], self.ik.sew)
        return fastse3.compose(_T_WB[arm], self.ik.fk_floats(q7)), psi

    def _solve(self, arm: int, T_WG: fastse3.T12, psi: float, q_ref: tuple[float, ...]):
        if not math.isfinite(psi):
            return IKStatus.SEW_SINGULAR, ()
        T_BG = fastse3.compose(_T_BW[arm], T_WG)
        st, q, _, _ = self.ik.nearest_floats(T_BG, psi, q_ref, self.cfg.max_jump)
        return st, q

    def project(self, q14: np.ndarray, X_ref: np.ndarray) -> tuple[np.ndarray, str | None]:
        """(projected q14, None) or (q14 unchanged, the fallback's reason)."""
        q = [float(v) for v in q14[:14]]
        ql, qr = tuple(q[:7]), tuple(q[7:])
        leader = self.cfg.leader
        T_ref = fastse3.from_matrix(X_ref)
        if leader == "left":
            T_l, _ = self._tool_W(0, ql)
            _, psi_r = self._tool_W(1, qr)
            st, qr2 = self._solve(1, fastse3.compose(T_l, T_ref), psi_r, qr)
            out = (ql, qr2)
        elif leader == "right":
            T_r, _ = self._tool_W(1, qr)
            _, psi_l = self._tool_W(0, ql)
            st, ql2 = self._solve(0, fastse3.compose(T_r, fastse3.inverse(T_ref)), psi_l, ql)
            out = (ql2, qr)
        else:
            st, out = self._symmetric(ql, qr, X_ref)
        if st != IKStatus.OK:
            return np.asarray(q14, dtype=np.float64).copy(), reason(st)
        res = np.asarray(q14, dtype=np.float64).copy()
        res[:7], res[7:14] = out
        return res, None

    def _symmetric(self, ql, qr, X_ref):  # noqa: ANN001, ANN202
        T_l, psi_l = self._tool_W(0, ql)
        T_r, psi_r = self._tool_W(1, qr)
        H = se3_sqrt(X_ref)
        M_l = fastse3.to_matrix(T_l) @ H
        M_r = fastse3.to_matrix(T_r) @ inverse(H)
        M = M_l @ se3_sqrt(inverse(M_l) @ M_r)
        st, ql2 = self._solve(0, fastse3.from_matrix(M @ inverse(H)), psi_l, ql)
        if st != IKStatus.OK:
            return st, ()
        st, qr2 = self._solve(1, fastse3.from_matrix(M @ H), psi_r, qr)
        return st, (ql2, qr2)
