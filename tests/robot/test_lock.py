"""Transform lock: random walks with infeasible pushes, hold policies, psi_s, re-entry."""

from __future__ import annotations

import math
from collections import Counter

import numpy as np
import pytest

from worker.robot import geometry, model
from worker.robot.ik import IKStatus, SewIK
from worker.robot.lock import LockConfig, TransformLock

R_DOWN = np.diag([1.0, -1.0, -1.0])  # gripper z pointing down, in W


def _grasp_q14() -> np.ndarray:
    """Both grippers top-down at the ends of a 0.35 m span, 0.6 m in front of the bases."""
    ik = SewIK()
    q = []
    for arm, x, psi in ((model.LEFT, -0.175, 0.5), (model.RIGHT, 0.175, 0.8)):
        X_WG = geometry.make_transform(R_DOWN, [x, 0.6, 0.2])
        res = ik.ik_nearest(geometry.inverse(model.X_WB[arm]) @ X_WG, psi, np.zeros(7))
        assert res.ok
        q.append(res.q)
    return np.concatenate(q)


def _relative_error_pin(pin_model, q14: np.ndarray, X_CS: np.ndarray, control: int):
    """Lock error evaluated independently with pinocchio FK (commanded q, double precision)."""
    X_l, X_r = pin_model.fk(q14)
    X_c, X_s = (X_l, X_r) if control == model.LEFT else (X_r, X_l)
    return geometry.pose_error(X_CS, geometry.inverse(X_c) @ X_s)


@pytest.mark.parametrize("control", [model.LEFT, model.RIGHT])
def test_random_walk_keeps_lock_and_holds_infeasible(pin_model, control):
    """1,000 steps; every 50th step shoves the target 0.6 m outward (out of reach)."""
    q14 = _grasp_q14()
    lock = TransformLock(control)
    lock.engage(q14)
    X_CS = lock.X_CS
    X_home = (model.X_WL0 if control == model.LEFT else model.X_WR0) @ SewIK().fk(
        q14[:7] if control == model.LEFT else q14[7:]
    )[0]
    psi_c = 0.5 if control == model.LEFT else 0.8
    rng = np.random.default_rng(20 + control)
    X = X_home.copy()
    counts = Counter()
    worst = [0.0, 0.0]
    q_prev = q14
    resumed_after_hold = 0
    was_held = False
    for k in range(1000):
        X = X.copy()
        X[:3, 3] += rng.normal(0.0, 0.001, 3) + 0.01 * (X_home[:3, 3] - X[:3, 3])
        X[:3, :3] = X[:3, :3] @ geometry.so3_exp(rng.normal(0.0, 0.003, 3))
        target = X
        infeasible = False
        if 25 <= k % 50 < 30:  # push far past reach for 5 steps
            target = X.copy()
            target[:3, 3] += [0.0, 0.6, 0.3]
            infeasible = True
        if 75 <= k % 100 < 78:  # rotate hard: a far branch, joint limits or a big jump
            target = X @ geometry.make_transform(geometry.so3_exp([0.0, 2.8, 0.0]), [0, 0, 0])
            infeasible = True
        step = lock.step(target, psi_c)
        counts[step.status.name] += 1
        counts["rate_limited"] += step.rate_limited
        if infeasible:  # held, or (re-entry) a rate-limited partial step: never the target
            assert step.held or step.rate_limited
        e_p, e_r = _relative_error_pin(pin_model, step.q14, X_CS, control)
        worst = [max(worst[0], e_p), max(worst[1], e_r)]
        if step.held:
            np.testing.assert_array_equal(step.q14, q_prev)  # hold both: nothing moves
            assert step.reason.startswith("held: ")
            was_held = True
        else:
            assert np.max(np.abs(step.q14 - q_prev)) <= lock.config.max_step
            resumed_after_hold += was_held
            was_held = False
            if not step.rate_limited:  # the control tool frame reached the operator's target
                X_c = pin_model.fk(step.q14)[control]
                e = geometry.pose_error(target, X_c)
                assert e[0] < 1e-10 and e[1] < 1e-9
        q_prev = step.q14
    print(
        f"\nlock walk (control={control}): {dict(counts)}, "
        f"worst {worst[0]:.1e} m {worst[1]:.1e} rad"
    )
    assert worst[0] <= 1e-10 and worst[1] <= 1e-6
    assert counts["OK"] > 500
    holds = sum(v for k, v in counts.items() if k not in ("OK", "rate_limited"))
    assert holds >= 10  # infeasible steps were held and reported
    assert resumed_after_hold >= 10  # the walk resumed after holds


def test_hold_subordinate_policy_breaks_lock_while_control_moves(pin_model):
    q14 = _grasp_q14()
    lock = TransformLock(model.LEFT, LockConfig(policy="hold_subordinate"))
    lock.engage(q14)
    X_CS = lock.X_CS
    X_l = pin_model.fk(q14)[0]
    # A control move that is fine for the left arm but pushes the right arm out of reach
    # (the box would have to swing far to the right).
    target = X_l @ geometry.make_transform(geometry.so3_exp([0.0, 0.0, -0.1]), [0, 0, 0])
    step = None
    for _ in range(30):
        step = lock.step(target, 0.5)
        target = target @ geometry.make_transform(geometry.so3_exp([0.0, 0.0, -0.1]), [0, 0, 0])
        if step.held:
            break
    assert step is not None and step.held and step.arm == "subordinate"
    assert np.max(np.abs(step.q14[:7] - q14[:7])) > 0  # the control arm moved
    e_p, _ = _relative_error_pin(pin_model, step.q14, X_CS, model.LEFT)
    assert e_p > 1e-6  # the constraint is broken, as docs/specs/sew_ik.md §7.3 warns
    # Default policy on the same sequence: never broken.
    lock2 = TransformLock(model.LEFT)
    lock2.engage(q14)
    target = X_l.copy()
    for _ in range(30):
        target = target @ geometry.make_transform(geometry.so3_exp([0.0, 0.0, -0.1]), [0, 0, 0])
        s2 = lock2.step(target, 0.5)
        assert _relative_error_pin(pin_model, s2.q14, X_CS, model.LEFT)[0] < 1e-10


def test_changing_psi_s_moves_subordinate_elbow_only(pin_model):
    q14 = _grasp_q14()
    lock = TransformLock(model.LEFT)
    lock.engage(q14)
    X_l = pin_model.fk(q14)[0]
    psi_s0 = lock.psi_s
    ik = SewIK()
    for k in range(1, 11):
        psi_s = psi_s0 + 0.02 * k
        step = lock.step(X_l, 0.5, psi_s)
        assert step.ok, step.reason
        np.testing.assert_allclose(step.q14[:7], q14[:7], atol=1e-12)  # control unchanged
        assert abs(ik.fk(step.q14[7:])[1] - psi_s) < 1e-9  # subordinate elbow at psi_s
        assert _relative_error_pin(pin_model, step.q14, lock.X_CS, model.LEFT)[0] < 1e-10
    assert abs(lock.psi_s - (psi_s0 + 0.2)) < 1e-12  # kept once accepted
    assert np.max(np.abs(step.q14[7:] - q14[7:])) > 1e-3


def test_reentry_rate_limited_in_task_space(pin_model):
    """After a hold the command walks from the held pose: no big joint jumps, lock exact."""
    q14 = _grasp_q14()
    cfg = LockConfig(dt=0.01, v_max=0.2, w_max=1.0, max_step=0.3)
    lock = TransformLock(model.LEFT, cfg)
    lock.engage(q14)
    X_l = pin_model.fk(q14)[0]
    far = X_l.copy()
    far[:3, 3] += [0.0, 0.8, 0.0]
    assert lock.step(far, 0.5).status == IKStatus.OUT_OF_REACH
    goal = X_l.copy()
    goal[:3, 3] += [0.12, -0.08, 0.1]  # feasible, 0.18 m away from the held pose
    steps = [lock.step(goal, 0.5) for _ in range(200)]
    assert all(s.ok for s in steps)
    assert steps[0].rate_limited and not steps[-1].rate_limited
    n_limited = sum(s.rate_limited for s in steps)
    dist = float(np.linalg.norm([0.12, -0.08, 0.1]))
    assert abs(n_limited - dist / (cfg.v_max * cfg.dt)) <= 1.0  # 0.18 m at 2 mm per step
    for a, b in zip(steps[:-1], steps[1:], strict=True):  # straight line, fixed step length
        d = np.linalg.norm(pin_model.fk(b.q14)[0][:3, 3] - pin_model.fk(a.q14)[0][:3, 3])
        assert d <= cfg.v_max * cfg.dt + 1e-12
    X_c = pin_model.fk(steps[-1].q14)[0]
    assert geometry.pose_error(goal, X_c)[0] < 1e-10
    for s in steps:
        assert _relative_error_pin(pin_model, s.q14, lock.X_CS, model.LEFT)[0] < 1e-10


def test_lock_lifecycle_and_bad_inputs():
    q14 = _grasp_q14()
    lock = TransformLock(model.RIGHT)
    X = np.eye(4)
    with pytest.raises(RuntimeError):
        lock.step(X, 0.0)
    with pytest.raises(ValueError, match="q14"):
        lock.engage(np.zeros(13))
    with pytest.raises(ValueError, match="q14"):
        lock.engage(np.full(14, math.nan))
    lock.engage(q14)
    assert lock.engaged
    X_r = model.X_WR0 @ SewIK().fk(q14[7:])[0]
    bad = X_r.copy()
    bad[0, 0] = math.nan
    with pytest.raises(ValueError, match="X_WGc_target"):
        lock.step(bad, 0.0)
    with pytest.raises(ValueError, match="X_WGc_target"):
        lock.step(X_r[:3], 0.0)
    with pytest.raises(ValueError, match="psi_c"):
        lock.step(X_r, math.nan)
    with pytest.raises(ValueError, match="q14_current"):
        lock.step(X_r, 0.8, None, np.zeros(3))
    with pytest.raises(ValueError, match="control_arm"):
        TransformLock(2)
    with pytest.raises(ValueError, match="policy"):
        LockConfig(policy="hold_none")
    lock.release()
    assert not lock.engaged


def test_lock_choose_control_arm_and_external_reference(pin_model):
    """lock(control_arm, q14) picks the arm; q14_current overrides the internal reference."""
    q14 = _grasp_q14()
    lock = TransformLock(model.LEFT)
    lock.lock(model.RIGHT, q14)
    assert lock.control_arm == model.RIGHT
    X_l, X_r = pin_model.fk(q14)
    np.testing.assert_allclose(lock.X_CS, geometry.inverse(X_r) @ X_l, atol=1e-14)
    target = X_r.copy()
    target[:3, 3] += [0.0, 0.0, 0.01]
    step = lock.step(target, 0.8, None, q14)
    assert step.ok
    X_l2, X_r2 = pin_model.fk(step.q14)
    assert geometry.pose_error(target, X_r2)[0] < 1e-10
    assert geometry.pose_error(lock.X_CS, geometry.inverse(X_r2) @ X_l2)[0] < 1e-10


def test_large_psi_s_change_held_then_rate_limited(pin_model):
    """A 0.5 rad psi_s jump moves joints too far in one tick: held, then walked in psi.

    (Beyond psi_s ~ 1.55 the subordinate's q3 reaches its 170 deg limit and the nearest branch
    jumps: a larger goal is held there with JUMP_TOO_LARGE, correctly.)"""
    q14 = _grasp_q14()
    lock = TransformLock(model.LEFT, LockConfig(max_step=0.1, psi_rate=1.0, dt=0.01))
    lock.engage(q14)
    X_l = pin_model.fk(q14)[0]
    psi_goal = lock.psi_s + 0.5
    first = lock.step(X_l, 0.5, psi_goal)
    assert first.status == IKStatus.JUMP_TOO_LARGE and first.arm == "subordinate"
    steps = [lock.step(X_l, 0.5, psi_goal) for _ in range(100)]
    assert all(s.ok for s in steps)
    assert sum(s.rate_limited for s in steps) in (49, 50, 51)  # 0.5 rad at 0.01 rad/step
    assert abs(lock.psi_s - psi_goal) < 1e-12
    assert abs(SewIK().fk(steps[-1].q14[7:])[1] - psi_goal) < 1e-9
    for s in steps:
        assert _relative_error_pin(pin_model, s.q14, lock.X_CS, model.LEFT)[0] < 1e-10
