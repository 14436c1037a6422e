"""Forward kinematics against PyBullet, pinocchio and sew_ik.md's closed-form vectors."""

from __future__ import annotations

import math

import numpy as np
import pybullet as pb
import pytest

from tests.robot.conftest import random_q
from worker.robot import geometry, kinematics, model
from worker.robot.kinematics import fk_chain


@pytest.fixture(scope="module")
def bullet():
    cid = pb.connect(pb.DIRECT)
    body = pb.loadURDF(str(model.iiwa_urdf_path()), useFixedBase=True, physicsClientId=cid)
    yield cid, body
    pb.disconnect(cid)


def test_fk_matches_pybullet_link_frames(bullet, capsys):
    """1,000 random q: every URDF link frame (getLinkState [4]/[5], not the COM [0]/[1]).

    PyBullet computes and returns link poses in single precision (measured max 1.2e-7 m,
    6e-7 rad on this URDF), so 1e-9 is not observable through its API; the bound here is
    its float32 floor. The 1e-9 exactness checks are against pinocchio below.
    """
    cid, body = bullet
    rng = np.random.default_rng(0)
    worst_p = worst_r = 0.0
    for q in random_q(rng, 1000):
        for j in range(7):
            pb.resetJointState(body, j, float(q[j]), physicsClientId=cid)
        X_BL = kinematics.link_frames(q)
        states = pb.getLinkStates(body, list(range(7)), computeForwardKinematics=True,
                                  physicsClientId=cid)  # fmt: skip
        for j, st in enumerate(states):
            R = geometry.quat_xyzw_to_matrix(np.array(st[5]))
            X_pb = geometry.make_transform(R, np.array(st[4]))
            e_p, e_r = geometry.pose_error(X_BL[j + 1], X_pb)
            worst_p, worst_r = max(worst_p, float(e_p)), max(worst_r, float(e_r))
        # The fast analytic chain agrees with the link_7 frame too.
        f = fk_chain(q.tolist())
        X7 = np.eye(4)
        X7[:3] = np.reshape(f[:12], (3, 4))
        e_p, e_r = geometry.pose_error(X7, X_BL[7])
        assert e_p < 1e-14 and e_r < 1e-14
    with capsys.disabled():
        print(
            f"\nFK vs PyBullet link frames, 1,000 q x 7 links: {worst_p:.1e} m, {worst_r:.1e} rad"
        )
    assert worst_p < 5e-7, worst_p
    assert worst_r < 2e-6, worst_r


def test_fk_matches_pinocchio(pin_model):
    """Analytic FK of both grasp frames vs pinocchio on the same URDF: exact-pi and raw."""
    from worker.robot.pinocchio_model import BimanualPinocchio

    raw = BimanualPinocchio(exact_pi=False)
    rng = np.random.default_rng(1)
    qs = np.concatenate([random_q(rng, 1000), random_q(rng, 1000)], axis=1)
    batch_l, batch_r = kinematics.fk_world_batch(qs)
    for k, q in enumerate(qs):
        ours = kinematics.fk_world(q)
        for X_a, X_pin, X_raw, X_b in zip(ours, pin_model.fk(q), raw.fk(q),
                                          (batch_l[k], batch_r[k]), strict=True):  # fmt: skip
            e = geometry.pose_error(X_a, X_pin)
            assert e[0] < 1e-13 and e[1] < 1e-13
            e = geometry.pose_error(X_a, X_raw)  # URDF's 11-digit pi: ~1e-11
            assert e[0] < 1e-10 and e[1] < 1e-10
            e = geometry.pose_error(X_b, X_pin)
            assert e[0] < 1e-13 and e[1] < 1e-13
        np.testing.assert_allclose(kinematics.X_LR(q), pin_model.X_LR(q), atol=1e-13)


def test_key_points_match_pinocchio_joint_origins(pin_model):
    """E and Wc from fk_chain are the joint 4 / joint 6 origins; S is the joint 2 origin."""
    rng = np.random.default_rng(2)
    for q in random_q(rng, 50):
        q14 = np.r_[q, np.zeros(7)]
        S, E, Wc = pin_model.key_points(q14, model.LEFT)
        X_WB = model.X_WL0
        f = fk_chain(q.tolist())
        for p_B, p_W in ((np.array([0, 0, model.D_BS]), S), (np.array(f[12:15]), E),
                         (np.array(f[15:18]), Wc)):  # fmt: skip
            np.testing.assert_allclose(X_WB[:3, :3] @ p_B + X_WB[:3, 3], p_W, atol=1e-14)
        # |p_SW|^2 = d_SE^2 + d_EW^2 + 2 d_SE d_EW cos q4 (docs/specs/sew_ik.md §2.3)
        L2 = float(np.sum((np.array(f[15:18]) - [0, 0, model.D_BS]) ** 2))
        want = model.D_SE**2 + model.D_EW**2 + 2 * model.D_SE * model.D_EW * math.cos(q[3])
        assert abs(L2 - want) < 1e-14


def test_spec_test_vectors():
    """docs/specs/sew_ik.md §8 flange poses (flange = link_7 + 0.045 m)."""
    cases = [
        ((0, 0.6, 0, -1.2, 0, 0.9, 0), (0.6805387560866554, 0, 0.5018470304906804)),
        ((0.5, 0.4, -0.3, -1.1, 0.7, 0.8, -0.2),
         (0.6112715038158673, 0.24037916155784939, 0.7137969762356022)),
        ((-1.0, 1.1, 0.6, 1.5, -2.0, -0.5, 2.5),
         (-0.08154338193988764, -0.3194794642829682, 0.9792101989125856)),
    ]  # fmt: skip
    for q, p_BF in cases:
        X_BF = kinematics.fk_arm(q, model.X_7F)
        np.testing.assert_allclose(X_BF[:3, 3], p_BF, atol=1e-15)
    R = kinematics.fk_arm(cases[0][0], model.X_7F)[:3, :3]
    c, s = 0.9040721420170611, 0.4273798802338299
    np.testing.assert_allclose(R, [[-c, 0, s], [0, 1, 0], [-s, 0, -c]], atol=1e-15)


def test_tool_frame_and_bases():
    """G is 0.16 m along link_7 z; bases at (-+0.25, 0, 0) facing +y (base +x = W +y)."""
    q = np.array([0.3, -0.7, 0.2, 1.4, -0.4, 0.9, 0.1])
    X_B7 = kinematics.link_frames(q)[7]
    X_BG = kinematics.fk_arm(q)
    np.testing.assert_allclose(X_BG[:3, 3], X_B7[:3, 3] + 0.16 * X_B7[:3, 2], atol=1e-15)
    for X_WB, x in ((model.X_WL0, -0.25), (model.X_WR0, 0.25)):
        np.testing.assert_allclose(X_WB[:3, 3], [x, 0, 0])
        np.testing.assert_allclose(X_WB[:3, 0], [0, 1, 0], atol=1e-16)
        np.testing.assert_allclose(X_WB[:3, 2], [0, 0, 1])
    with pytest.raises(ValueError):
        model.X_WL0[0, 0] = 2.0  # module constants are read-only


def _twist_fd(fk, q, i, h=1e-6):
    """Central-difference WORLD spatial twist (v, w) of a pose map along joint i."""
    dq = np.zeros_like(q)
    dq[i] = h
    Xp, Xm = fk(q + dq), fk(q - dq)
    dX = (Xp - Xm) / (2 * h)
    X = fk(q)
    S = dX @ geometry.inverse(X)  # [w]x and v in the top-right block
    return np.r_[S[:3, 3], geometry.vee(S[:3, :3])]


def test_jacobians_match_finite_differences(pin_model):
    rng = np.random.default_rng(3)
    q = np.concatenate([random_q(rng, 1)[0], random_q(rng, 1)[0]])
    J_l, J_r = pin_model.jacobians(q, "WORLD")
    for arm, J in ((0, J_l), (1, J_r)):
        for i in range(14):
            fd = _twist_fd(lambda x, a=arm: kinematics.fk_world(x)[a], q, i)
            np.testing.assert_allclose(J[:, i], fd, atol=1e-8)
    # LOCAL_WORLD_ALIGNED linear rows are the velocity of the G origin.
    J_l_lwa, _ = pin_model.jacobians(q, "LOCAL_WORLD_ALIGNED")
    h = 1e-6
    for i in range(7):
        dq = np.zeros(14)
        dq[i] = h
        v = (kinematics.fk_world(q + dq)[0][:3, 3] - kinematics.fk_world(q - dq)[0][:3, 3]) / (
            2 * h
        )
        np.testing.assert_allclose(J_l_lwa[:3, i], v, atol=1e-8)
    np.testing.assert_allclose(pin_model.relative_jacobian(q), J_r - J_l, atol=0)


@pytest.mark.parametrize("reference", ["WORLD", "LOCAL_WORLD_ALIGNED", "LOCAL"])
def test_kinematic_hessians_layout_matches_finite_differences(pin_model, reference):
    """H[k, j, i] = dJ[k, j]/dq_i, checked against central differences of the Jacobian."""
    rng = np.random.default_rng(4)
    q = np.concatenate([random_q(rng, 1)[0], random_q(rng, 1)[0]])
    H_l, H_r = pin_model.kinematic_hessians(q, reference)
    h = 1e-6
    for i in range(14):
        dq = np.zeros(14)
        dq[i] = h
        Jp = pin_model.jacobians(q + dq, reference)
        Jm = pin_model.jacobians(q - dq, reference)
        for H, a in ((H_l, 0), (H_r, 1)):
            np.testing.assert_allclose(H[:, :, i], (Jp[a] - Jm[a]) / (2 * h), atol=1e-7)
    # WORLD: the serial-chain bracket formula d xi_j / d q_i = [xi_i, xi_j] for i < j.
    if reference == "WORLD":
        J_l, _ = pin_model.jacobians(q, "WORLD")
        xi_i, xi_j = J_l[:, 1], J_l[:, 4]
        br = np.r_[np.cross(xi_i[3:], xi_j[:3]) - np.cross(xi_j[3:], xi_i[:3]),
                   np.cross(xi_i[3:], xi_j[3:])]  # fmt: skip
        np.testing.assert_allclose(H_l[:, 4, 1], br, atol=1e-12)
