"""Stereographic shoulder-elbow-wrist (SEW) angle psi of one arm (docs/specs/sew_ik.md §3).

psi is the signed angle about e_SW (shoulder -> wrist centre) from a reference direction
e_ref(e_SW) to the elbow offset direction e_E. The stereographic reference field

    k = (e_SW - e_t) x e_r,   g = k x e_SW,   e_ref = g / |g|

is defined for every shoulder-to-wrist direction except the single pole e_SW = e_t.

Choice for this task (both arms, each in its own base frame B): e_t = -Bz, e_r = +By.
The pole points straight down from the shoulder into link 1 and the pedestal/table: the
wrist centre would have to be directly below the shoulder, which within joint limits happens
only with the wrist below the table top, while every pick, carry and shelf pose is in front of
and above the base plane, tens of degrees from the pole (tests/robot/test_sew.py; figures in
docs/results.md, "Kinematics"). The conventional fixed-reference angle would instead be
singular on a whole line through the shoulder (arm straight up is inside the workspace).

Meaning of psi with these defaults (sew_ik.md §3.3): reaching along +Bx (toward the table, W's +y),
psi = +pi/2 is elbow up, 0 is elbow toward +By (W's -x), +-pi toward -By. A constant psi is
not "elbow up" everywhere. psi is undefined (nan) with a straight elbow.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from worker.robot import model
from worker.robot.geometry import as_vector

EPS_SEW = 1e-9  # |g| threshold: roughly the angle to the pole, rad
EPS_STRAIGHT = 1e-15  # |n| threshold: elbow straight, psi undefined


@dataclass(frozen=True)
class SewParams:
    """Pole e_t and reference e_r (unit, e_r perpendicular to e_t), in the arm's base frame."""

    e_t: tuple[float, float, float] = (0.0, 0.0, -1.0)
    e_r: tuple[float, float, float] = (0.0, 1.0, 0.0)

    def __post_init__(self) -> None:
        for name in ("e_t", "e_r"):
            v = as_vector(getattr(self, name), 3, name)
            if abs(float(np.linalg.norm(v)) - 1.0) > 1e-12:
                raise ValueError(f"{name}: must be a unit vector")
            object.__setattr__(self, name, tuple(float(x) for x in v))
        if abs(sum(a * b for a, b in zip(self.e_t, self.e_r, strict=True))) > 1e-12:
            raise ValueError("e_r: must be perpendicular to e_t")


DEFAULT_SEW = SewParams()


def e_ref_floats(
    ux: float, uy: float, uz: float, p: SewParams = DEFAULT_SEW
) -> tuple[float, float, float, float]:
    """Stereographic reference (e_ref, |g|) for a unit direction e_SW = (ux, uy, uz)."""
    tx, ty, tz = p.e_t
    rx, ry, rz = p.e_r
    dx, dy, dz = ux - tx, uy - ty, uz - tz
    kx, ky, kz = dy * rz - dz * ry, dz * rx - dx * rz, dx * ry - dy * rx
    gx, gy, gz = ky * uz - kz * uy, kz * ux - kx * uz, kx * uy - ky * ux
    gn = math.sqrt(gx * gx + gy * gy + gz * gz)
    if gn < EPS_SEW:
        return 0.0, 0.0, 0.0, gn
    return gx / gn, gy / gn, gz / gn, gn


def psi_from_points(
    p_BS: Sequence[float], p_BE: Sequence[float], p_BWc: Sequence[float],
    p: SewParams = DEFAULT_SEW,
) -> float:  # fmt: skip
    """psi from shoulder, elbow and wrist-centre positions (base frame); nan where undefined."""
    sx, sy, sz = p_BS
    wx, wy, wz = p_BWc[0] - sx, p_BWc[1] - sy, p_BWc[2] - sz
    L = math.sqrt(wx * wx + wy * wy + wz * wz)
    if L == 0.0:
        return math.nan
    ux, uy, uz = wx / L, wy / L, wz / L
    ex, ey, ez = p_BE[0] - sx, p_BE[1] - sy, p_BE[2] - sz
    d = ex * ux + ey * uy + ez * uz
    nx, ny, nz = ex - d * ux, ey - d * uy, ez - d * uz
    if math.sqrt(nx * nx + ny * ny + nz * nz) < EPS_STRAIGHT:
        return math.nan
    rx, ry, rz, gn = e_ref_floats(ux, uy, uz, p)
    if gn < EPS_SEW:
        return math.nan
    # psi = atan2(e_SW . (e_ref x n), e_ref . n); |n| scales both arguments alike.
    cx, cy, cz = ry * nz - rz * ny, rz * nx - rx * nz, rx * ny - ry * nx
    return math.atan2(ux * cx + uy * cy + uz * cz, rx * nx + ry * ny + rz * nz)


def psi(q7: object, p: SewParams = DEFAULT_SEW) -> float:
    """Stereographic SEW angle of one arm at q7 (rad, in (-pi, pi]); nan where undefined."""
    from worker.robot.kinematics import fk_chain

    q = as_vector(q7, 7, "q7")
    f = fk_chain(q.tolist())
    return psi_from_points((0.0, 0.0, model.D_BS), f[12:15], f[15:18], p)


def psi_batch(p_BE: np.ndarray, p_BWc: np.ndarray, p: SewParams = DEFAULT_SEW) -> np.ndarray:
    """psi (...,) from elbow and wrist-centre positions (..., 3) in B; nan where undefined."""
    S = np.array([0.0, 0.0, model.D_BS])
    w = np.asarray(p_BWc, dtype=np.float64) - S
    e = np.asarray(p_BE, dtype=np.float64) - S
    L = np.linalg.norm(w, axis=-1, keepdims=True)
    u = w / np.where(L == 0.0, 1.0, L)
    n = e - np.sum(e * u, axis=-1, keepdims=True) * u
    g = np.cross(np.cross(u - np.array(p.e_t), np.array(p.e_r)), u)
    gn = np.linalg.norm(g, axis=-1, keepdims=True)
    r = g / np.where(gn < EPS_SEW, 1.0, gn)
    out = np.arctan2(np.sum(u * np.cross(r, n), axis=-1), np.sum(r * n, axis=-1))
    bad = (L[..., 0] == 0.0) | (np.linalg.norm(n, axis=-1) < EPS_STRAIGHT) | (gn[..., 0] < EPS_SEW)
    return np.where(bad, np.nan, out)


def psi_of_q_batch(q: np.ndarray, p: SewParams = DEFAULT_SEW) -> np.ndarray:
    """psi (...,) for configurations q (..., 7)."""
    from worker.robot.kinematics import fk_chain_batch

    f = fk_chain_batch(q)
    return psi_batch(f["p_BE"], f["p_BWc"], p)


def conventional_psi(q7: object, e_r: Sequence[float] = (0.0, 0.0, 1.0)) -> float:
    """Conventional SEW angle (fixed reference e_r projected), for comparison (sew_ik.md §3.2)."""
    from worker.robot.kinematics import fk_chain

    q = as_vector(q7, 7, "q7")
    f = fk_chain(q.tolist())
    S = np.array([0.0, 0.0, model.D_BS])
    u = np.array(f[15:18]) - S
    u /= np.linalg.norm(u)
    e = np.array(f[12:15]) - S
    n = e - (e @ u) * u
    er = np.asarray(e_r, dtype=np.float64)
    ref = er - (er @ u) * u
    if np.linalg.norm(ref) < EPS_SEW or np.linalg.norm(n) < EPS_STRAIGHT:
        return math.nan
    ref /= np.linalg.norm(ref)
    return float(math.atan2(u @ np.cross(ref, n), ref @ n))
