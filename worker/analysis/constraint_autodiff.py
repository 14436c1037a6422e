"""The task constraint's residuals in torch, differentiated by autodiff (independent route).

FK here is written from the URDF's XML placements (``chain_from_urdf_xml``), not from the
analytic route's pinocchio-parsed chain, and its derivatives come from torch.func, so it
shares nothing with constraint_manifold.py but the URDF file. f12 is the study's residual
vec([R_LR - R0 | p_LR - p0]) (docs/specs/curvature.md §6.1), redundant with rank 6; f6 the minimal
[p_LR - p0 ; Log(R0^T R_LR)] (§6.2) with a log that is smooth at the identity.
"""

from __future__ import annotations

import numpy as np
import torch

from worker.analysis.autodiff import jacobian_hessian
from worker.analysis.curvature import CurvatureResult, kretschmann
from worker.analysis.iiwa_chain import N_ARM, BimanualChain, chain_from_urdf_xml

TASK_RANK = 6


def _rz(theta: torch.Tensor) -> torch.Tensor:
    c, s = torch.cos(theta), torch.sin(theta)
    z, o = torch.zeros_like(theta), torch.ones_like(theta)
    return torch.stack([c, -s, z, z, s, c, z, z, z, z, o, z, z, z, z, o]).reshape(4, 4)


def _fk_tool(X_PJ: torch.Tensor, X_WB: torch.Tensor, X_7G: torch.Tensor, q7: torch.Tensor):
    T = X_WB
    for i in range(N_ARM):
        T = T @ X_PJ[i] @ _rz(q7[i])
    return T @ X_7G


def _make_X_LR(chain: BimanualChain | None):
    """q (14,) -> (R_LR (3, 3), p_LR (3,)) in torch, from the XML-read chain."""
    chain = chain or chain_from_urdf_xml()
    X_PJ = torch.tensor(np.array(chain.X_PJ), dtype=torch.float64)
    X_WL, X_WR = (torch.tensor(np.array(chain.X_WB[a]), dtype=torch.float64) for a in (0, 1))
    X_7G = torch.tensor(np.array(chain.X_7G), dtype=torch.float64)

    def rel(q: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        X_WGl = _fk_tool(X_PJ, X_WL, X_7G, q[:N_ARM])
        X_WGr = _fk_tool(X_PJ, X_WR, X_7G, q[N_ARM:])
        R_WGl, p_WGl = X_WGl[:3, :3], X_WGl[:3, 3]
        return R_WGl.T @ X_WGr[:3, :3], R_WGl.T @ (X_WGr[:3, 3] - p_WGl)

    return rel


def make_residual12(X0: np.ndarray, chain: BimanualChain | None = None):
    """f12(q) = vec([R_LR(q) - R0 | p_LR(q) - p0]) in R^12 for q (14,), as a torch function."""
    rel = _make_X_LR(chain)
    target = torch.as_tensor(np.asarray(X0)[:3, :4].reshape(-1), dtype=torch.float64)

    def f12(q: torch.Tensor) -> torch.Tensor:
        R_LR, p_LR = rel(q)
        return torch.cat([R_LR, p_LR[:, None]], dim=1).reshape(-1) - target

    return f12


SERIES_BELOW = 1e-8  # |s|^2 below which the log uses its Taylor series


def so3_log_smooth(R: torch.Tensor) -> torch.Tensor:
    """Rotation vector of R (3, 3), twice differentiable at the identity (angle < pi/2).

    omega = c(|s|^2) s with s = vee(R - R^T)/2 and c(x) = atan2(sqrt x, cos th)/sqrt x,
    switching to c(x) = 1 + x/6 + 3x^2/40 + 5x^3/112 for small x with a safe where
    (docs/specs/curvature.md §6.2): arccos has an infinite derivative at angle 0 and autodiff
    gives NaN.
    """
    s = 0.5 * torch.stack([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    x = s @ s
    cos = 0.5 * (R[0, 0] + R[1, 1] + R[2, 2] - 1.0)
    small = x < SERIES_BELOW
    x_safe = torch.where(small, torch.ones_like(x), x)
    root = torch.sqrt(x_safe)
    exact = torch.atan2(root, cos) / root
    series = 1.0 + x / 6.0 + 3.0 * x**2 / 40.0 + 5.0 * x**3 / 112.0
    return torch.where(small, series, exact) * s


def make_residual6(X0: np.ndarray, chain: BimanualChain | None = None):
    """f6(q) = [p_LR(q) - p0 ; Log(R0^T R_LR(q))] in R^6, full row rank (curvature.md §6.2)."""
    rel = _make_X_LR(chain)
    R0 = torch.as_tensor(np.asarray(X0)[:3, :3], dtype=torch.float64)
    p0 = torch.as_tensor(np.asarray(X0)[:3, 3], dtype=torch.float64)

    def f6(q: torch.Tensor) -> torch.Tensor:
        R_LR, p_LR = rel(q)
        return torch.cat([p_LR - p0, so3_log_smooth(R0.T @ R_LR)])

    return f6


def X_LR_torch(q: np.ndarray, chain: BimanualChain | None = None) -> np.ndarray:
    """X_LR (4, 4) for q (14,) through this module's FK (for cross-checks)."""
    f12 = make_residual12(np.zeros((4, 4)), chain)
    with torch.no_grad():
        v = f12(torch.as_tensor(q, dtype=torch.float64)).numpy().reshape(3, 4)
    return np.vstack([v, [0.0, 0.0, 0.0, 1.0]])


def kretschmann_task_autodiff(
    q: np.ndarray,
    q0: np.ndarray | None = None,
    chain: BimanualChain | None = None,
    residual: str = "f12",
) -> CurvatureResult:
    """Kretschmann scalar of the level set of X_LR through each row of q (B, 14).

    q0 (14,) sets X0 = X_LR(q0) (default: the first row). For f12 it only shifts the
    residual, so it cannot change J, H or K; for f6 it picks the log chart, which also
    leaves K unchanged while the rotation from X0 stays below pi/2.
    """
    q = np.atleast_2d(q)
    X0 = X_LR_torch(q0 if q0 is not None else q[0], chain)
    make = {"f12": make_residual12, "f6": make_residual6}[residual]
    J, H = jacobian_hessian(make(X0, chain), q)
    return kretschmann(J, H, rank=TASK_RANK)
