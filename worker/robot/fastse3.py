"""Rigid transforms as 12 plain floats for per-tick code (IK, FK checks, transform lock).

A transform is the row-major top 3x4 block of its 4x4 matrix:
(r00, r01, r02, px, r10, r11, r12, py, r20, r21, r22, pz). Small numpy arrays cost
microseconds per operation; these tuples cost a fraction of that (docs/specs/sew_ik.md §9).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

T12 = tuple[float, ...]
IDENTITY: T12 = (1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0)


def from_matrix(X: np.ndarray) -> T12:
    """12-tuple from a (4, 4) array (no validation)."""
    return tuple(X[:3].ravel().tolist())


def to_matrix(T: Sequence[float]) -> np.ndarray:
    """(4, 4) array from a 12-tuple."""
    X = np.eye(4)
    X[:3] = np.reshape(T, (3, 4))
    return X


def compose(A: Sequence[float], B: Sequence[float]) -> T12:
    """A * B."""
    a0, a1, a2, a3, a4, a5, a6, a7, a8, a9, a10, a11 = A
    b0, b1, b2, b3, b4, b5, b6, b7, b8, b9, b10, b11 = B
    return (
        a0 * b0 + a1 * b4 + a2 * b8, a0 * b1 + a1 * b5 + a2 * b9,
        a0 * b2 + a1 * b6 + a2 * b10, a0 * b3 + a1 * b7 + a2 * b11 + a3,
        a4 * b0 + a5 * b4 + a6 * b8, a4 * b1 + a5 * b5 + a6 * b9,
        a4 * b2 + a5 * b6 + a6 * b10, a4 * b3 + a5 * b7 + a6 * b11 + a7,
        a8 * b0 + a9 * b4 + a10 * b8, a8 * b1 + a9 * b5 + a10 * b9,
        a8 * b2 + a9 * b6 + a10 * b10, a8 * b3 + a9 * b7 + a10 * b11 + a11,
    )  # fmt: skip


def inverse(A: Sequence[float]) -> T12:
    """A^-1 using R^T."""
    a0, a1, a2, a3, a4, a5, a6, a7, a8, a9, a10, a11 = A
    return (
        a0, a4, a8, -(a0 * a3 + a4 * a7 + a8 * a11),
        a1, a5, a9, -(a1 * a3 + a5 * a7 + a9 * a11),
        a2, a6, a10, -(a2 * a3 + a6 * a7 + a10 * a11),
    )  # fmt: skip


def inv_compose(A: Sequence[float], B: Sequence[float]) -> T12:
    """A^-1 * B without forming the inverse."""
    a0, a1, a2, a3, a4, a5, a6, a7, a8, a9, a10, a11 = A
    b0, b1, b2, b3, b4, b5, b6, b7, b8, b9, b10, b11 = B
    dx, dy, dz = b3 - a3, b7 - a7, b11 - a11
    return (
        a0 * b0 + a4 * b4 + a8 * b8, a0 * b1 + a4 * b5 + a8 * b9,
        a0 * b2 + a4 * b6 + a8 * b10, a0 * dx + a4 * dy + a8 * dz,
        a1 * b0 + a5 * b4 + a9 * b8, a1 * b1 + a5 * b5 + a9 * b9,
        a1 * b2 + a5 * b6 + a9 * b10, a1 * dx + a5 * dy + a9 * dz,
        a2 * b0 + a6 * b4 + a10 * b8, a2 * b1 + a6 * b5 + a10 * b9,
        a2 * b2 + a6 * b6 + a10 * b10, a2 * dx + a6 * dy + a10 * dz,
    )  # fmt: skip


def pose_error(A: Sequence[float], B: Sequence[float]) -> tuple[float, float]:
    """(|p_B - p_A|, geodesic angle between R_A and R_B), robust atan2 form."""
    a0, a1, a2, a3, a4, a5, a6, a7, a8, a9, a10, a11 = A
    b0, b1, b2, b3, b4, b5, b6, b7, b8, b9, b10, b11 = B
    dx, dy, dz = b3 - a3, b7 - a7, b11 - a11
    # D = R_A^T R_B; tr D = sum of elementwise products; vee(D - D^T) from the off-diagonals.
    tr = a0 * b0 + a1 * b1 + a2 * b2 + a4 * b4 + a5 * b5 + a6 * b6 + a8 * b8 + a9 * b9 + a10 * b10
    d21 = a2 * b1 + a6 * b5 + a10 * b9
    d12 = a1 * b2 + a5 * b6 + a9 * b10
    d02 = a0 * b2 + a4 * b6 + a8 * b10
    d20 = a2 * b0 + a6 * b4 + a10 * b8
    d10 = a1 * b0 + a5 * b4 + a9 * b8
    d01 = a0 * b1 + a4 * b5 + a8 * b9
    sx, sy, sz = d21 - d12, d02 - d20, d10 - d01
    rot = math.atan2(0.5 * math.sqrt(sx * sx + sy * sy + sz * sz), 0.5 * (tr - 1.0))
    return math.sqrt(dx * dx + dy * dy + dz * dz), rot


def check_transform(T: Sequence[float], name: str, tol: float = 1e-9) -> None:
    """ValueError naming `name` unless T is finite with an orthonormal, det +1 rotation."""
    r0, r1, r2, px, r3, r4, r5, py, r6, r7, r8, pz = T
    if not math.isfinite(r0 + r1 + r2 + px + r3 + r4 + r5 + py + r6 + r7 + r8 + pz):
        raise ValueError(f"{name}: contains NaN or inf")
    e0 = r0 * r0 + r3 * r3 + r6 * r6 - 1.0
    e1 = r1 * r1 + r4 * r4 + r7 * r7 - 1.0
    e2 = r2 * r2 + r5 * r5 + r8 * r8 - 1.0
    e3 = r0 * r1 + r3 * r4 + r6 * r7
    e4 = r0 * r2 + r3 * r5 + r6 * r8
    e5 = r1 * r2 + r4 * r5 + r7 * r8
    if e0 * e0 + e1 * e1 + e2 * e2 + e3 * e3 + e4 * e4 + e5 * e5 > tol * tol:
        e = max(abs(e0), abs(e1), abs(e2), abs(e3), abs(e4), abs(e5))
        if e > tol:
            raise ValueError(f"{name}: rotation block is not orthonormal (|R^T R - I| = {e:.2e})")
    det = r0 * (r4 * r8 - r5 * r7) - r1 * (r3 * r8 - r5 * r6) + r2 * (r3 * r7 - r4 * r6)
    if det < 0.0:
        raise ValueError(f"{name}: rotation block has det -1 (a reflection)")


def transform_arg(X: object, name: str) -> T12:
    """Validate a (4, 4) rigid transform (array-like) cheaply and return its 12-tuple."""
    if isinstance(X, np.ndarray) and X.shape == (4, 4) and X.dtype == np.float64:
        v = X.ravel().tolist()
    else:
        try:
            A = np.asarray(X, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{name}: not a numeric array ({exc})") from None
        if A.shape != (4, 4):
            raise ValueError(f"{name}: expected shape (4, 4), got {A.shape}")
        v = A.ravel().tolist()
    T = tuple(v[:12])
    b0, b1, b2, b3 = v[12:]
    if not (b0 == 0.0 and b1 == 0.0 and b2 == 0.0 and b3 == 1.0):
        if not math.isfinite(b0 + b1 + b2 + b3):
            raise ValueError(f"{name}: contains NaN or inf")
        raise ValueError(f"{name}: bottom row must be (0, 0, 0, 1)")
    check_transform(T, name)
    return T


def vector_arg(x: object, n: int, name: str) -> tuple[float, ...]:
    """Validate a finite length-n vector cheaply and return it as a float tuple."""
    if isinstance(x, np.ndarray) and x.shape == (n,) and x.dtype == np.float64:
        v = tuple(x.tolist())
    elif isinstance(x, tuple | list) and len(x) == n:
        try:
            v = tuple(map(float, x))
        except (TypeError, ValueError):
            raise ValueError(f"{name}: entries must be real numbers") from None
    else:
        try:
            a = np.asarray(x, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{name}: not a numeric array ({exc})") from None
        if a.shape != (n,):
            raise ValueError(f"{name}: expected shape ({n},), got {a.shape}")
        v = tuple(a.tolist())
    if not math.isfinite(sum(v)) and not all(map(math.isfinite, v)):  # sum: fast path
        raise ValueError(f"{name}: contains NaN or inf")
    return v


def scalar_arg(x: object, name: str) -> float:
    """Validate a finite real scalar."""
    try:
        v = float(x)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise ValueError(f"{name}: must be a real number, got {x!r}") from None
    if not math.isfinite(v):
        raise ValueError(f"{name}: must be finite, got {v}")
    return v


def rate_limit(
    A: Sequence[float], B: Sequence[float], max_dp: float, max_dth: float
) -> tuple[T12, bool]:
    """Step from A toward B by at most max_dp (m) and max_dth (rad); (pose, clamped?).

    Translation moves on the straight line, rotation on the geodesic R_A Rot(n, t).
    """
    a0, a1, a2, a3, a4, a5, a6, a7, a8, a9, a10, a11 = A
    b0, b1, b2, b3, b4, b5, b6, b7, b8, b9, b10, b11 = B
    dx, dy, dz = b3 - a3, b7 - a7, b11 - a11
    dp = math.sqrt(dx * dx + dy * dy + dz * dz)
    clamped = False
    if dp > max_dp:
        f = max_dp / dp
        dx, dy, dz = dx * f, dy * f, dz * f
        clamped = True
    D = inv_compose((a0, a1, a2, 0.0, a4, a5, a6, 0.0, a8, a9, a10, 0.0),
                    (b0, b1, b2, 0.0, b4, b5, b6, 0.0, b8, b9, b10, 0.0))  # fmt: skip
    sx, sy, sz = D[9] - D[6], D[2] - D[8], D[4] - D[1]  # 2 sin(th) n
    sn = math.sqrt(sx * sx + sy * sy + sz * sz)
    th = math.atan2(0.5 * sn, 0.5 * (D[0] + D[5] + D[10] - 1.0))
    if th <= max_dth:
        R = (b0, b1, b2, b4, b5, b6, b8, b9, b10)
    else:
        clamped = True
        if sn > 1e-6:
            nx, ny, nz = sx / sn, sy / sn, sz / sn
        else:  # near pi: axis from the symmetric part of D
            from worker.robot.geometry import so3_log

            w = so3_log(to_matrix(D)[:3, :3])
            nw = float(np.linalg.norm(w))
            nx, ny, nz = (float(v) / nw for v in w)
        c, s = math.cos(max_dth), math.sin(max_dth)
        v = 1.0 - c
        K = (
            c + nx * nx * v, nx * ny * v - nz * s, nx * nz * v + ny * s,
            nx * ny * v + nz * s, c + ny * ny * v, ny * nz * v - nx * s,
            nx * nz * v - ny * s, ny * nz * v + nx * s, c + nz * nz * v,
        )  # fmt: skip
        R = (
            a0 * K[0] + a1 * K[3] + a2 * K[6], a0 * K[1] + a1 * K[4] + a2 * K[7],
            a0 * K[2] + a1 * K[5] + a2 * K[8], a4 * K[0] + a5 * K[3] + a6 * K[6],
            a4 * K[1] + a5 * K[4] + a6 * K[7], a4 * K[2] + a5 * K[5] + a6 * K[8],
            a8 * K[0] + a9 * K[3] + a10 * K[6], a8 * K[1] + a9 * K[4] + a10 * K[7],
            a8 * K[2] + a9 * K[5] + a10 * K[8],
        )  # fmt: skip
    return (
        R[0],
        R[1],
        R[2],
        a3 + dx,
        R[3],
        R[4],
        R[5],
        a7 + dy,
        R[6],
        R[7],
        R[8],
        a11 + dz,
    ), clamped
