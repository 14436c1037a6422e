"""Stereographic SEW angle: spec values, singular set, geometry, continuity."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tests.robot.conftest import random_q
from worker.robot import geometry, model
from worker.robot.kinematics import fk_chain
from worker.robot.sew import (
    SewParams,
    conventional_psi,
    e_ref_floats,
    psi,
    psi_from_points,
    psi_of_q_batch,
)


def test_spec_psi_values():
    assert abs(psi((0, 0.6, 0, -1.2, 0, 0.9, 0)) - math.pi / 2) < 1e-15  # elbow up, reaching +Bx
    assert abs(psi((0, -0.6, 0, 1.2, 0, -0.9, 0)) + math.pi / 2) < 1e-15
    assert abs(psi((0.5, 0.4, -0.3, -1.1, 0.7, 0.8, -0.2)) - 1.7361198419171346) < 1e-14
    assert abs(psi((-1.0, 1.1, 0.6, 1.5, -2.0, -0.5, 2.5)) + 2.190848446747991) < 1e-14
    assert math.isnan(psi(np.zeros(7)))  # straight elbow: undefined


def test_reference_field_geometry():
    """e_ref is a unit tangent, e_ref(-e_t) = e_r, and |g| vanishes only at the pole."""
    rng = np.random.default_rng(30)
    u = rng.normal(size=(5000, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    for ui in u:
        rx, ry, rz, gn = e_ref_floats(*ui)
        r = np.array([rx, ry, rz])
        assert gn > 0.0
        assert abs(r @ r - 1.0) < 1e-14 and abs(r @ ui) < 1e-14
        # |g| -> 0 like the squared angle to the pole; never zero away from it.
        delta = math.acos(np.clip(-ui[2], -1, 1))
        assert gn > 0.1 * delta**2
    np.testing.assert_allclose(e_ref_floats(0.0, 0.0, 1.0)[:3], (0, 1, 0), atol=1e-16)
    assert e_ref_floats(0.0, 0.0, -1.0)[3] == 0.0
    # Reaching toward +y: e_ref = -Bz; toward -y: e_ref = +Bz (docs/specs/sew_ik.md §3.3)
    np.testing.assert_allclose(e_ref_floats(0.0, 1.0, 0.0)[:3], (0, 0, -1), atol=1e-16)
    np.testing.assert_allclose(e_ref_floats(0.0, -1.0, 0.0)[:3], (0, 0, 1), atol=1e-16)


def test_pole_is_far_from_the_workspace():
    """Over 10,000 random in-limit configurations the wrist never gets near the pole -Bz."""
    rng = np.random.default_rng(31)
    qs = random_q(rng, 10_000)
    deltas = []
    for q in qs:
        f = fk_chain(q.tolist())
        w = np.array(f[15:18]) - [0, 0, model.D_BS]
        deltas.append(math.acos(float(np.clip(-w[2] / np.linalg.norm(w), -1, 1))))
    assert math.degrees(min(deltas)) > 5.0


def test_psi_defined_by_points_and_rotating_elbow():
    """psi depends only on S, E, Wc: rotating the elbow about S-Wc by t adds t to psi."""
    rng = np.random.default_rng(32)
    S = np.array([0.0, 0.0, model.D_BS])
    for q in random_q(rng, 200):
        f = fk_chain(q.tolist())
        E, Wc = np.array(f[12:15]), np.array(f[15:18])
        p0 = psi_from_points(S, E, Wc)
        t = rng.uniform(-3, 3)
        axis = (Wc - S) / np.linalg.norm(Wc - S)
        E2 = S + geometry.so3_exp(axis * t) @ (E - S)
        assert abs(math.remainder(psi_from_points(S, E2, Wc) - p0 - t, 2 * math.pi)) < 1e-12


def test_batch_matches_pinocchio_key_points(pin_model):
    rng = np.random.default_rng(33)
    qs = random_q(rng, 300)
    batch = psi_of_q_batch(qs)
    X_BW = geometry.inverse(model.X_WL0)
    for q, b in zip(qs, batch, strict=True):
        pts = pin_model.key_points(np.r_[q, np.zeros(7)], model.LEFT)
        S, E, Wc = (X_BW[:3, :3] @ p + X_BW[:3, 3] for p in pts)
        assert abs(psi_from_points(S, E, Wc) - b) < 1e-12


def test_stereographic_continuous_where_conventional_jumps():
    """A joint path sweeping S->Wc through +Bz: conventional psi (e_r = +Bz) jumps by ~pi."""
    # Planar arm (q3 ~ 0): Wc is straight above S where 0.42 sin q2 + 0.40 sin(q2 - q4) = 0.
    q4 = 0.9
    q2_star = math.atan2(0.40 * math.sin(q4), 0.42 + 0.40 * math.cos(q4))
    path = [np.array([0.3, t, 1e-3, q4, 0.0, 0.0, 0.0])
            for t in np.linspace(q2_star - 0.3, q2_star + 0.3, 240)]  # fmt: skip
    st = np.array([psi(q) for q in path])
    cv = np.array([conventional_psi(q) for q in path])
    cv = cv[np.isfinite(cv)]
    assert np.max(np.abs(np.diff(st))) < 1e-3
    assert abs(math.remainder(st[-1] - st[0], 2 * math.pi)) < 0.1
    assert np.max(np.abs(np.diff(cv))) > 2.0  # one step of the sweep flips the reference
    assert abs(math.remainder(cv[-1] - cv[0], 2 * math.pi)) > 3.0


def test_sew_params_validation():
    with pytest.raises(ValueError, match="e_t"):
        SewParams(e_t=(0, 0, -2))
    with pytest.raises(ValueError, match="e_r"):
        SewParams(e_r=(0, 0, 1))
    with pytest.raises(ValueError, match="q7"):
        psi(np.zeros(3))


def test_pole_far_from_task_workspace():
    """Task grasps (gripper down, or horizontal toward +y / +-x) over the table region in front
    of the arms (W: x in [-0.5, 0.5], y in [0.4, 0.8], z in [0, 0.5]) keep the shoulder-to-wrist
    direction far from the pole -Bz: the singular direction is where the task never goes."""
    S_B = np.array([0.0, 0.0, model.D_BS])
    # Measured worst angles to the pole: down 73.6 deg, +-x 48.0 deg, +y (at the table's
    # near edge, table height) 24.8 deg; sew_ik.md's caution zone is below 5-10 deg.
    bounds = {(0, 0, -1.0): 70.0, (1.0, 0, 0): 45.0, (-1.0, 0, 0): 45.0, (0, 1.0, 0): 20.0}
    for tool_z, bound in bounds.items():
        worst = math.pi
        for X_WB in (model.X_WL0, model.X_WR0):
            X_BW = geometry.inverse(X_WB)
            z_B = X_BW[:3, :3] @ np.array(tool_z)
            for x in np.linspace(-0.5, 0.5, 11):
                for y in np.linspace(0.4, 0.8, 5):
                    for z in np.linspace(0.0, 0.5, 6):
                        Wc = X_BW[:3, :3] @ [x, y, z] + X_BW[:3, 3] - model.D_WG * z_B
                        u = (Wc - S_B) / np.linalg.norm(Wc - S_B)
                        worst = min(worst, math.acos(float(np.clip(-u[2], -1, 1))))
        assert math.degrees(worst) > bound, (tool_z, math.degrees(worst))
