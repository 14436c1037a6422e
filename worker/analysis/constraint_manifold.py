"""The bimanual task constraint M = {q : X_LR(q) = X_LR(q0)}: analytic Lie-bracket route.

Batched numpy (docs/specs/curvature.md §6.3). Each arm's world-frame joint twists are
xi_i = (p_i x w_i, w_i) (twist at the origin of W, pinocchio's WORLD convention). The
relative twist Jacobian J_w = [-J_L | J_R] (6, 14) equals Ad_{X_WR} times the body
Jacobian of X_LR, so by docs/specs/curvature.md §3 it gives the same second fundamental form as any
residual of X_LR. Its derivative is d xi_j / d q_i = [xi_i, xi_j] for i < j, 0 otherwise.
No autodiff, no per-configuration Python loop: this is the fast route.

Off the manifold the same formula gives the curvature of the level set through q (§7):
J and H do not depend on X0, so q0 enters only the reported constraint error.
"""

from __future__ import annotations

import numpy as np

from worker.analysis.curvature import CurvatureResult, kretschmann, kretschmann_single
from worker.analysis.iiwa_chain import N_ARM, BimanualChain, chain_from_kinematics

TASK_RANK = 6
N_Q = 2 * N_ARM


def _rotate_z_columns(T: np.ndarray, q: np.ndarray) -> np.ndarray:
    """T @ Rz(q) for T (B, 4, 4), q (B,), by mixing the first two columns."""
    c, s = np.cos(q)[:, None], np.sin(q)[:, None]
    out = T.copy()
    out[:, :, 0] = c * T[:, :, 0] + s * T[:, :, 1]
    out[:, :, 1] = -s * T[:, :, 0] + c * T[:, :, 1]
    return out


def arm_frames(
    chain: BimanualChain, X_WB: np.ndarray, q7: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Batched FK of one arm.

    q7: (B, 7). Returns joint axes w (B, 7, 3) and axis points p (B, 7, 3) in W, and the
    tool pose X_WG (B, 4, 4).
    """
    B = q7.shape[0]
    T = np.broadcast_to(X_WB, (B, 4, 4))
    w = np.empty((B, N_ARM, 3))
    p = np.empty((B, N_ARM, 3))
    for i in range(N_ARM):
        T = T @ chain.X_PJ[i]
        w[:, i] = T[:, :3, 2]
        p[:, i] = T[:, :3, 3]
        T = _rotate_z_columns(T, q7[:, i])
    return w, p, T @ chain.X_7G


def X_LR(q: np.ndarray, chain: BimanualChain | None = None) -> np.ndarray:
    """Pose of the right tool frame in the left one, (B, 14) -> (B, 4, 4) or (14,) -> (4, 4)."""
    chain = chain or chain_from_kinematics()
    qb = np.atleast_2d(q)
    _, _, X_WGl = arm_frames(chain, chain.X_WB[0], qb[:, :N_ARM])
    _, _, X_WGr = arm_frames(chain, chain.X_WB[1], qb[:, N_ARM:])
    out = np.linalg.inv(X_WGl) @ X_WGr
    return out[0] if np.ndim(q) == 1 else out


def _bracket(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """se(3) bracket of twists (v, w) in the last axis: (w1 x v2 - w2 x v1, w1 x w2)."""
    v1, w1, v2, w2 = a[..., :3], a[..., 3:], b[..., :3], b[..., 3:]
    return np.concatenate([np.cross(w1, v2) - np.cross(w2, v1), np.cross(w1, w2)], axis=-1)


_UPPER = np.triu(np.ones((N_ARM, N_ARM), dtype=bool), k=1)  # i < j


def arm_twists_and_derivatives(
    chain: BimanualChain, X_WB: np.ndarray, q7: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """World twists xi (B, 6, 7) and D (B, 6, 7, 7) with D[:, k, i, j] = d xi_j[k] / d q_i."""
    w, p, _ = arm_frames(chain, X_WB, q7)
    xi = np.concatenate([np.cross(p, w), w], axis=-1)  # (B, 7, 6)
    D = _bracket(xi[:, :, None, :], xi[:, None, :, :]) * _UPPER[None, :, :, None]
    return np.swapaxes(xi, 1, 2), np.moveaxis(D, -1, 1)


def task_derivatives(
    q: np.ndarray, chain: BimanualChain | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """J_w (B, 6, 14) and its derivative H (B, 6, 14, 14), H[:, k, i, j] = d J_w[k, j] / d q_i.

    H is not symmetric; its restriction to the tangent space is (docs/specs/curvature.md §6.3).
    """
    chain = chain or chain_from_kinematics()
    q = np.atleast_2d(np.asarray(q, dtype=np.float64))
    B = q.shape[0]
    xi_L, D_L = arm_twists_and_derivatives(chain, chain.X_WB[0], q[:, :N_ARM])
    xi_R, D_R = arm_twists_and_derivatives(chain, chain.X_WB[1], q[:, N_ARM:])
    J = np.concatenate([-xi_L, xi_R], axis=-1)
    H = np.zeros((B, 6, N_Q, N_Q))
    H[:, :, :N_ARM, :N_ARM] = -D_L
    H[:, :, N_ARM:, N_ARM:] = D_R
    return J, H


CHUNK = 128  # configurations per numpy pass: small enough to stay in cache


def kretschmann_task(
    q: np.ndarray, chain: BimanualChain | None = None, chunk: int = CHUNK
) -> CurvatureResult:
    """Kretschmann scalar (rad^-4) of the level set of X_LR through each row of q (B, 14).

    Fixed rank 6 (docs/specs/curvature.md §2); check ``sigma_ratio`` (s_6 / s_1) for singularities.
    """
    q = np.atleast_2d(np.asarray(q, dtype=np.float64))
    parts = []
    for start in range(0, q.shape[0], chunk):
        J, H = task_derivatives(q[start : start + chunk], chain)
        parts.append(kretschmann(J, H, rank=TASK_RANK))
    return CurvatureResult(
        **{
            k: np.concatenate([getattr(p, k) for p in parts])
            for k in CurvatureResult.__dataclass_fields__
        }
    )


def kretschmann_task_one(q: np.ndarray, chain: BimanualChain | None = None) -> float:
    """K (rad^-4) at one configuration q (14,) through the low-overhead single path."""
    J, H = task_derivatives(np.asarray(q, dtype=np.float64)[None], chain)
    return kretschmann_single(J[0], H[0], TASK_RANK)
