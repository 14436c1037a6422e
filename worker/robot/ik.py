"""Analytic stereographic-SEW inverse kinematics of one iiwa 14 arm (docs/specs/sew_ik.md §5-6).

Given a tool pose X_BT in the arm's base frame and the SEW angle psi, the wrist centre
follows from the pose, the elbow from psi (a unique point on the psi half-plane), and the
joints from three z/y spherical pairs plus a residual for q7. The 8 branches are exact
pi-shift identities of one base solution, branch b = 4*i2 + 2*i4 + i6 with i_k = 1 where
q_k <= 0. Infeasible targets give a status, never an exception or NaN.

The scalar path works on plain floats (a numpy call costs microseconds); the batch path
(`ik_batch`) is the same mathematics on (N,) numpy arrays, no Python loop over targets.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from worker.robot import fastse3, model
from worker.robot.fastse3 import T12
from worker.robot.ik_batch import solve_batch
from worker.robot.ik_types import (  # re-exported
    BRANCH_BITS,
    EPS_AXIS,
    REACH_MIN,
    REACH_TOL,
    REASONS,
    IKBatch,
    IKResult,
    IKSolutions,
    IKStatus,
    ToolFrame,
    narrow_limits,
    reason,
)
from worker.robot.kinematics import fk_chain
from worker.robot.sew import DEFAULT_SEW, EPS_SEW, SewParams

POS_TOL = 1e-10  # m, FK acceptance check
ROT_TOL = 1e-9  # rad, FK acceptance check

_PI, _TWO_PI = math.pi, 2.0 * math.pi
_atan2, _hypot, _sqrt, _cos, _sin = math.atan2, math.hypot, math.sqrt, math.cos, math.sin
_rem = math.remainder
_D_BS, _D_SE, _D_EW = model.D_BS, model.D_SE, model.D_EW
_INF = math.inf


__all__ = [
    "BRANCH_BITS", "REASONS", "IKBatch", "IKResult", "IKSolutions", "IKStatus", "SewIK", "reason",
]  # fmt: skip


class SewIK:
    """Analytic IK of one arm for a tool frame T fixed on link_7 (default: grasp centre G).

    q_lo/q_hi may be wider than +-pi (continuous joints): nearest-branch selection then
    picks, per joint, the 2*pi representative closest to q_ref that lies within limits.
    """

    def __init__(
        self,
        X_7T: np.ndarray = model.X_7G,
        sew: SewParams = DEFAULT_SEW,
        q_lo: Sequence[float] = model.Q_LO,
        q_hi: Sequence[float] = model.Q_HI,
        weights: Sequence[float] | None = None,
        pos_tol: float = POS_TOL,
        rot_tol: float = ROT_TOL,
    ) -> None:
        self.T_7T: T12 = fastse3.transform_arg(X_7T, "X_7T")
        self.X_7T = fastse3.to_matrix(self.T_7T)
        self.sew = sew
        self.q_lo = tuple(float(v) for v in fastse3.vector_arg(q_lo, 7, "q_lo"))
        self.q_hi = tuple(float(v) for v in fastse3.vector_arg(q_hi, 7, "q_hi"))
        if any(lo > hi for lo, hi in zip(self.q_lo, self.q_hi, strict=True)):
            raise ValueError("q_lo: must be <= q_hi elementwise")
        w = (1.0,) * 7 if weights is None else fastse3.vector_arg(weights, 7, "weights")
        if any(x <= 0.0 for x in w):
            raise ValueError("weights: must be positive")
        self.weights = w
        self.pos_tol, self.rot_tol = float(pos_tol), float(rot_tol)
        self.tool = ToolFrame.from_T12(self.T_7T)
        self.narrow = narrow_limits(self.q_lo, self.q_hi)

    # ------------------------------------------------------------------ scalar core (floats)
    def solve_base(
        self, T: Sequence[float], psi: float, hint: Sequence[float] | None = None
    ) -> tuple[IKStatus, tuple[float, ...]]:
        """Base branch (q2, q4, q6 >= 0) for target X_BT as a 12-tuple; no validation."""
        r0, r1, r2, px, r3, r4, r5, py, r6, r7, r8, pz = T
        if self.tool.rotated:
            a = self.tool.R_T7
            r0, r1, r2, r3, r4, r5, r6, r7, r8 = (
                r0 * a[0] + r1 * a[3] + r2 * a[6], r0 * a[1] + r1 * a[4] + r2 * a[7],
                r0 * a[2] + r1 * a[5] + r2 * a[8], r3 * a[0] + r4 * a[3] + r5 * a[6],
                r3 * a[1] + r4 * a[4] + r5 * a[7], r3 * a[2] + r4 * a[5] + r5 * a[8],
                r6 * a[0] + r7 * a[3] + r8 * a[6], r6 * a[1] + r7 * a[4] + r8 * a[7],
                r6 * a[2] + r7 * a[5] + r8 * a[8],
            )  # fmt: skip
        tx, ty, tz = self.tool.p_WcT
        # Step 1: wrist centre relative to the shoulder, and reach.
        wx = px - (r0 * tx + r1 * ty + r2 * tz)
        wy = py - (r3 * tx + r4 * ty + r5 * tz)
        wz = pz - (r6 * tx + r7 * ty + r8 * tz) - _D_BS
        L2 = wx * wx + wy * wy + wz * wz
        L = _sqrt(L2)
        if L > _D_SE + _D_EW + REACH_TOL or L < REACH_MIN - REACH_TOL:
            return IKStatus.OUT_OF_REACH, ()
        ux, uy, uz = wx / L, wy / L, wz / L
        # Step 2: stereographic reference e_ref = normalize(((u - e_t) x e_r) x u).
        etx, ety, etz = self.sew.e_t
        erx, ery, erz = self.sew.e_r
        dx, dy, dz = ux - etx, uy - ety, uz - etz
        kx, ky, kz = dy * erz - dz * ery, dz * erx - dx * erz, dx * ery - dy * erx
        gx, gy, gz = ky * uz - kz * uy, kz * ux - kx * uz, kx * uy - ky * ux
        gn = _sqrt(gx * gx + gy * gy + gz * gz)
        if gn < EPS_SEW:
            return IKStatus.SEW_SINGULAR, ()
        gx, gy, gz = gx / gn, gy / gn, gz / gn
        # Step 3: elbow on the psi half-plane.
        cp, sp = _cos(psi), _sin(psi)
        ex = cp * gx + sp * (uy * gz - uz * gy)
        ey = cp * gy + sp * (uz * gx - ux * gz)
        ez = cp * gz + sp * (ux * gy - uy * gx)
        ca = (_D_SE * _D_SE + L2 - _D_EW * _D_EW) / (2.0 * _D_SE * L)
        ca = 1.0 if ca > 1.0 else (-1.0 if ca < -1.0 else ca)
        sa = _sqrt(1.0 - ca * ca)
        sx, sy, sz = ca * ux + sa * ex, ca * uy + sa * ey, ca * uz + sa * ez  # u_SE
        fx = (wx - _D_SE * sx) / _D_EW  # u_EW
        fy = (wy - _D_SE * sy) / _D_EW
        fz = (wz - _D_SE * sz) / _D_EW
        # Step 4: shoulder pair Rz(q1) Ry(q2) z = u_SE.
        rho = _hypot(sx, sy)
        if rho >= EPS_AXIS:
            q1 = _atan2(sy, sx)
            c1, s1 = sx / rho, sy / rho
            q2 = _atan2(rho, sz)
            n = _hypot(rho, sz)
            c2, s2 = sz / n, rho / n
        else:
            q1 = _rem(hint[0], _TWO_PI) if hint is not None else 0.0
            c1, s1 = _cos(q1), _sin(q1)
            q2 = _atan2(c1 * sx + s1 * sy, sz)
            c2, s2 = _cos(q2), _sin(q2)
        # Step 5: elbow pair, v = R_B2^T u_EW = Rz(q3) Ry(-q4) z.
        a00, a01, a02 = c1 * c2, -s1, c1 * s2
        a10, a11, a12 = s1 * c2, c1, s1 * s2
        vx = a00 * fx + a10 * fy - s2 * fz
        vy = a01 * fx + a11 * fy
        vz = a02 * fx + a12 * fy + c2 * fz
        rho4 = _hypot(vx, vy)
        if rho4 >= EPS_AXIS:
            q3 = _atan2(-vy, -vx)
            c3, s3 = -vx / rho4, -vy / rho4
            q4 = _atan2(rho4, vz)
            n = _hypot(rho4, vz)
            c4, s4 = vz / n, rho4 / n
        else:
            q3 = _rem(hint[2], _TWO_PI) if hint is not None else 0.0
            c3, s3 = _cos(q3), _sin(q3)
            q4 = _atan2(-(c3 * vx + s3 * vy), vz)
            c4, s4 = _cos(q4), _sin(q4)
        # R_B4 = R_B2 Rz(q3) Ry(-q4)
        m0, m1, m2, m3 = c3 * c4, s3 * c4, c3 * s4, s3 * s4
        b00 = a00 * m0 + a01 * m1 + a02 * s4
        b10 = a10 * m0 + a11 * m1 + a12 * s4
        b20 = -s2 * m0 + c2 * s4
        b01 = a01 * c3 - a00 * s3
        b11 = a11 * c3 - a10 * s3
        b21 = s2 * s3
        b02 = a02 * c4 - a00 * m2 - a01 * m3
        b12 = a12 * c4 - a10 * m2 - a11 * m3
        b22 = c2 * c4 + s2 * m2
        # Step 6: wrist, M = R_B4^T R_B7 = Rz(q5) Ry(q6) Rz(q7); columns 0 and 2 suffice.
        M00 = b00 * r0 + b10 * r3 + b20 * r6
        M10 = b01 * r0 + b11 * r3 + b21 * r6
        M20 = b02 * r0 + b12 * r3 + b22 * r6
        M02 = b00 * r2 + b10 * r5 + b20 * r8
        M12 = b01 * r2 + b11 * r5 + b21 * r8
        M22 = b02 * r2 + b12 * r5 + b22 * r8
        rho6 = _hypot(M02, M12)
        if rho6 >= EPS_AXIS:
            q5 = _atan2(M12, M02)
            c5, s5 = M02 / rho6, M12 / rho6
            q6 = _atan2(rho6, M22)
            n = _hypot(rho6, M22)
            c6, s6 = M22 / n, rho6 / n
        else:
            q5 = _rem(hint[4], _TWO_PI) if hint is not None else 0.0
            c5, s5 = _cos(q5), _sin(q5)
            q6 = _atan2(c5 * M02 + s5 * M12, M22)
            c6, s6 = _cos(q6), _sin(q6)
        q7 = _atan2(c5 * M10 - s5 * M00, c6 * (c5 * M00 + s5 * M10) - s6 * M20)
        return IKStatus.OK, (q1, q2, q3, q4, q5, q6, q7)

    def select(
        self, base: Sequence[float], q_ref: Sequence[float]
    ) -> tuple[IKStatus, tuple[float, ...], int]:
        """Nearest in-limit branch to q_ref (weighted squared distance) from a base solution.

        Factored search (sew_ik.md §6.2): each joint has two candidate values; cost and limit test
        per value (14), then the 8 branches separate into i4 x (best i2) x (best i6).
        """
        a1, a2, a3, a4, a5, a6, a7 = base
        f1 = a1 - _PI if a1 > 0.0 else a1 + _PI
        f3 = a3 - _PI if a3 > 0.0 else a3 + _PI
        f5 = a5 - _PI if a5 > 0.0 else a5 + _PI
        f7 = a7 - _PI if a7 > 0.0 else a7 + _PI
        if not self.narrow:
            return self._select_wide((a1, f1, a2, -a2, a3, f3, a4, -a4, a5, f5, a6, -a6, a7, f7),
                                     q_ref)  # fmt: skip
        r1, r2, r3, r4, r5, r6, r7 = q_ref
        if not (-_PI <= r1 <= _PI and -_PI <= r3 <= _PI and -_PI <= r5 <= _PI
                and -_PI <= r7 <= _PI and -_PI <= r2 <= _PI and -_PI <= r4 <= _PI
                and -_PI <= r6 <= _PI):  # fmt: skip
            r1, r2, r3, r4, r5, r6, r7 = (_rem(r, _TWO_PI) for r in q_ref)
        (l1, l2, l3, l4, l5, l6, l7), (h1, h2, h3, h4, h5, h6, h7) = self.q_lo, self.q_hi
        w1, w2, w3, w4, w5, w6, w7 = self.weights
        # Cost of each joint value (inf outside the limits), the 14 tests of sew_ik.md §6.2.
        d = a1 - r1
        c10 = w1 * d * d if l1 <= a1 <= h1 else _INF
        d = f1 - r1
        c11 = w1 * d * d if l1 <= f1 <= h1 else _INF
        d = a2 - r2
        c20 = w2 * d * d if l2 <= a2 <= h2 else _INF
        d = a2 + r2
        c21 = w2 * d * d if l2 <= -a2 <= h2 else _INF
        d = a3 - r3
        c30 = w3 * d * d if l3 <= a3 <= h3 else _INF
        d = f3 - r3
        c31 = w3 * d * d if l3 <= f3 <= h3 else _INF
        d = a4 - r4
        c40 = w4 * d * d if l4 <= a4 <= h4 else _INF
        d = a4 + r4
        c41 = w4 * d * d if l4 <= -a4 <= h4 else _INF
        d = a5 - r5
        c50 = w5 * d * d if l5 <= a5 <= h5 else _INF
        d = f5 - r5
        c51 = w5 * d * d if l5 <= f5 <= h5 else _INF
        d = a6 - r6
        c60 = w6 * d * d if l6 <= a6 <= h6 else _INF
        d = a6 + r6
        c61 = w6 * d * d if l6 <= -a6 <= h6 else _INF
        d = a7 - r7
        c70 = w7 * d * d if l7 <= a7 <= h7 else _INF
        d = f7 - r7
        c71 = w7 * d * d if l7 <= f7 <= h7 else _INF
        A0, A1 = c10 + c20, c11 + c21  # shoulder by i2
        D0, D1 = c60 + c70, c61 + c71  # wrist by i6
        # i4 = 0: q3 bit = i2, q5 bit = i6
        x0, x1 = A0 + c30, A1 + c31
        y0, y1 = c50 + D0, c51 + D1
        t0 = (x0 if x0 <= x1 else x1) + c40 + (y0 if y0 <= y1 else y1)
        # i4 = 1: q3 bit = 1 - i2, q5 bit = 1 - i6
        u0, u1 = A0 + c31, A1 + c30
        v0, v1 = c51 + D0, c50 + D1
        t1 = (u0 if u0 <= u1 else u1) + c41 + (v0 if v0 <= v1 else v1)
        if t0 <= t1:
            if t0 == _INF:
                return IKStatus.JOINT_LIMIT, (), -1
            i2 = 0 if x0 <= x1 else 1
            i6 = 0 if y0 <= y1 else 1
            q = (
                a1 if i2 == 0 else f1, a2 if i2 == 0 else -a2, a3 if i2 == 0 else f3, a4,
                a5 if i6 == 0 else f5, a6 if i6 == 0 else -a6, a7 if i6 == 0 else f7,
            )  # fmt: skip
            return IKStatus.OK, q, 4 * i2 + i6
        if t1 == _INF:
            return IKStatus.JOINT_LIMIT, (), -1
        i2 = 0 if u0 <= u1 else 1
        i6 = 0 if v0 <= v1 else 1
        q = (
            a1 if i2 == 0 else f1, a2 if i2 == 0 else -a2, f3 if i2 == 0 else a3, -a4,
            f5 if i6 == 0 else a5, a6 if i6 == 0 else -a6, a7 if i6 == 0 else f7,
        )  # fmt: skip
        return IKStatus.OK, q, 4 * i2 + 2 + i6

    def _select_wide(
        self, vals14: Sequence[float], q_ref: Sequence[float]
    ) -> tuple[IKStatus, tuple[float, ...], int]:
        """select() for limits wider than +-pi: per joint, the in-limit 2*pi representative of
        each value nearest q_ref (continuity across the +-pi wrap)."""
        lo, hi, w = self.q_lo, self.q_hi, self.weights
        reps = []
        cost = []
        for j in range(7):
            r = q_ref[j]
            lj, hj, wj = lo[j], hi[j], w[j]
            pair_r = []
            pair_c = []
            for v in (vals14[2 * j], vals14[2 * j + 1]):
                rep = r + _rem(v - r, _TWO_PI)
                ok = lj <= rep <= hj
                if not ok:
                    rep = rep - _TWO_PI if rep > r else rep + _TWO_PI
                    ok = lj <= rep <= hj
                d = rep - r
                pair_r.append(rep)
                pair_c.append(wj * d * d if ok else _INF)
            reps.append(pair_r)
            cost.append(pair_c)
        c1, c2, c3, c4, c5, c6, c7 = cost
        A0, A1 = c1[0] + c2[0], c1[1] + c2[1]
        D0, D1 = c6[0] + c7[0], c6[1] + c7[1]
        best = _INF
        bi = (0, 0, 0)
        for i4 in (0, 1):
            # best i2 given i4: A[i2] + c3[i2 ^ i4]
            x0, x1 = A0 + c3[i4], A1 + c3[1 - i4]
            i2, cs = (0, x0) if x0 <= x1 else (1, x1)
            y0, y1 = c5[i4] + D0, c5[1 - i4] + D1
            i6, cw = (0, y0) if y0 <= y1 else (1, y1)
            tot = cs + c4[i4] + cw
            if tot < best:
                best, bi = tot, (i2, i4, i6)
        if best == _INF:
            return IKStatus.JOINT_LIMIT, (), -1
        i2, i4, i6 = bi
        q = (
            reps[0][i2], reps[1][i2], reps[2][i2 ^ i4], reps[3][i4],
            reps[4][i4 ^ i6], reps[5][i6], reps[6][i6],
        )  # fmt: skip
        return IKStatus.OK, q, 4 * i2 + 2 * i4 + i6

    def fk_error(self, q: Sequence[float], T: Sequence[float]) -> tuple[float, float]:
        """(position m, rotation rad) error of FK(q) against the target 12-tuple T."""
        return fastse3.pose_error(T, self.fk_floats(q))

    def fk_floats(self, q: Sequence[float]) -> T12:
        """X_BT as a 12-tuple."""
        f = fk_chain(q)
        if self.tool.rotated:
            return fastse3.compose(f[:12], self.T_7T)
        tx, ty, tz = self.T_7T[3], self.T_7T[7], self.T_7T[11]
        return (
            f[0], f[1], f[2], f[3] + f[0] * tx + f[1] * ty + f[2] * tz,
            f[4], f[5], f[6], f[7] + f[4] * tx + f[5] * ty + f[6] * tz,
            f[8], f[9], f[10], f[11] + f[8] * tx + f[9] * ty + f[10] * tz,
        )  # fmt: skip

    def nearest_floats(
        self,
        T: Sequence[float],
        psi: float,
        q_ref: Sequence[float],
        max_step: float | None = None,
        check: bool = True,
    ) -> tuple[IKStatus, tuple[float, ...], int, T12]:
        """Scalar hot path of ik_nearest on floats, no validation.

        Returns (status, q, branch, X_BT achieved by FK(q) as a 12-tuple); q and the pose are
        () on failure, and the pose is () when check is False.
        """
        st, base = self.solve_base(T, psi, q_ref)
        if st:
            return st, (), -1, ()
        st, q, b = self.select(base, q_ref)
        if st:
            return st, (), -1, ()
        if max_step is not None:
            for a, r in zip(q, q_ref, strict=True):
                d = a - r
                if (d > max_step or d < -max_step) and (
                    not self.narrow or -_PI <= r <= _PI or abs(_rem(d, _TWO_PI)) > max_step
                ):  # a narrow-limit q_ref outside [-pi, pi] is an unwrapped angle
                    return IKStatus.JUMP_TOO_LARGE, (), -1, ()
        if not check:
            return IKStatus.OK, q, b, ()
        T_fk = self.fk_floats(q)
        e_p, e_r = fastse3.pose_error(T, T_fk)
        if not (e_p <= self.pos_tol and e_r <= self.rot_tol):
            return IKStatus.FK_CHECK_FAILED, (), -1, ()
        return IKStatus.OK, q, b, T_fk

    # ------------------------------------------------------------------ public numpy API
    def fk(self, q7: object) -> tuple[np.ndarray, float]:
        """(X_BT (4, 4), psi) of configuration q7; psi is nan with a straight elbow."""
        from worker.robot.sew import psi_from_points

        q = fastse3.vector_arg(q7, 7, "q7")
        f = fk_chain(q)
        return fastse3.to_matrix(self.fk_floats(q)), psi_from_points(
            (0.0, 0.0, _D_BS), f[12:15], f[15:18], self.sew
        )

    def ik_all(self, X_BT: object, psi: float, q_hint: object | None = None) -> IKSolutions:
        """All 8 branches of the target (ordered by b = 4*i2 + 2*i4 + i6) and limit flags."""
        T = fastse3.transform_arg(X_BT, "X_BT")
        ps = fastse3.scalar_arg(psi, "psi")
        hint = None if q_hint is None else fastse3.vector_arg(q_hint, 7, "q_hint")
        st, base = self.solve_base(T, ps, hint)
        if st:
            return IKSolutions(st, np.zeros((8, 7)), np.zeros(8, dtype=bool))
        Q = self._branches(np.array(base)[None])[0]
        lo, hi = np.array(self.q_lo), np.array(self.q_hi)
        if not self.narrow:  # per joint: the 2*pi representative nearest the hint in limits
            h = np.zeros(7) if hint is None else np.array(hint)
            Q = h + np.remainder(Q - h + _PI, _TWO_PI) - _PI
            Q2 = np.where(h < Q, Q - _TWO_PI, Q + _TWO_PI)
            use2 = ~((lo <= Q) & (hi >= Q)) & (lo <= Q2) & (hi >= Q2)
            Q = np.where(use2, Q2, Q)
        feasible = np.all((lo <= Q) & (hi >= Q), axis=1)
        return IKSolutions(IKStatus.OK, Q, feasible)

    def ik_nearest(
        self,
        X_BT: object,
        psi: float,
        q_ref: object,
        max_step: float | None = None,
        check: bool = True,
    ) -> IKResult:
        """Feasible branch nearest to q_ref (also the hint at exact degeneracies).

        max_step: reject with JUMP_TOO_LARGE if any joint moves further (rad).
        check: verify FK(q) reproduces X_BT to pos_tol / rot_tol (FK_CHECK_FAILED otherwise).
        """
        T = fastse3.transform_arg(X_BT, "X_BT")
        ps = fastse3.scalar_arg(psi, "psi")
        qr = fastse3.vector_arg(q_ref, 7, "q_ref")
        ms = None if max_step is None else fastse3.scalar_arg(max_step, "max_step")
        st, q, b, _ = self.nearest_floats(T, ps, qr, ms, check)
        return IKResult(st, np.array(q if st == IKStatus.OK else qr), b)

    # ------------------------------------------------------------------ batch (numpy)
    @staticmethod
    def _branches(base: np.ndarray) -> np.ndarray:
        """(N, 7) base solutions -> (N, 8, 7) branches, wrapped to [-pi, pi]."""
        V = _pair_values(base)  # (N, 7, 2)
        idx = np.broadcast_to(BRANCH_BITS.T[None], (base.shape[0], 7, 8))
        return np.take_along_axis(V, idx, axis=2).transpose(0, 2, 1)

    def ik_batch(
        self,
        X_BT: np.ndarray,
        psi: np.ndarray,
        q_ref: np.ndarray | None = None,
        validate: bool = True,
    ) -> IKBatch:
        """Solve N targets at once: X_BT (N, 4, 4), psi (N,), q_ref (N, 7) or None (zeros).

        q_ref is both the nearest-branch reference and the hint at exact degeneracies.
        """
        return solve_batch(self, X_BT, psi, q_ref, validate)


def _pair_values(base: np.ndarray) -> np.ndarray:
    """(N, 7) -> (N, 7, 2): each joint's value on the base and on the flipped branch."""
    flip = np.where(base > 0.0, base - _PI, base + _PI)
    alt = flip.copy()
    alt[:, 1::2] = -base[:, 1::2]  # q2, q4, q6 change sign
    return np.stack([base, alt], axis=2)
