"""Example 01: analytic SEW IK for one arm, then a transform-locked bimanual move.

Run: .venv/bin/python examples/01_ik.py
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from worker.robot import geometry, model  # noqa: E402
from worker.robot.ik import SewIK  # noqa: E402
from worker.robot.kinematics import X_LR, fk_world  # noqa: E402
from worker.robot.lock import TransformLock  # noqa: E402


def main() -> None:
    ik = SewIK()  # tool frame G: grasp centre, 0.16 m beyond link_7 along its z

    # 1. One arm: a top-down grasp 0.6 m in front of the left base, elbow angle psi = 0.5 rad.
    X_WG = geometry.make_transform(np.diag([1.0, -1.0, -1.0]), [-0.175, 0.6, 0.2])
    X_BG = geometry.inverse(model.X_WL0) @ X_WG  # IK works in the arm's base frame
    sols = ik.ik_all(X_BG, 0.5)
    print(f"ik_all: {sols.status.name}, {sols.feasible.sum()} of 8 branches within limits")
    res = ik.ik_nearest(X_BG, 0.5, np.zeros(7))
    print(f"nearest to q=0: branch {res.branch}, q = {np.round(res.q, 4)}")
    X_check, psi = ik.fk(res.q)
    e_p, e_r = geometry.pose_error(X_BG, X_check)
    print(f"FK check: {e_p:.1e} m, {e_r:.1e} rad, psi = {psi:.12f}")

    # Infeasible targets give a status, never an exception or NaN.
    far = geometry.make_transform(np.eye(3), [1.5, 0.0, 0.5])
    print(f"far target: {ik.ik_nearest(far, 0.5, res.q).reason}")

    # 2. Both arms hold a box; lock the relative pose and drive the left (control) arm.
    q_r = ik.ik_nearest(
        geometry.inverse(model.X_WR0)
        @ geometry.make_transform(np.diag([1.0, -1.0, -1.0]), [0.175, 0.6, 0.2]),
        0.8,
        np.zeros(7),
    ).q
    q14 = np.concatenate([res.q, q_r])
    lock = TransformLock(model.LEFT)
    lock.engage(q14)
    X_WGl0 = fk_world(q14)[0]
    for k in range(1, 101):
        X_cmd = X_WGl0.copy()
        X_cmd[:3, 3] += [0.0, 0.0, 0.001 * k]  # lift 10 cm
        X_cmd[:3, :3] = X_cmd[:3, :3] @ geometry.so3_exp([0.0, 0.0, 0.003 * k])
        step = lock.step(X_cmd, 0.5)
        if not step.ok:
            print(f"step {k}: {step.reason}")
    e = geometry.pose_error(lock.X_CS, X_LR(step.q14))
    print(
        f"after lifting 10 cm and turning {math.degrees(0.3):.0f} deg: {step.reason}, "
        f"lock error {e[0]:.1e} m / {e[1]:.1e} rad"
    )
    lock.release()


if __name__ == "__main__":
    main()
