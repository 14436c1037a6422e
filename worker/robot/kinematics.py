"""Forward kinematics of the bimanual iiwa 14: analytic (scalar floats, numpy batch) and pinocchio.

The analytic model is docs/specs/sew_ik.md §2.3 with full-precision constants; it matches
pinocchio on the URDF (pi patched to full precision) to ~1e-15. Per-tick code calls
`fk_chain`, which works on plain Python floats because small numpy arrays cost tens of
microseconds per call (sew_ik.md §9); the numpy wrappers are for everyone else.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from worker.robot import fastse3, model
from worker.robot.fastse3 import T12
from worker.robot.geometry import as_transform, as_vector, inverse, make_transform

_cos, _sin = math.cos, math.sin


def __getattr__(name: str) -> object:
    """Lazy re-export of BimanualPinocchio so that importing FK does not load pinocchio."""
    if name == "BimanualPinocchio":
        from worker.robot.pinocchio_model import BimanualPinocchio

        return BimanualPinocchio
    raise AttributeError(name)


_D_BS, _D_SE, _D_EW, _D_W7 = model.D_BS, model.D_SE, model.D_EW, model.D_W7


def fk_chain(q: Sequence[float]) -> tuple[float, ...]:
    """Analytic FK of one arm on floats, in its base frame B.

    Returns 18 floats: X_B7 as the row-major top 3x4 block (12, the fastse3 layout), then
    p_BE elbow (3) and p_BWc wrist centre (3).
    The shoulder is fixed at p_BS = (0, 0, D_BS).
    """
    q1, q2, q3, q4, q5, q6, q7 = q
    c1, s1, c2, s2 = _cos(q1), _sin(q1), _cos(q2), _sin(q2)
    c3, s3, c4, s4 = _cos(q3), _sin(q3), _cos(q4), _sin(q4)
    c5, s5, c6, s6 = _cos(q5), _sin(q5), _cos(q6), _sin(q6)
    c7, s7 = _cos(q7), _sin(q7)
    # R_B2 = Rz(q1) Ry(q2)
    a00, a01, a02 = c1 * c2, -s1, c1 * s2
    a10, a11, a12 = s1 * c2, c1, s1 * s2
    a20, a22 = -s2, c2
    # R_B4 = R_B2 Rz(q3) Ry(-q4)  (joint 4 turns about -y)
    m0, m1, m2, m3 = c3 * c4, s3 * c4, c3 * s4, s3 * s4
    b00 = a00 * m0 + a01 * m1 + a02 * s4
    b10 = a10 * m0 + a11 * m1 + a12 * s4
    b20 = a20 * m0 + a22 * s4
    b01 = a01 * c3 - a00 * s3
    b11 = a11 * c3 - a10 * s3
    b21 = -a20 * s3
    b02 = a02 * c4 - a00 * m2 - a01 * m3
    b12 = a12 * c4 - a10 * m2 - a11 * m3
    b22 = a22 * c4 - a20 * m2
    # Wrist Rz(q5) Ry(q6) Rz(q7)
    c6c7, c6s7 = c6 * c7, c6 * s7
    w00, w01, w02 = c5 * c6c7 - s5 * s7, -c5 * c6s7 - s5 * c7, c5 * s6
    w10, w11, w12 = s5 * c6c7 + c5 * s7, c5 * c7 - s5 * c6s7, s5 * s6
    w20, w21, w22 = -s6 * c7, s6 * s7, c6
    r00 = b00 * w00 + b01 * w10 + b02 * w20
    r01 = b00 * w01 + b01 * w11 + b02 * w21
    r02 = b00 * w02 + b01 * w12 + b02 * w22
    r10 = b10 * w00 + b11 * w10 + b12 * w20
    r11 = b10 * w01 + b11 * w11 + b12 * w21
    r12 = b10 * w02 + b11 * w12 + b12 * w22
    r20 = b20 * w00 + b21 * w10 + b22 * w20
    r21 = b20 * w01 + b21 * w11 + b22 * w21
    r22 = b20 * w02 + b21 * w12 + b22 * w22
    ex, ey, ez = _D_SE * a02, _D_SE * a12, _D_BS + _D_SE * a22
    wx, wy, wz = ex + _D_EW * b02, ey + _D_EW * b12, ez + _D_EW * b22
    return (
        r00, r01, r02, wx + _D_W7 * r02,
        r10, r11, r12, wy + _D_W7 * r12,
        r20, r21, r22, wz + _D_W7 * r22,
        ex, ey, ez, wx, wy, wz,
    )  # fmt: skip


def fk_tool(q: Sequence[float], T_7T: Sequence[float] = fastse3.from_matrix(model.X_7G)) -> T12:
    """X_BT as a 12-tuple (fastse3 layout) for a tool frame T_7T on link_7 (default G)."""
    return fastse3.compose(fk_chain(q)[:12], T_7T)


def fk_arm(q7: object, X_7T: np.ndarray = model.X_7G) -> np.ndarray:
    """X_BT (4, 4) of one arm's tool frame (default: grasp centre G) in its base frame."""
    q = as_vector(q7, 7, "q7")
    X_B7 = np.eye(4)
    X_B7[:3] = np.reshape(fk_chain(q.tolist())[:12], (3, 4))
    return X_B7 @ X_7T


def fk_world(q14: object) -> tuple[np.ndarray, np.ndarray]:
    """(X_WGl, X_WGr): both grasp-centre frames in the task frame W."""
    q = as_vector(q14, 14, "q14")
    return model.X_WL0 @ fk_arm(q[:7]), model.X_WR0 @ fk_arm(q[7:])


def X_LR(q14: object) -> np.ndarray:
    """Pose of the right grasp frame in the left one: X_WGl^-1 X_WGr (the task's constraint)."""
    X_WGl, X_WGr = fk_world(q14)
    return inverse(X_WGl) @ X_WGr


# ----------------------------------------------------------------------------- numpy batch
def fk_chain_batch(q: np.ndarray) -> dict[str, np.ndarray]:
    """Vectorised analytic FK for q (..., 7).

    Returns a dict of R_B7 (..., 3, 3) and p_B7, p_BE, p_BWc (..., 3).
    """
    q = np.asarray(q, dtype=np.float64)
    c, s = np.cos(q), np.sin(q)
    c1, c2, c3, c4, c5, c6, c7 = np.moveaxis(c, -1, 0)
    s1, s2, s3, s4, s5, s6, s7 = np.moveaxis(s, -1, 0)
    z = np.zeros_like(c1)
    R_B2 = np.stack([c1 * c2, -s1, c1 * s2, s1 * c2, c1, s1 * s2, -s2, z, c2], -1)
    R_24 = np.stack([c3 * c4, -s3, -c3 * s4, s3 * c4, c3, -s3 * s4, s4, z, c4], -1)
    R_47 = np.stack(
        [c5 * c6 * c7 - s5 * s7, -c5 * c6 * s7 - s5 * c7, c5 * s6,
         s5 * c6 * c7 + c5 * s7, c5 * c7 - s5 * c6 * s7, s5 * s6,
         -s6 * c7, s6 * s7, c6], -1,
    )  # fmt: skip
    shape = q.shape[:-1] + (3, 3)
    R_B2, R_24, R_47 = R_B2.reshape(shape), R_24.reshape(shape), R_47.reshape(shape)
    R_B4 = R_B2 @ R_24
    R_B7 = R_B4 @ R_47
    p_BE = _D_SE * R_B2[..., :, 2]
    p_BE[..., 2] += _D_BS
    p_BWc = p_BE + _D_EW * R_B4[..., :, 2]
    p_B7 = p_BWc + _D_W7 * R_B7[..., :, 2]
    return {"R_B7": R_B7, "p_B7": p_B7, "p_BE": p_BE, "p_BWc": p_BWc}


def fk_arm_batch(q: np.ndarray, X_7T: np.ndarray = model.X_7G) -> np.ndarray:
    """X_BT (..., 4, 4) for q (..., 7)."""
    f = fk_chain_batch(q)
    return make_transform(f["R_B7"], f["p_B7"]) @ X_7T


def fk_world_batch(q14: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(X_WGl, X_WGr), each (..., 4, 4), for q14 (..., 14)."""
    q14 = np.asarray(q14, dtype=np.float64)
    return model.X_WL0 @ fk_arm_batch(q14[..., :7]), model.X_WR0 @ fk_arm_batch(q14[..., 7:])


def X_LR_batch(q14: np.ndarray) -> np.ndarray:
    """X_LR (..., 4, 4) for q14 (..., 14)."""
    X_WGl, X_WGr = fk_world_batch(q14)
    return inverse(X_WGl) @ X_WGr


# ----------------------------------------------------------------------------- URDF link frames
# Joint origins of kuka_iiwa/model.urdf with full-precision pi: (xyz, rpy) of joint i in link i-1.
_HP, _PI = math.pi / 2, math.pi
JOINT_ORIGINS: tuple[tuple[tuple[float, float, float], tuple[float, float, float]], ...] = (
    ((0.0, 0.0, 0.1575), (0.0, 0.0, 0.0)),
    ((0.0, 0.0, 0.2025), (_HP, 0.0, _PI)),
    ((0.0, 0.2045, 0.0), (_HP, 0.0, _PI)),
    ((0.0, 0.0, 0.2155), (_HP, 0.0, 0.0)),
    ((0.0, 0.1845, 0.0), (-_HP, _PI, 0.0)),
    ((0.0, 0.0, 0.2155), (_HP, 0.0, 0.0)),
    ((0.0, 0.081, 0.0), (-_HP, _PI, 0.0)),
)


def _rpy(r: float, p: float, y: float) -> np.ndarray:
    cr, sr, cp, sp, cy, sy = _cos(r), _sin(r), _cos(p), _sin(p), _cos(y), _sin(y)
    Rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    Ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    Rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return Rz @ Ry @ Rx


def link_frames(q7: object) -> np.ndarray:
    """X_BLi (8, 4, 4) for URDF links 0..7 by chaining the URDF joint origins (reference FK)."""
    q = as_vector(q7, 7, "q7")
    out = np.empty((8, 4, 4))
    X = np.eye(4)
    out[0] = X
    for i, ((xyz, rpy), qi) in enumerate(zip(JOINT_ORIGINS, q, strict=True)):
        J = make_transform(_rpy(*rpy) @ _rpy(0.0, 0.0, qi), np.array(xyz))
        X = X @ J
        out[i + 1] = X
    return out


def relative_pose(X_WA: np.ndarray, X_WB: np.ndarray) -> np.ndarray:
    """X_AB = X_WA^-1 X_WB with validation (for callers outside the hot path)."""
    return inverse(as_transform(X_WA, "X_WA")) @ as_transform(X_WB, "X_WB")
