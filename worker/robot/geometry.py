"""Batched SE(3)/SO(3) helpers on homogeneous 4x4 matrices, plus input validation.

Every function accepts a leading batch shape: rotations are (..., 3, 3), transforms
(..., 4, 4), twists (..., 6) ordered (v, w) (linear first, as pinocchio's Motion). Logs and
errors use atan2 forms, never arccos, so they stay accurate near angle 0 and pi.
"""

from __future__ import annotations

import math

import numpy as np

ORTHO_TOL = 1e-9  # max |R^T R - I| accepted by the validators
_SMALL = 1e-8  # below this angle, series expansions replace the closed forms


# ----------------------------------------------------------------------------- validation
def as_transform(X: object, name: str = "X", batch: bool = False) -> np.ndarray:
    """Validate a rigid transform (4, 4), or (..., 4, 4) with batch=True; return float64.

    Raises ValueError naming `name` for wrong shapes, non-finite entries, a bottom row other
    than (0, 0, 0, 1) or a rotation block that is not orthonormal with det +1 (to ORTHO_TOL).
    """
    try:
        A = np.asarray(X, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name}: not a numeric array ({exc})") from None
    if A.shape[-2:] != (4, 4) or (not batch and A.ndim != 2) or A.ndim < 2:
        want = "(..., 4, 4)" if batch else "(4, 4)"
        raise ValueError(f"{name}: expected shape {want}, got {A.shape}")
    if not np.all(np.isfinite(A)):
        raise ValueError(f"{name}: contains NaN or inf")
    if np.any(np.abs(A[..., 3, :] - (0.0, 0.0, 0.0, 1.0)) > ORTHO_TOL):
        raise ValueError(f"{name}: bottom row must be (0, 0, 0, 1)")
    _check_rotation(A[..., :3, :3], name)
    return A


def as_rotation(R: object, name: str = "R", batch: bool = False) -> np.ndarray:
    """Validate a rotation matrix (3, 3) or (..., 3, 3); ValueError naming `name` otherwise."""
    try:
        A = np.asarray(R, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name}: not a numeric array ({exc})") from None
    if A.shape[-2:] != (3, 3) or (not batch and A.ndim != 2) or A.ndim < 2:
        want = "(..., 3, 3)" if batch else "(3, 3)"
        raise ValueError(f"{name}: expected shape {want}, got {A.shape}")
    if not np.all(np.isfinite(A)):
        raise ValueError(f"{name}: contains NaN or inf")
    _check_rotation(A, name)
    return A


def _check_rotation(R: np.ndarray, name: str) -> None:
    E = np.swapaxes(R, -1, -2) @ R - np.eye(3)
    if np.any(np.abs(E) > ORTHO_TOL):
        raise ValueError(f"{name}: rotation block is not orthonormal (|R^T R - I| > {ORTHO_TOL})")
    if np.any(np.linalg.det(R) < 0.0):
        raise ValueError(f"{name}: rotation block has det -1 (a reflection)")


def as_vector(x: object, n: int, name: str, batch: bool = False) -> np.ndarray:
    """Validate a finite float vector of length n, or (..., n) with batch=True."""
    try:
        a = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name}: not a numeric array ({exc})") from None
    if a.ndim < 1 or a.shape[-1] != n or (not batch and a.ndim != 1):
        want = f"(..., {n})" if batch else f"({n},)"
        raise ValueError(f"{name}: expected shape {want}, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name}: contains NaN or inf")
    return a


# ----------------------------------------------------------------------------- constructors
def make_transform(R: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Stack rotations (..., 3, 3) and positions (..., 3) into transforms (..., 4, 4)."""
    R = np.asarray(R, dtype=np.float64)
    p = np.asarray(p, dtype=np.float64)
    shape = np.broadcast_shapes(R.shape[:-2], p.shape[:-1])
    X = np.zeros(shape + (4, 4))
    X[..., :3, :3] = R
    X[..., :3, 3] = p
    X[..., 3, 3] = 1.0
    return X


def inverse(X: np.ndarray) -> np.ndarray:
    """X_BA from X_AB, batched, using R^T (exact for rigid transforms)."""
    X = np.asarray(X, dtype=np.float64)
    Rt = np.swapaxes(X[..., :3, :3], -1, -2)
    return make_transform(Rt, -np.einsum("...ij,...j->...i", Rt, X[..., :3, 3]))


def skew(w: np.ndarray) -> np.ndarray:
    """[w]x (..., 3, 3) with [w]x v = w x v."""
    w = np.asarray(w, dtype=np.float64)
    S = np.zeros(w.shape + (3,))
    S[..., 0, 1], S[..., 0, 2] = -w[..., 2], w[..., 1]
    S[..., 1, 0], S[..., 1, 2] = w[..., 2], -w[..., 0]
    S[..., 2, 0], S[..., 2, 1] = -w[..., 1], w[..., 0]
    return S


def vee(S: np.ndarray) -> np.ndarray:
    """Inverse of skew for the antisymmetric part: (S - S^T)/2 -> (..., 3)."""
    S = np.asarray(S, dtype=np.float64)
    return 0.5 * np.stack(
        [S[..., 2, 1] - S[..., 1, 2], S[..., 0, 2] - S[..., 2, 0], S[..., 1, 0] - S[..., 0, 1]],
        axis=-1,
    )


def rot_z(theta: np.ndarray | float) -> np.ndarray:
    """Rz(theta), batched over theta's shape."""
    t = np.asarray(theta, dtype=np.float64)
    c, s = np.cos(t), np.sin(t)
    R = np.zeros(t.shape + (3, 3))
    R[..., 0, 0], R[..., 0, 1], R[..., 1, 0], R[..., 1, 1] = c, -s, s, c
    R[..., 2, 2] = 1.0
    return R


# ----------------------------------------------------------------------------- SO(3)
def so3_exp(w: np.ndarray) -> np.ndarray:
    """Rodrigues: rotation vector (..., 3) -> R (..., 3, 3)."""
    w = np.asarray(w, dtype=np.float64)
    th2 = np.einsum("...i,...i->...", w, w)
    th = np.sqrt(th2)
    small = th < _SMALL
    ths = np.where(small, 1.0, th)
    A = np.where(small, 1.0 - th2 / 6.0, np.sin(ths) / ths)
    B = np.where(small, 0.5 - th2 / 24.0, (1.0 - np.cos(ths)) / (ths * ths))
    K = skew(w)
    return np.eye(3) + A[..., None, None] * K + B[..., None, None] * (K @ K)


def so3_log(R: np.ndarray) -> np.ndarray:
    """Rotation vector (..., 3) of R (..., 3, 3), angle in [0, pi], accurate near 0 and pi."""
    R = np.asarray(R, dtype=np.float64)
    s = vee(R)  # sin(theta) * n
    sn = np.linalg.norm(s, axis=-1)
    c = 0.5 * (np.trace(R, axis1=-2, axis2=-1) - 1.0)
    th = np.arctan2(sn, c)
    small = sn < _SMALL
    # Regular and small-angle: w = theta / sin(theta) * s.
    snn = np.where(small, 1.0, sn)
    fac = np.where(small, 1.0 + th * th / 6.0, th / snn)
    w = fac[..., None] * s
    # Near pi (small sin, c < 0): axis from the symmetric part, sign from s.
    near_pi = small & (c < 0.0)
    if np.any(near_pi):
        Rp = R[near_pi]
        cp = c[near_pi]
        B = 0.5 * (Rp + np.swapaxes(Rp, -1, -2)) - cp[:, None, None] * np.eye(3)  # (1-c) n n^T
        k = np.argmax(np.einsum("nii->ni", B), axis=-1)
        col = B[np.arange(len(k)), :, k]
        n = col / np.linalg.norm(col, axis=-1, keepdims=True)
        sp = s[near_pi]
        sign = np.where(np.einsum("ni,ni->n", n, sp) < 0.0, -1.0, 1.0)
        w[near_pi] = (sign * th[near_pi])[:, None] * n
    return w


def so3_angle(R_A: np.ndarray, R_B: np.ndarray) -> np.ndarray:
    """Geodesic angle between rotations, atan2(|vee(D - D^T)|/2, (tr D - 1)/2), D = R_A^T R_B."""
    D = np.swapaxes(np.asarray(R_A, dtype=np.float64), -1, -2) @ np.asarray(R_B, dtype=np.float64)
    sn = np.linalg.norm(vee(D), axis=-1)
    return np.arctan2(sn, 0.5 * (np.trace(D, axis1=-2, axis2=-1) - 1.0))


# ----------------------------------------------------------------------------- SE(3)
def se3_exp(xi: np.ndarray) -> np.ndarray:
    """Twist (..., 6) = (v, w) -> transform (..., 4, 4) (exponential coordinates)."""
    xi = np.asarray(xi, dtype=np.float64)
    v, w = xi[..., :3], xi[..., 3:]
    th2 = np.einsum("...i,...i->...", w, w)
    th = np.sqrt(th2)
    small = th < _SMALL
    ths = np.where(small, 1.0, th)
    B = np.where(small, 0.5 - th2 / 24.0, (1.0 - np.cos(ths)) / (ths * ths))
    C = np.where(small, 1.0 / 6.0 - th2 / 120.0, (ths - np.sin(ths)) / (ths**3))
    K = skew(w)
    V = np.eye(3) + B[..., None, None] * K + C[..., None, None] * (K @ K)
    return make_transform(so3_exp(w), np.einsum("...ij,...j->...i", V, v))


def se3_log(X: np.ndarray) -> np.ndarray:
    """Transform (..., 4, 4) -> twist (..., 6) = (v, w), inverse of se3_exp for angle < pi."""
    X = np.asarray(X, dtype=np.float64)
    w = so3_log(X[..., :3, :3])
    th2 = np.einsum("...i,...i->...", w, w)
    th = np.sqrt(th2)
    small = th < 1e-4
    ths = np.where(small, 1.0, th)
    # V^-1 = I - K/2 + D K^2 with D = (1 - th sin th / (2 (1 - cos th))) / th^2.
    D = np.where(
        small,
        1.0 / 12.0 + th2 / 720.0,
        (1.0 - ths * np.sin(ths) / (2.0 * (1.0 - np.cos(ths)))) / (ths * ths),
    )
    K = skew(w)
    Vinv = np.eye(3) - 0.5 * K + D[..., None, None] * (K @ K)
    v = np.einsum("...ij,...j->...i", Vinv, X[..., :3, 3])
    return np.concatenate([v, w], axis=-1)


def pose_error(X_A: np.ndarray, X_B: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(position error m, rotation error rad) between transforms, batched.

    Position error is |p_B - p_A| (Euclidean, in the common parent frame); rotation error is
    the SO(3) geodesic angle between R_A and R_B.
    """
    X_A = np.asarray(X_A, dtype=np.float64)
    X_B = np.asarray(X_B, dtype=np.float64)
    e_pos = np.linalg.norm(X_B[..., :3, 3] - X_A[..., :3, 3], axis=-1)
    return e_pos, so3_angle(X_A[..., :3, :3], X_B[..., :3, :3])


def orthonormalize(R: np.ndarray) -> np.ndarray:
    """Nearest rotation (polar/SVD projection), for callers holding float32-derived matrices."""
    U, _, Vt = np.linalg.svd(np.asarray(R, dtype=np.float64))
    d = np.sign(np.linalg.det(U @ Vt))
    U[..., :, 2] *= d[..., None]
    return U @ Vt


# ----------------------------------------------------------------------------- quaternions
def quat_xyzw_to_matrix(q: np.ndarray) -> np.ndarray:
    """pybullet-order quaternion (..., 4) = (x, y, z, w) -> R (..., 3, 3); normalises first."""
    q = np.asarray(q, dtype=np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    R = np.empty(q.shape[:-1] + (3, 3))
    R[..., 0, 0] = 1 - 2 * (y * y + z * z)
    R[..., 0, 1] = 2 * (x * y - z * w)
    R[..., 0, 2] = 2 * (x * z + y * w)
    R[..., 1, 0] = 2 * (x * y + z * w)
    R[..., 1, 1] = 1 - 2 * (x * x + z * z)
    R[..., 1, 2] = 2 * (y * z - x * w)
    R[..., 2, 0] = 2 * (x * z - y * w)
    R[..., 2, 1] = 2 * (y * z + x * w)
    R[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return R


def matrix_to_quat_xyzw(R: np.ndarray) -> np.ndarray:
    """R (..., 3, 3) -> unit quaternion (..., 4) = (x, y, z, w), w >= 0 (pybullet order)."""
    w = so3_log(R)
    th = np.linalg.norm(w, axis=-1)
    ths = np.where(th < _SMALL, 1.0, th)
    fac = np.where(th < _SMALL, 0.5 - th * th / 48.0, np.sin(0.5 * ths) / ths)
    return np.concatenate([fac[..., None] * w, np.cos(0.5 * th)[..., None]], axis=-1)


def quat_xyzw_yaw(q: np.ndarray) -> float:
    """Yaw (rad, about W z, in (-pi, pi]) of a pybullet-order quaternion (x, y, z, w)."""
    x, y, z, w = (float(v) for v in q)
    return math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
