"""Vectorised SEW IK: the scalar mathematics of ik.SewIK.solve_base/select on (N,) arrays.

Reads only the solver's public setup (`ik_types.IKSetup`), so it does not import ik.py.

Every quantity is its own contiguous (N,) float64 array (the 4x4 inputs are transposed once
into 16 component rows), so a solve is a few hundred whole-array numpy operations and there
is no Python loop over targets. Exact degeneracies (hypot < EPS_AXIS) are patched on the few
affected rows only.
"""

from __future__ import annotations

import numpy as np

from worker.robot import model
from worker.robot.geometry import ORTHO_TOL
from worker.robot.ik_types import EPS_AXIS, REACH_MIN, REACH_TOL, IKBatch, IKSetup, IKStatus
from worker.robot.sew import EPS_SEW

_PI, _TWO_PI = np.pi, 2.0 * np.pi


def _components(X_BT: object, validate: bool) -> np.ndarray:
    """(16, N) contiguous rows of the row-major 4x4 entries; validates on request."""
    if not validate:
        X = np.asarray(X_BT, dtype=np.float64)
        return np.ascontiguousarray(X.reshape(-1, 16).T)
    try:
        X = np.asarray(X_BT, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"X_BT: not a numeric array ({exc})") from None
    if X.ndim != 3 or X.shape[1:] != (4, 4):
        raise ValueError(f"X_BT: expected shape (N, 4, 4), got {X.shape}")
    C = np.ascontiguousarray(X.reshape(-1, 16).T)
    if not np.isfinite(C).all():
        raise ValueError("X_BT: contains NaN or inf")
    if (np.abs(C[12:15]) > ORTHO_TOL).any() or (np.abs(C[15] - 1.0) > ORTHO_TOL).any():
        raise ValueError("X_BT: bottom row must be (0, 0, 0, 1)")
    r0, r1, r2, r3, r4, r5, r6, r7, r8 = C[0], C[1], C[2], C[4], C[5], C[6], C[8], C[9], C[10]
    err = np.maximum.reduce([
        np.abs(r0 * r0 + r3 * r3 + r6 * r6 - 1.0), np.abs(r1 * r1 + r4 * r4 + r7 * r7 - 1.0),
        np.abs(r2 * r2 + r5 * r5 + r8 * r8 - 1.0), np.abs(r0 * r1 + r3 * r4 + r6 * r7),
        np.abs(r0 * r2 + r3 * r5 + r6 * r8), np.abs(r1 * r2 + r4 * r5 + r7 * r8),
    ])  # fmt: skip
    if (err > ORTHO_TOL).any():
        k = int(np.argmax(err))
        raise ValueError(f"X_BT: rotation block {k} is not orthonormal (|R^T R - I| = "
                         f"{err[k]:.2e})")  # fmt: skip
    det = r0 * (r4 * r8 - r5 * r7) - r1 * (r3 * r8 - r5 * r6) + r2 * (r3 * r7 - r4 * r6)
    if (det < 0.0).any():
        raise ValueError(f"X_BT: rotation block {int(np.argmin(det))} has det -1 (a reflection)")
    return C


def _pair(x, y, z, hint, sign):
    """Spherical pair: a = atan2(s*y, s*x), b = atan2(rho, z) (b >= 0), with cos/sin of both;
    rows with rho < EPS_AXIS take a from the hint (docs/specs/sew_ik.md §5, steps 4-6)."""
    rho = np.hypot(x, y)
    a = np.arctan2(sign * y, sign * x)
    b = np.arctan2(rho, z)
    n = np.hypot(rho, z)
    deg = rho < EPS_AXIS
    with np.errstate(invalid="ignore", divide="ignore"):
        ca, sa = (sign / rho) * x, (sign / rho) * y
        cb, sb = z / n, rho / n
    if deg.any():
        i = np.flatnonzero(deg)
        a[i] = np.remainder(hint[i] + _PI, _TWO_PI) - _PI
        ca[i], sa[i] = np.cos(a[i]), np.sin(a[i])
        b[i] = np.arctan2(sign * (ca[i] * x[i] + sa[i] * y[i]), z[i])
        cb[i], sb[i] = np.cos(b[i]), np.sin(b[i])
    return a, ca, sa, b, cb, sb


def solve_base_batch(
    ik: IKSetup, C: np.ndarray, psi: np.ndarray, hint: np.ndarray
) -> tuple[np.ndarray, tuple[np.ndarray, ...]]:
    """(status (N,) int8, base joints q1..q7 as seven (N,) arrays) from components C (16, N)."""
    D_SE, D_EW = model.D_SE, model.D_EW
    r0, r1, r2, r3, r4, r5, r6, r7, r8 = C[0], C[1], C[2], C[4], C[5], C[6], C[8], C[9], C[10]
    if ik.tool.rotated:
        a = ik.tool.R_T7
        r0, r1, r2, r3, r4, r5, r6, r7, r8 = (
            r0 * a[0] + r1 * a[3] + r2 * a[6], r0 * a[1] + r1 * a[4] + r2 * a[7],
            r0 * a[2] + r1 * a[5] + r2 * a[8], r3 * a[0] + r4 * a[3] + r5 * a[6],
            r3 * a[1] + r4 * a[4] + r5 * a[7], r3 * a[2] + r4 * a[5] + r5 * a[8],
            r6 * a[0] + r7 * a[3] + r8 * a[6], r6 * a[1] + r7 * a[4] + r8 * a[7],
            r6 * a[2] + r7 * a[5] + r8 * a[8],
        )  # fmt: skip
    tx, ty, tz = ik.tool.p_WcT
    wx = C[3] - (r0 * tx + r1 * ty + r2 * tz)
    wy = C[7] - (r3 * tx + r4 * ty + r5 * tz)
    wz = C[11] - (r6 * tx + r7 * ty + r8 * tz) - model.D_BS
    L2 = wx * wx + wy * wy + wz * wz
    L = np.sqrt(L2)
    status = np.zeros(L.shape, dtype=np.int8)
    reach_bad = (L > D_SE + D_EW + REACH_TOL) | (L < REACH_MIN - REACH_TOL)
    any_reach = reach_bad.any()
    if any_reach:
        status[reach_bad] = IKStatus.OUT_OF_REACH
        L = np.where(reach_bad, 1.0, L)
    inv_L = 1.0 / L
    ux, uy, uz = wx * inv_L, wy * inv_L, wz * inv_L
    etx, ety, etz = ik.sew.e_t
    erx, ery, erz = ik.sew.e_r
    dx, dy, dz = ux - etx, uy - ety, uz - etz
    kx, ky, kz = dy * erz - dz * ery, dz * erx - dx * erz, dx * ery - dy * erx
    gx, gy, gz = ky * uz - kz * uy, kz * ux - kx * uz, kx * uy - ky * ux
    gn = np.sqrt(gx * gx + gy * gy + gz * gz)
    sew_bad = gn < EPS_SEW
    if sew_bad.any():
        sew_bad &= ~reach_bad
        status[sew_bad] = IKStatus.SEW_SINGULAR
        gn = np.where(gn < EPS_SEW, 1.0, gn)
    inv_g = 1.0 / gn
    gx, gy, gz = gx * inv_g, gy * inv_g, gz * inv_g
    cp, sp = np.cos(psi), np.sin(psi)
    ex = cp * gx + sp * (uy * gz - uz * gy)
    ey = cp * gy + sp * (uz * gx - ux * gz)
    ez = cp * gz + sp * (ux * gy - uy * gx)
    ca = (D_SE * D_SE - D_EW * D_EW + L2) * (inv_L / (2.0 * D_SE))
    np.clip(ca, -1.0, 1.0, out=ca)
    sa = np.sqrt(1.0 - ca * ca)
    sx, sy, sz = ca * ux + sa * ex, ca * uy + sa * ey, ca * uz + sa * ez
    k = D_SE / D_EW
    fx, fy, fz = wx / D_EW - k * sx, wy / D_EW - k * sy, wz / D_EW - k * sz
    q1, c1, s1, q2, c2, s2 = _pair(sx, sy, sz, hint[0], 1.0)
    a00, a01, a02 = c1 * c2, -s1, c1 * s2
    a10, a11, a12 = s1 * c2, c1, s1 * s2
    vx = a00 * fx + a10 * fy - s2 * fz
    vy = a01 * fx + a11 * fy
    vz = a02 * fx + a12 * fy + c2 * fz
    q3, c3, s3, q4, c4, s4 = _pair(vx, vy, vz, hint[2], -1.0)
    m0, m1, m2, m3 = c3 * c4, s3 * c4, c3 * s4, s3 * s4
    b00 = a00 * m0 + a01 * m1 + a02 * s4
    b10 = a10 * m0 + a11 * m1 + a12 * s4
    b20 = c2 * s4 - s2 * m0
    b01 = a01 * c3 - a00 * s3
    b11 = a11 * c3 - a10 * s3
    b21 = s2 * s3
    b02 = a02 * c4 - a00 * m2 - a01 * m3
    b12 = a12 * c4 - a10 * m2 - a11 * m3
    b22 = c2 * c4 + s2 * m2
    M00 = b00 * r0 + b10 * r3 + b20 * r6
    M10 = b01 * r0 + b11 * r3 + b21 * r6
    M20 = b02 * r0 + b12 * r3 + b22 * r6
    M02 = b00 * r2 + b10 * r5 + b20 * r8
    M12 = b01 * r2 + b11 * r5 + b21 * r8
    M22 = b02 * r2 + b12 * r5 + b22 * r8
    q5, c5, s5, q6, c6, s6 = _pair(M02, M12, M22, hint[4], 1.0)
    q7 = np.arctan2(c5 * M10 - s5 * M00, c6 * (c5 * M00 + s5 * M10) - s6 * M20)
    base = (q1, q2, q3, q4, q5, q6, q7)
    if any_reach or sew_bad.any():
        bad = status != 0
        for qj in base:
            qj[bad] = 0.0
    return status, base


def pair_values(
    base: tuple[np.ndarray, ...], hint: np.ndarray, ik: IKSetup
) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Per joint j and flip bit: 14 values (each (N,)) as the in-limit 2*pi representative
    nearest q_ref, and 14 weighted squared distances to q_ref (inf outside the limits)."""
    vals, costs = [], []
    for j, a in enumerate(base):
        flip = -a if j % 2 == 1 else np.where(a > 0.0, a - _PI, a + _PI)
        r = hint[j]
        lo, hi, w = ik.q_lo[j], ik.q_hi[j], ik.weights[j]
        for v in (a, flip):
            if ik.narrow:
                ok = (v >= lo) & (v <= hi)
            else:
                v = r + (np.remainder(v - r + _PI, _TWO_PI) - _PI)
                ok = (v >= lo) & (v <= hi)
                v2 = np.where(v > r, v - _TWO_PI, v + _TWO_PI)
                ok2 = (v2 >= lo) & (v2 <= hi)
                v = np.where(~ok & ok2, v2, v)
                ok |= ok2
            d = v - r
            c = d * d if w == 1.0 else w * d * d
            c[~ok] = np.inf
            vals.append(v)
            costs.append(c)
    return vals, costs


def solve_batch(
    ik: IKSetup,
    X_BT: np.ndarray,
    psi: np.ndarray,
    q_ref: np.ndarray | None,
    validate: bool,
) -> IKBatch:
    """Implementation of SewIK.ik_batch."""
    C = _components(X_BT, validate)
    n = C.shape[1]
    ps = np.asarray(psi, dtype=np.float64)
    if validate:
        if ps.shape != (n,):
            raise ValueError(f"psi: expected shape ({n},), got {ps.shape}")
        if not np.isfinite(ps).all():
            raise ValueError("psi: contains NaN or inf")
    if q_ref is None:
        qr = np.zeros((n, 7))
    else:
        qr = np.asarray(q_ref, dtype=np.float64)
        if validate:
            if qr.shape != (n, 7):
                raise ValueError(f"q_ref: expected shape ({n}, 7), got {qr.shape}")
            if not np.isfinite(qr).all():
                raise ValueError("q_ref: contains NaN or inf")
    H = np.ascontiguousarray(qr.T)  # (7, N)
    if ik.narrow and (np.abs(H) > _PI).any():
        H = np.where(np.abs(H) > _PI, np.remainder(H + _PI, _TWO_PI) - _PI, H)
    status, base = solve_base_batch(ik, C, ps, H)
    V, K = pair_values(base, H, ik)
    # Factored branch search, as SewIK.select: i4 couples the shoulder (i2) and wrist (i6).
    A0, A1 = K[0] + K[2], K[1] + K[3]  # q1, q2 by i2
    D0, D1 = K[10] + K[12], K[11] + K[13]  # q6, q7 by i6
    x0, x1 = A0 + K[4], A1 + K[5]  # i4 = 0: q3 bit = i2
    y0, y1 = K[8] + D0, K[9] + D1  # i4 = 0: q5 bit = i6
    u0, u1 = A0 + K[5], A1 + K[4]  # i4 = 1: q3 bit = 1 - i2
    v0, v1 = K[9] + D0, K[8] + D1  # i4 = 1: q5 bit = 1 - i6
    t0 = np.minimum(x0, x1) + K[6] + np.minimum(y0, y1)
    t1 = np.minimum(u0, u1) + K[7] + np.minimum(v0, v1)
    i4 = t1 < t0
    i2 = np.where(i4, u1 < u0, x1 < x0)
    i6 = np.where(i4, v1 < v0, y1 < y0)
    b3 = i2 ^ i4
    b5 = i4 ^ i6
    q = np.empty((n, 7))
    for j, bit in enumerate((i2, i2, b3, i4, b5, i6, i6)):
        q[:, j] = np.where(bit, V[2 * j + 1], V[2 * j])
    best = np.minimum(t0, t1)
    no_limit = (status == 0) & np.isinf(best)
    if no_limit.any():
        status[no_limit] = IKStatus.JOINT_LIMIT
    branch = 4 * i2.astype(np.int64) + 2 * i4 + i6
    bad = status != 0
    if bad.any():
        q[bad] = qr[bad]
        branch[bad] = -1
    return IKBatch(status=status, q=q, branch=branch, _values=(V, K, bad))
