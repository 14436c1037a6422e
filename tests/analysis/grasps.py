"""Random two-handed box grasps of the study's task, solved by batched damped least squares.

Test and benchmark fixture (not library code): box poses from the evaluation distribution
(x ~ U[-0.1, 0.1), yaw ~ U[-pi/16, pi/16)) at a depth that docs/specs/scene.md records as reachable,
lifted to a random carry height; both tool frames top-down at the box ends. IK is Newton on
the project's FK (worker.robot.kinematics), so configurations are checked against it.
"""

from __future__ import annotations

import numpy as np

from worker.analysis.constraint_manifold import arm_twists_and_derivatives
from worker.analysis.iiwa_chain import chain_from_kinematics
from worker.robot import kinematics
from worker.robot.model import Q_HI, X_WL0, X_WR0

HALF_SPAN = 0.2 - 0.025  # grasp centres 0.025 m in from the ends of a 0.40 m box
SEED_Q7 = np.array([0.0, 0.7, 0.0, -1.3, 0.0, 1.1, 0.0])


def _rot_z(theta):
    c, s = np.cos(theta), np.sin(theta)
    R = np.zeros(theta.shape + (3, 3))
    R[..., 0, 0], R[..., 0, 1], R[..., 1, 0], R[..., 1, 1], R[..., 2, 2] = c, -s, s, c, 1.0
    return R


def grasp_targets(rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
    """X_WGl*, X_WGr* (n, 4, 4): top-down grasps at both ends of a randomly placed box."""
    x = rng.uniform(-0.1, 0.1, n)
    y = rng.uniform(0.575, 0.625, n)
    z = rng.uniform(0.05, 0.35, n)
    yaw = rng.uniform(-np.pi / 16, np.pi / 16, n)
    R_WBox = _rot_z(yaw)
    R_down = np.diag([1.0, -1.0, -1.0])  # tool z pointing down, x along the box axis
    out = []
    for side in (-1.0, 1.0):
        X = np.tile(np.eye(4), (n, 1, 1))
        X[:, :3, :3] = R_WBox @ R_down
        X[:, :3, 3] = np.stack([x, y, z], 1) + side * HALF_SPAN * R_WBox[:, :, 0]
        out.append(X)
    return out[0], out[1]


def _so3_log(R):
    cos = np.clip((np.trace(R, axis1=-2, axis2=-1) - 1) / 2, -1, 1)
    th = np.arccos(cos)
    v = np.stack(
        [R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1]], -1
    )
    scale = np.where(th < 1e-8, 0.5, th / (2 * np.sin(np.maximum(th, 1e-8))))
    return scale[..., None] * v


def solve_arm(X_WB, X_WG_target, q_seed, iters: int = 60):
    """Damped Newton on the tool pose; returns q (n, 7) and the final pose error (n,)."""
    chain = chain_from_kinematics()
    q = q_seed.copy()
    for _ in range(iters):
        X = X_WB @ kinematics.fk_arm_batch(q)
        e_w = _so3_log(X_WG_target[:, :3, :3] @ np.swapaxes(X[:, :3, :3], 1, 2))
        e_p = X_WG_target[:, :3, 3] - X[:, :3, 3]
        xi, _ = arm_twists_and_derivatives(chain, X_WB, q)  # (n, 6, 7) twists at W's origin
        w_cols = np.swapaxes(xi[:, 3:], 1, 2)  # (n, 7, 3)
        v_point = xi[:, :3] + np.swapaxes(np.cross(w_cols, X[:, None, :3, 3]), 1, 2)
        Jg = np.concatenate([v_point, xi[:, 3:]], axis=1)
        e = np.concatenate([e_p, e_w], axis=1)
        JJt = Jg @ np.swapaxes(Jg, 1, 2) + 1e-6 * np.eye(6)
        q = q + (np.swapaxes(Jg, 1, 2) @ np.linalg.solve(JJt, e[..., None]))[..., 0]
    X = X_WB @ kinematics.fk_arm_batch(q)
    err = np.linalg.norm(X_WG_target[:, :3, 3] - X[:, :3, 3], axis=1) + np.linalg.norm(
        _so3_log(X_WG_target[:, :3, :3] @ np.swapaxes(X[:, :3, :3], 1, 2)), axis=1
    )
    return q, err


def grasp_configurations(n: int, seed: int = 0) -> np.ndarray:
    """n grasp configurations q (n, 14) within 0.95 of the joint limits, IK error < 1e-10."""
    rng = np.random.default_rng(seed)
    found: list[np.ndarray] = []
    while sum(len(f) for f in found) < n:
        m = 2 * n
        X_l, X_r = grasp_targets(rng, m)
        seeds = SEED_Q7 + rng.normal(scale=0.3, size=(2, m, 7))
        q_l, e_l = solve_arm(X_WL0, X_l, seeds[0])
        q_r, e_r = solve_arm(X_WR0, X_r, seeds[1])
        q = np.concatenate([q_l, q_r], axis=1)
        ok = (e_l < 1e-10) & (e_r < 1e-10) & np.all(np.abs(q) < 0.95 * np.tile(Q_HI, 2), axis=1)
        found.append(q[ok])
    return np.concatenate(found)[:n]
