"""Analytic SEW IK against FK ground truth (pinocchio), spec vectors, edge cases, bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tests.robot.conftest import random_q
from worker.robot import geometry, model
from worker.robot.ik import IKStatus, SewIK
from worker.robot.sew import SewParams, psi_from_points

TOL = 1e-9


def _pin_pose_psi(pin_model, q: np.ndarray) -> tuple[np.ndarray, float]:
    """Ground truth from pinocchio: X_BG of the left arm and psi from its joint 2/4/6 origins."""
    q14 = np.r_[q, np.zeros(7)]
    X_WB_inv = geometry.inverse(model.X_WL0)
    X_BG = X_WB_inv @ pin_model.fk(q14)[0]
    S, E, Wc = (X_WB_inv[:3, :3] @ p + X_WB_inv[:3, 3] for p in pin_model.key_points(q14, 0))
    return X_BG, psi_from_points(S, E, Wc)


def _pin_fk(pin_model, q: np.ndarray) -> np.ndarray:
    return geometry.inverse(model.X_WL0) @ pin_model.fk(np.r_[q, np.zeros(7)])[0]


def test_spec_branch_vectors():
    """docs/specs/sew_ik.md §8: branch order, pi-shift identities and limit flags (flange tool)."""
    ik = SewIK(model.X_7F)
    q = (0.5, 0.4, -0.3, -1.1, 0.7, 0.8, -0.2)
    X, psi = ik.fk(q)
    assert abs(psi - 1.7361198419171346) < 1e-12
    sol = ik.ik_all(X, psi)
    assert sol.ok and sol.feasible.all()
    p = math.pi
    np.testing.assert_allclose(sol.Q[0], [0.5, 0.4, -0.3 + p, 1.1, 0.7 - p, 0.8, -0.2], atol=1e-12)
    np.testing.assert_allclose(sol.Q[2], q, atol=1e-12)
    np.testing.assert_allclose(
        sol.Q[7], [0.5 - p, -0.4, -0.3 + p, -1.1, 0.7 - p, -0.8, -0.2 + p], atol=1e-12
    )
    X1, psi1 = ik.fk((0, 0.6, 0, -1.2, 0, 0.9, 0))
    sol1 = ik.ik_all(X1, psi1)
    assert list(np.flatnonzero(sol1.feasible)) == [2]
    q3 = (-1.0, 1.1, 0.6, 1.5, -2.0, -0.5, 2.5)
    X3, psi3 = ik.fk(q3)
    sol3 = ik.ik_all(X3, psi3)
    np.testing.assert_allclose(sol3.Q[1], q3, atol=1e-12)


def test_round_trip_10k(pin_model, capsys):
    """10,000 random in-limit q: pinocchio FK -> (X, psi) -> ik_all / ik_nearest / ik_batch."""
    ik = SewIK()
    rng = np.random.default_rng(10)
    qs = random_q(rng, 10_000)
    Xs = np.empty((len(qs), 4, 4))
    psis = np.empty(len(qs))
    failures = []
    worst = np.zeros(4)  # pos, rot, psi, nearest dq
    for k, q in enumerate(qs):
        X, psi = _pin_pose_psi(pin_model, q)
        Xs[k], psis[k] = X, psi
        sol = ik.ik_all(X, psi)
        best = None
        if sol.ok:
            for Qb in sol.Q:
                X_b = _pin_fk(pin_model, Qb)
                e_p, e_r = geometry.pose_error(X, X_b)
                e_psi = abs(math.remainder(ik.fk(Qb)[1] - psi, 2 * math.pi))
                if e_p < TOL and e_r < TOL and e_psi < TOL:
                    best = (float(e_p), float(e_r), e_psi)
                    break
        res = ik.ik_nearest(X, psi, q)
        dq = float(np.max(np.abs(res.q - q))) if res.ok else math.inf
        if best is None or dq > 1e-8:
            failures.append(q)
            continue
        worst = np.maximum(worst, (*best, dq))
    frac = 1.0 - len(failures) / len(qs)
    with capsys.disabled():
        print(f"\nround trip: {frac:.2%} of 10,000 (worst pos {worst[0]:.1e} m, rot "
              f"{worst[1]:.1e} rad, psi {worst[2]:.1e}, nearest dq {worst[3]:.1e})")  # fmt: skip
    assert not failures, f"{len(failures)} failed, e.g. {np.array(failures[:5]).tolist()}"
    # Batch path on the same targets.
    res = ik.ik_batch(Xs, psis, qs)
    assert np.all(res.status == IKStatus.OK)
    assert np.max(np.abs(res.q - qs)) < 1e-8
    assert np.all(res.feasible[np.arange(len(qs)), res.branch])


def test_every_branch_reproduces_pose_and_psi(pin_model):
    ik = SewIK()
    rng = np.random.default_rng(11)
    qs = random_q(rng, 200)
    lo, hi = model.Q_LO, model.Q_HI
    targets = [_pin_pose_psi(pin_model, q) for q in qs]
    for X, psi in targets:
        sol = ik.ik_all(X, psi)
        assert sol.ok
        for Qb in sol.Q:
            e_p, e_r = geometry.pose_error(X, _pin_fk(pin_model, Qb))
            assert e_p < TOL and e_r < TOL
            assert abs(math.remainder(ik.fk(Qb)[1] - psi, 2 * math.pi)) < TOL
        np.testing.assert_array_equal(sol.feasible, np.all((lo <= sol.Q) & (hi >= sol.Q), 1))
    # The batch path's lazily built branch table: every branch reproduces the pose; flags.
    batch = ik.ik_batch(np.array([t[0] for t in targets]), np.array([t[1] for t in targets]))
    for k, (X, _) in enumerate(targets):
        for b in range(8):
            e_p, e_r = geometry.pose_error(X, _pin_fk(pin_model, batch.Q[k, b]))
            assert e_p < TOL and e_r < TOL
        in_lim = np.all((lo <= batch.Q[k]) & (hi >= batch.Q[k]), axis=1)
        np.testing.assert_array_equal(batch.feasible[k], in_lim)


def test_other_tool_and_reference_direction(pin_model):
    """Non-identity tool (rotated and offset) and e_r = +Bx: 2,000 round trips."""
    X_7T = geometry.make_transform(geometry.so3_exp(np.array([0.3, -0.2, 0.5])), [0.02, -0.01, 0.2])
    ik = SewIK(X_7T, SewParams(e_t=(0, 0, -1), e_r=(1, 0, 0)))
    rng = np.random.default_rng(12)
    qs = random_q(rng, 2000)
    Xs, psis = [], []
    for q in qs:
        X = _pin_fk(pin_model, q) @ geometry.inverse(model.X_7G) @ X_7T
        X, psi = X, ik.fk(q)[1]
        Xs.append(X)
        psis.append(psi)
        res = ik.ik_nearest(X, psi, q)
        assert res.ok and np.max(np.abs(res.q - q)) < 1e-8, q.tolist()
    res = ik.ik_batch(np.array(Xs), np.array(psis), qs)
    assert np.all(res.status == 0) and np.max(np.abs(res.q - qs)) < 1e-8


@pytest.mark.parametrize(
    "q",
    [
        (0.4, 0.0, -0.7, 1.2, 0.5, 0.8, 0.3),  # q2 = 0: axes 1 and 3 aligned
        (0.4, 0.9, -0.7, 1.2, 0.5, 0.0, 0.3),  # q6 = 0: axes 5 and 7 aligned
        (0.4, 0.0, -0.7, 1.2, 0.5, 0.0, 0.3),  # both
        (0.4, 0.9, -0.7, 1e-7, 0.5, 0.8, 0.3),  # nearly straight elbow
    ],
)
def test_degenerate_configurations_recovered_with_hint(pin_model, q):
    ik = SewIK()
    q = np.array(q)
    X = _pin_fk(pin_model, q)
    psi = ik.fk(q)[1]
    res = ik.ik_nearest(X, psi, q)
    assert res.ok
    e_p, e_r = geometry.pose_error(X, _pin_fk(pin_model, res.q))
    assert e_p < 1e-12 and e_r < 1e-12
    assert np.max(np.abs(res.q - q)) < (1e-8 if q[3] > 1e-3 else 1e-6)
    batch = ik.ik_batch(X[None], np.array([psi]), q[None])
    assert batch.status[0] == 0 and np.max(np.abs(batch.q[0] - q)) < 1e-6


def test_path_through_shoulder_singularity_is_continuous(pin_model):
    """Re-selecting the nearest branch carries a path through q2 = 0 with continuous joints."""
    ik = SewIK()
    q0 = np.array([0.3, 0.25, -0.5, 1.0, 0.4, 0.7, -0.2])
    q1 = np.array([0.35, -0.25, -0.45, 1.05, 0.45, -0.3, -0.1])  # crosses q2 = 0 and q6 = 0
    q_ref = q0.copy()
    for t in np.linspace(0.0, 1.0, 201):
        q = (1 - t) * q0 + t * q1
        X = _pin_fk(pin_model, q)
        res = ik.ik_nearest(X, ik.fk(q)[1], q_ref, max_step=0.05)
        assert res.ok, (t, res.status)
        e_p, e_r = geometry.pose_error(X, _pin_fk(pin_model, res.q))
        assert e_p < 1e-12 and e_r < 1e-12
        if abs(q[1]) > 1e-9 and abs(q[5]) > 1e-9:  # at exactly 0 only q1+q3 / q5+q7 are defined
            assert np.max(np.abs(res.q - q)) < 1e-7, t
        q_ref = res.q


def test_nearest_wraps_continuous_joints(pin_model):
    """With +-2 pi limits on joints 1 and 7, nearest follows q_ref across +-pi (no 2 pi jump)."""
    lo = model.Q_LO.copy()
    hi = model.Q_HI.copy()
    lo[[0, 6]], hi[[0, 6]] = -2 * math.pi, 2 * math.pi
    ik = SewIK(q_lo=lo, q_hi=hi)
    q_true = np.array([3.3, 0.8, 0.4, 1.1, -0.3, 0.7, 3.25])  # beyond pi on joints 1 and 7
    X = _pin_fk(pin_model, q_true)
    psi = ik.fk(q_true)[1]
    res = ik.ik_nearest(X, psi, q_true - 0.02)
    assert res.ok
    np.testing.assert_allclose(res.q, q_true, atol=1e-9)
    batch = ik.ik_batch(X[None], np.array([psi]), (q_true - 0.02)[None])
    np.testing.assert_allclose(batch.q[0], q_true, atol=1e-9)
    # Standard limits: an unwrapped reference (joint 1 at 2 pi + 0.3) still finds q.
    ik2 = SewIK()
    q = np.array([0.3, 0.8, 0.4, 1.1, -0.3, 0.7, 3.0])
    X = _pin_fk(pin_model, q)
    res = ik2.ik_nearest(X, ik2.fk(q)[1], q + np.array([2 * math.pi, 0, 0, 0, 0, 0, 0]))
    np.testing.assert_allclose(res.q, q, atol=1e-9)


def test_infeasible_targets_return_status_not_nan():
    ik = SewIK()
    q_ref = np.zeros(7)
    far = geometry.make_transform(np.eye(3), [1.5, 0.0, 0.5])
    for res in (ik.ik_nearest(far, 0.0, q_ref), ik.ik_all(far, 0.0)):
        assert res.status == IKStatus.OUT_OF_REACH
    assert ik.ik_nearest(far, 0.0, q_ref).branch == -1
    np.testing.assert_array_equal(ik.ik_nearest(far, 0.0, q_ref).q, q_ref)
    # Wrist centre exactly on the SEW pole (straight below the shoulder).
    X_pole = geometry.make_transform(
        np.diag([1.0, -1.0, -1.0]), [0, 0, model.D_BS - 0.5 - model.D_WG]
    )
    assert ik.ik_nearest(X_pole, 0.0, q_ref).status == IKStatus.SEW_SINGULAR
    # Reachable only with |q2| = 2.5 > 120 deg: every branch violates a limit.
    q_bad = np.array([0.0, 2.5, 0.0, 0.5, 0.0, 0.5, 0.0])
    X, psi = ik.fk(q_bad)
    sol = ik.ik_all(X, psi)
    assert sol.ok and not sol.feasible.any()
    assert ik.ik_nearest(X, psi, q_ref).status == IKStatus.JOINT_LIMIT
    # Jump guard.
    q = np.array([0.5, 0.4, -0.3, -1.1, 0.7, 0.8, -0.2])
    X, psi = ik.fk(q)
    res = ik.ik_nearest(X, psi, q + 0.2, max_step=0.1)
    assert res.status == IKStatus.JUMP_TOO_LARGE and np.array_equal(res.q, q + 0.2)
    # Batch: same statuses, finite outputs.
    batch = ik.ik_batch(np.stack([far, X_pole, ik.fk(q_bad)[0], X]),
                        np.array([0.0, 0.0, ik.fk(q_bad)[1], psi]))  # fmt: skip
    assert batch.status.tolist() == [1, 2, 3, 0]
    assert np.all(np.isfinite(batch.Q)) and np.all(np.isfinite(batch.q))
    assert batch.branch[:3].tolist() == [-1, -1, -1]


def test_bad_inputs_raise_value_error_naming_argument():
    ik = SewIK()
    X = ik.fk(np.full(7, 0.3))[0]
    q = np.zeros(7)
    skewed = X.copy()
    skewed[:3, :3] *= 1.01
    reflect = X.copy()
    reflect[:3, 0] *= -1
    nan_X = X.copy()
    nan_X[1, 3] = math.nan
    for bad in (
        skewed,
        reflect,
        nan_X,
        X[:3],
        np.eye(3),
        "abc",
        X + np.r_[0, 0, 0, 1.0][:, None] * 0,
    ):
        if bad is not None and isinstance(bad, np.ndarray) and np.array_equal(bad, X):
            continue
        with pytest.raises(ValueError, match="X_BT"):
            ik.ik_nearest(bad, 0.1, q)
        with pytest.raises(ValueError, match="X_BT"):
            ik.ik_all(bad, 0.1)
    for bad_psi in (math.nan, math.inf, "x", None):
        with pytest.raises(ValueError, match="psi"):
            ik.ik_nearest(X, bad_psi, q)
    for bad_q in (np.zeros(6), np.full(7, math.nan), [0.0] * 8, np.zeros((7, 1))):
        with pytest.raises(ValueError, match="q_ref"):
            ik.ik_nearest(X, 0.1, bad_q)
    Xs = np.stack([X, X])
    with pytest.raises(ValueError, match="X_BT"):
        ik.ik_batch(np.stack([X, skewed]), np.zeros(2))
    with pytest.raises(ValueError, match="psi"):
        ik.ik_batch(Xs, np.zeros(3))
    with pytest.raises(ValueError, match="q_ref"):
        ik.ik_batch(Xs, np.zeros(2), np.zeros((2, 6)))
    with pytest.raises(ValueError, match="q7"):
        ik.fk(np.zeros(5))


def test_nearest_is_brute_force_argmin_over_feasible_branches(pin_model):
    """Random far q_ref and weights: the factored choice equals brute force over ik_all."""
    rng = np.random.default_rng(13)
    weights = rng.uniform(0.2, 3.0, 7)
    ik = SewIK(weights=weights)
    qs = random_q(rng, 500)
    refs = random_q(rng, 500)
    Xs, psis = [], []
    branches = set()
    for q, q_ref in zip(qs, refs, strict=True):
        X = _pin_fk(pin_model, q)
        psi = ik.fk(q)[1]
        Xs.append(X)
        psis.append(psi)
        sol = ik.ik_all(X, psi)
        cost = np.where(sol.feasible, np.sum(weights * (sol.Q - q_ref) ** 2, axis=1), np.inf)
        res = ik.ik_nearest(X, psi, q_ref)
        if not np.isfinite(cost).any():
            assert res.status == IKStatus.JOINT_LIMIT
            continue
        b = int(np.argmin(cost))
        assert res.ok and res.branch == b
        np.testing.assert_allclose(res.q, sol.Q[b], atol=1e-12)
        branches.add(b)
    assert branches == set(range(8))  # every branch gets chosen somewhere
    batch = SewIK(weights=weights).ik_batch(np.array(Xs), np.array(psis), refs)
    scalar = [ik.ik_nearest(X, p, r) for X, p, r in zip(Xs, psis, refs, strict=True)]
    assert batch.branch.tolist() == [r.branch for r in scalar]
    np.testing.assert_allclose(batch.q, np.array([r.q for r in scalar]), atol=1e-12)


def test_workspace_boundary_straight_elbow(pin_model):
    """q4 = 0 (L = 0.82 exactly): still solved, any psi gives the same pose; beyond: reach."""
    ik = SewIK()
    q = np.array([0.3, 0.7, -0.4, 0.0, 0.6, 0.9, 0.2])
    X = _pin_fk(pin_model, q)
    for psi in (-2.0, 0.0, 1.0):
        res = ik.ik_nearest(X, psi, q)
        assert res.ok
        e_p, e_r = geometry.pose_error(X, _pin_fk(pin_model, res.q))
        assert e_p < 1e-10 and e_r < 1e-10
    # Move the target 1 mm further from the shoulder along the stretched arm: out of reach.
    S = np.array([0.0, 0.0, model.D_BS])
    u = (X[:3, 3] - S) / np.linalg.norm(X[:3, 3] - S)
    X_far = X.copy()
    X_far[:3, 3] += 1e-3 * u
    assert ik.ik_nearest(X_far, 0.0, q).status == IKStatus.OUT_OF_REACH


def test_ik_all_wide_limits_uses_in_limit_representatives(pin_model):
    """Continuous joints 1 and 7 (+-2 pi): branches are flagged by their in-limit copies."""
    lo, hi = model.Q_LO.copy(), model.Q_HI.copy()
    lo[[0, 6]], hi[[0, 6]] = -2 * math.pi, 2 * math.pi
    ik = SewIK(q_lo=lo, q_hi=hi)
    q = np.array([3.3, 0.8, 0.4, 1.1, -0.3, 0.7, 3.25])
    X = _pin_fk(pin_model, q)
    sol = ik.ik_all(X, ik.fk(q)[1], q_hint=q)
    assert np.all((sol.Q[sol.feasible] >= lo) & (sol.Q[sol.feasible] <= hi))
    b = int(np.argmin(np.sum((sol.Q - q) ** 2, axis=1)))
    np.testing.assert_allclose(sol.Q[b], q, atol=1e-9)
    for Qb in sol.Q:
        e_p, e_r = geometry.pose_error(X, _pin_fk(pin_model, Qb))
        assert e_p < TOL and e_r < TOL
