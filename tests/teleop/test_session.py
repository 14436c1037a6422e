"""The control API the GUI calls, checked against forward kinematics (ground truth)."""

from __future__ import annotations

import math

import numpy as np

from worker.robot.geometry import pose_error
from worker.robot.kinematics import X_LR, fk_chain, fk_world
from worker.robot.sew import psi

LEFT, RIGHT = 0, 1


def elbow(q7: np.ndarray) -> np.ndarray:
    return np.asarray(fk_chain(tuple(q7))[12:15])


def test_elbow_slider_moves_elbow_and_keeps_gripper(session):
    X0 = fk_world(session.q)[LEFT]
    e0 = elbow(session.q[:7])
    psi0 = psi(session.q[:7])
    session.set_psi(LEFT, psi0 + 0.5)
    worst = 0.0
    for _ in range(80):  # psi walks at 1 rad/s: 0.5 rad in 50 ticks
        session.step()
        p, r = pose_error(X0, fk_world(session.q)[LEFT])
        worst = max(worst, p)
        assert r < 1e-9
    assert worst <= 1e-9
    assert math.isclose(psi(session.q[:7]), psi0 + 0.5, abs_tol=1e-9)
    assert np.linalg.norm(elbow(session.q[:7]) - e0) > 0.05
    assert session.status().ok


def test_lock_then_move_control_arm_subordinate_follows(session):
    session.set_lock(True, LEFT)
    session.step()
    assert session.status().locked
    latch = X_LR(session.q)
    Xr0 = fk_world(session.q)[RIGHT]
    X = session.intent_pose(LEFT)
    X[:3, 3] += [0.03, 0.04, 0.08]
    assert session.set_target(LEFT, X)
    assert not session.set_target(RIGHT, np.eye(4))  # the subordinate's gizmo is frozen
    for _ in range(60):
        session.step()
        p, r = pose_error(latch, X_LR(session.q))
        assert p <= 1e-10 and r <= 1e-6
    Xl, Xr = fk_world(session.q)
    assert np.allclose(Xl[:3, 3], X[:3, 3], atol=1e-9)  # control arm reached its target
    assert np.linalg.norm(Xr[:3, 3] - Xr0[:3, 3]) > 0.09  # the subordinate followed
    st = session.status()
    assert st.ok and st.lock_error[0] <= 1e-10
    # the subordinate's elbow slider still works while locked
    e0 = elbow(session.q[7:])
    session.set_psi(RIGHT, psi(session.q[7:]) + 0.3)
    for _ in range(40):
        session.step()
        p, r = pose_error(latch, X_LR(session.q))
        assert p <= 1e-10 and r <= 1e-6
    assert np.linalg.norm(elbow(session.q[7:]) - e0) > 0.02


def test_unreachable_target_holds_and_reports(session):
    X = session.intent_pose(RIGHT)
    X[:3, 3] += [0.0, 1.5, 0.0]  # 1.5 m further out: past the 0.82 m shoulder-wrist limit
    session.set_target(RIGHT, X)
    q_prev = session.q.copy()
    held_q = None
    for _ in range(600):
        session.step()
        if not session.status().ok:
            held_q = session.q.copy()
            break
        q_prev = session.q.copy()
    st = session.status()
    assert held_q is not None and not st.ok
    assert st.arms[RIGHT].startswith("held: right arm out of reach")
    assert st.arms[LEFT] == "ok"
    assert np.array_equal(held_q, q_prev)  # held at the last valid configuration
    for _ in range(20):
        session.step()
        assert np.array_equal(session.q[7:], held_q[7:])
    # the reachable limit: shoulder-to-wrist distance of the held pose is at most 0.82 m
    f = fk_chain(tuple(session.q[7:]))
    from worker.robot.model import D_BS

    assert np.linalg.norm(np.asarray(f[15:18]) - [0, 0, D_BS]) <= 0.82 + 1e-9
    # bring the target back: the arm resumes
    session.set_target(RIGHT, fk_world(session.q)[RIGHT])
    session.step()
    assert session.status().ok


def test_gripper_and_box_reset(session, env):
    session.set_grip(LEFT, 1.0)
    for _ in range(30):
        session.step()
    assert env.command[14] == 1.0 and env.command[15] == 0.0
    q = session.q.copy()
    from worker.sim.scene import BoxPose2D

    b = session.reset_box(box=BoxPose2D(0.05, 0.6, 0.1))
    assert (b.x, b.y, b.theta) == (0.05, 0.6, 0.1)
    assert np.allclose(env.scene.box_pose()[:2], [0.05, 0.6], atol=1e-9)
    assert np.allclose(env.command[:14], q)  # the arms stay where they are
