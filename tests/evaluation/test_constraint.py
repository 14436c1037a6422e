"""Constraint metric against constructed ground truth: the subordinate arm is solved by IK for
an exactly known relative-pose offset, so the metric must return that offset."""

from __future__ import annotations

import math

import numpy as np
import pytest

from worker.evaluation.constraint import (
    POS_EDGES_CM,
    HoldRule,
    chunk_errors_cm_deg,
    data_edges,
    error_stats,
    error_summary,
    histogram,
    knot_errors,
    nice_ceil,
)
from worker.robot import model
from worker.robot.geometry import inverse, make_transform, so3_exp
from worker.robot.ik import SewIK
from worker.robot.kinematics import fk_world
from worker.sim.scene import Q_HOME

# A two-handed grasp-like configuration: both grippers down in front of their arms.
Q_REF = np.array(Q_HOME * 2, dtype=float) + 0.05 * np.sin(np.arange(14))


def _offset(p_dir: np.ndarray, axis: np.ndarray, dist_m: float, angle_rad: float) -> np.ndarray:
    """X_RR' : translate `dist_m` along unit p_dir, rotate `angle_rad` about unit axis."""
    p = dist_m * p_dir / np.linalg.norm(p_dir)
    w = angle_rad * axis / np.linalg.norm(axis)
    return make_transform(so3_exp(w), p)


def _solve_subordinate(q14: np.ndarray, sub: int, X_off: np.ndarray) -> np.ndarray:
    """q14 with arm `sub` re-solved by SEW IK (same psi) so that X_LR becomes X_LR(q14) X_off."""
    X_WGl, X_WGr = fk_world(q14)
    if sub == model.RIGHT:
        X_target = X_WGr @ X_off  # X_WGr' = X_WGl X_LR X_off
    else:
        X_target = X_WGr @ inverse(X_off) @ inverse(X_WGr) @ X_WGl  # inv(X_WGl') X_WGr = X_LR X_off
    ik = SewIK()
    sl = slice(7 * sub, 7 * sub + 7)
    _, psi = ik.fk(q14[sl])
    r = ik.ik_nearest(inverse(model.X_WB[sub]) @ X_target, psi, q14[sl])
    assert r.ok, r.status
    q = q14.copy()
    q[sl] = r.q
    return q


@pytest.mark.parametrize("sub", [model.RIGHT, model.LEFT])
@pytest.mark.parametrize(
    "p_dir, axis",
    [((1, 0, 0), (0, 0, 1)), ((0.3, -0.5, 0.8), (1, 2, -0.5)), ((0, 1, 0), (1, 0, 0))],
)
def test_known_offset_1cm_2deg(sub, p_dir, axis):
    X_off = _offset(np.asarray(p_dir, float), np.asarray(axis, float), 0.01, math.radians(2.0))
    q_pred = _solve_subordinate(Q_REF, sub, X_off)
    assert np.abs(q_pred - Q_REF).max() > 1e-3  # the subordinate really moved
    chunk = np.zeros((16, 16))
    chunk[:, :14] = q_pred
    pos_cm, rot_deg = chunk_errors_cm_deg(Q_REF, chunk)
    np.testing.assert_allclose(pos_cm, 1.0, atol=1e-6)
    np.testing.assert_allclose(rot_deg, 2.0, atol=1e-6)


def test_identical_poses_give_zero():
    e_pos, e_rot = knot_errors(Q_REF, np.tile(Q_REF, (16, 1)))
    assert np.all(e_pos < 1e-12) and np.all(e_rot < 1e-7)


def test_common_motion_keeps_constraint():
    """Both arms move but the relative pose does not: the metric must read zero."""
    q = Q_REF.copy()
    q[:7] += 0.03  # move the left arm, then re-solve the right one for the same X_LR
    X_WGl0, X_WGr0 = fk_world(Q_REF)
    X_WGl1, _ = fk_world(q)
    ik = SewIK()
    _, psi = ik.fk(q[7:])
    r = ik.ik_nearest(inverse(model.X_WR0) @ X_WGl1 @ inverse(X_WGl0) @ X_WGr0, psi, q[7:])
    assert r.ok
    q[7:] = r.q
    e_pos, e_rot = knot_errors(Q_REF, q[None])
    assert e_pos[0] < 1e-9 and e_rot[0] < 1e-8
    assert np.abs(q - Q_REF).max() > 0.02


def test_float32_chunk_errors_are_small_not_zero_scale():
    chunk = np.zeros((16, 16), np.float32)
    chunk[:, :14] = Q_REF.astype(np.float32)
    pos_cm, rot_deg = chunk_errors_cm_deg(Q_REF, chunk)
    assert pos_cm.max() < 1e-3 and rot_deg.max() < 1e-3  # float32 rounding only


def test_stats_and_histogram_known_values():
    v = np.array([0.0, 1.0, 2.0, 3.0, 4.0, 50.0])
    s = error_stats(v)
    assert s["n"] == 6 and s["mean"] == pytest.approx(60 / 6) and s["max"] == 50.0
    assert s["std"] == pytest.approx(np.sqrt(np.mean((v - 10) ** 2)))
    assert s["q50"] == pytest.approx(2.5)
    h = histogram(v, POS_EDGES_CM)
    assert h["overflow"] == 1 and sum(h["counts"]) == 5
    assert h["counts"][0] == 1 and h["counts"][10] == 1 and h["counts"][99] == 0
    assert error_stats([])["mean"] is None


def test_histograms_take_their_range_from_the_data():
    small = np.linspace(0.001, 0.02, 200)  # projected errors: all below 0.2 mm
    h = error_summary(small, small)["histogram_position_cm"]
    assert h["edges"][-1] == pytest.approx(0.02) and len(h["counts"]) == 50
    assert sum(h["counts"]) + h["overflow"] == 200 and max(h["counts"]) < 10  # resolved
    outliers = np.concatenate([np.full(996, 0.5), [30.0] * 4])  # 0.4 % far out
    h = error_summary(outliers, outliers)["histogram_position_cm"]
    assert h["edges"][-1] == pytest.approx(0.5) and h["overflow"] == 4
    assert nice_ceil(0.37) == 0.5 and nice_ceil(3.0) == 5.0 and nice_ceil(0.2) == 0.2
    assert data_edges([0.0, 0.0])[-1] == pytest.approx(1e-6) and data_edges([])[-1] == 1.0


def test_hold_rule():
    rule = HoldRule()
    both = np.array([True, True])
    assert rule.both_hold(both, np.array([1.0, 1.0]), 0.04)
    assert not rule.both_hold(np.array([True, False]), np.array([1.0, 1.0]), 0.2)
    assert not rule.both_hold(both, np.array([1.0, 0.3]), 0.2)  # releasing
    lifted = HoldRule(require_lift=True)
    assert not lifted.both_hold(both, np.ones(2), 0.04) and lifted.both_hold(both, np.ones(2), 0.1)
