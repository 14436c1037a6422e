"""The bimanual constraint's curvature: three independent routes, FK and derivative checks."""

import dataclasses

import numpy as np
import pytest
import torch

from tests.analysis.grasps import grasp_configurations
from worker.analysis.constraint_autodiff import (
    X_LR_torch,
    kretschmann_task_autodiff,
    make_residual12,
    so3_log_smooth,
)
from worker.analysis.constraint_manifold import (
    X_LR,
    arm_twists_and_derivatives,
    kretschmann_task,
    task_derivatives,
)
from worker.analysis.constraint_pinocchio import PinocchioTask
from worker.analysis.iiwa_chain import chain_from_kinematics, chain_from_urdf_xml
from worker.analysis.trajectory import curvature_along_trajectory
from worker.robot import kinematics
from worker.robot.geometry import pose_error, se3_exp, se3_log, so3_exp
from worker.robot.model import X_WL0

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def grasps():
    return grasp_configurations(500, seed=0)


def test_grasp_fixture_holds_a_box(grasps):
    """The fixture's configurations are real two-handed grasps (project FK, not ours)."""
    X_WGl, X_WGr = kinematics.fk_world_batch(grasps)
    span = np.linalg.norm(X_WGr[:, :3, 3] - X_WGl[:, :3, 3], axis=1)
    np.testing.assert_allclose(span, 0.35, atol=1e-9)
    np.testing.assert_allclose(X_WGl[:, 2, 2], -1.0, atol=1e-9)  # tool z points down


def test_fk_of_both_chains_matches_project_fk(grasps):
    q = grasps[:50]
    X_ref = kinematics.X_LR_batch(q)
    np.testing.assert_allclose(X_LR(q), X_ref, atol=1e-12)
    for qi, Xi in zip(q[:5], X_ref[:5], strict=True):
        np.testing.assert_allclose(X_LR_torch(qi), Xi, atol=1e-12)


def test_twists_match_finite_differences_of_fk(grasps):
    """xi_i (twist at W's origin) vs (dX/dq_i) X^-1 by central differences of project FK."""
    chain = chain_from_kinematics()
    q = grasps[:3, :7]
    xi, _ = arm_twists_and_derivatives(chain, X_WL0, q)
    eps = 1e-6
    for i in range(7):
        dq = np.zeros(7)
        dq[i] = eps
        Xp = X_WL0 @ kinematics.fk_arm_batch(q + dq)
        Xm = X_WL0 @ kinematics.fk_arm_batch(q - dq)
        fd = se3_log(Xp @ np.linalg.inv(Xm)) / (2 * eps)
        np.testing.assert_allclose(xi[:, :, i], fd, atol=1e-8)


def test_bracket_derivative_matches_finite_differences(grasps):
    q = grasps[:3]
    J, H = task_derivatives(q)
    eps = 1e-6
    for i in range(14):
        dq = np.zeros(14)
        dq[i] = eps
        fd = (task_derivatives(q + dq)[0] - task_derivatives(q - dq)[0]) / (2 * eps)
        np.testing.assert_allclose(H[:, :, i, :], fd, atol=1e-8)


def test_pinocchio_hessian_layout_matches_finite_differences(grasps):
    P = PinocchioTask()
    q = grasps[0]
    J, H = P.derivatives(q)
    eps = 1e-6
    for i in range(14):
        dq = np.zeros(14)
        dq[i] = eps
        fd = (P.derivatives(q + dq)[0] - P.derivatives(q - dq)[0]) / (2 * eps)
        np.testing.assert_allclose(H[:, i, :], fd, atol=1e-8)


def test_three_routes_agree_on_500_grasps(grasps):
    K_bracket = kretschmann_task(grasps)
    K_auto = kretschmann_task_autodiff(grasps)
    K_pin = PinocchioTask().kretschmann(grasps)
    assert np.all(K_bracket.sigma_ratio > 1e-2)  # regular points: the comparison is meaningful
    assert np.all(K_bracket.K > 0)
    np.testing.assert_allclose(K_bracket.K, K_auto.K, rtol=1e-6)
    np.testing.assert_allclose(K_pin.K, K_auto.K, rtol=1e-6)
    # Observed agreement is at rounding level; keep a margin that still catches a bug.
    assert np.max(np.abs(K_bracket.K - K_auto.K) / K_auto.K) < 1e-10
    single = PinocchioTask()
    np.testing.assert_allclose(
        [single.kretschmann_one(q) for q in grasps[:20]], K_auto.K[:20], rtol=1e-10
    )


def test_xml_chain_with_11_digit_pi_differs_only_at_1e_11(grasps):
    """docs/pitfalls.md: the URDF's pi constants move FK by ~1e-11, and K by about as little."""
    coarse = chain_from_urdf_xml(exact_pi=False)
    q = grasps[:20]
    K_exact = kretschmann_task(q).K
    K_coarse = kretschmann_task(q, chain=coarse).K
    rel = np.abs(K_coarse - K_exact) / K_exact
    assert 0 < rel.max() < 1e-8


def test_tool_offsets_and_common_rigid_motion_do_not_change_K(grasps):
    """Fibres of q -> X_LR depend only on the relative base placement (curvature.md §6.4)."""
    chain = chain_from_kinematics()
    q = grasps[:30]
    K = kretschmann_task(q).K
    X_shift = se3_exp(np.array([0.3, -1.0, 0.2, 0.4, -0.7, 1.1]))
    X_tool = se3_exp(np.array([0.05, 0.02, 0.3, 0.5, 0.1, -0.2]))
    moved = dataclasses.replace(chain, X_WB=X_shift @ chain.X_WB, X_7G=X_tool)
    np.testing.assert_allclose(kretschmann_task(q, chain=moved).K, K, rtol=1e-10)
    # A different relative base placement is a different constraint: K must change.
    X_WB = chain.X_WB.copy()
    X_WB[1] = X_WB[1] @ se3_exp(np.array([0.1, 0.0, 0.0, 0.0, 0.0, 0.3]))
    apart = dataclasses.replace(chain, X_WB=X_WB)
    assert np.min(np.abs(kretschmann_task(q, chain=apart).K - K) / K) > 1e-6


def test_off_manifold_point_is_its_level_set_for_any_reference(grasps):
    """At q off M, f12 with X0 from q0 and f12 with X0 = X_LR(q) give the same K."""
    rng = np.random.default_rng(3)
    q0 = grasps[:10]
    q = q0 + rng.normal(scale=0.02, size=q0.shape)
    K_bracket = kretschmann_task(q).K
    for qi, q0i, Ki in zip(q, q0, K_bracket, strict=True):
        K_from_q0 = kretschmann_task_autodiff(qi[None], q0=q0i).K[0]
        K_from_q = kretschmann_task_autodiff(qi[None], q0=qi).K[0]
        assert abs(K_from_q0 - Ki) / Ki < 1e-10
        assert abs(K_from_q - Ki) / Ki < 1e-10
        f = make_residual12(kinematics.X_LR(q0i))
        assert np.linalg.norm(f(torch.as_tensor(qi)).numpy()) > 1e-4  # really off M


def _normal_offsets(q0, pos_offset):
    """Points q0 + s n along a unit normal n, with s set for the given TCP position error."""
    J, _ = task_derivatives(q0[None])
    _, _, Vt = np.linalg.svd(J[0])
    n = Vt[:6].T @ np.array([1.0, -0.5, 0.3, 0.2, 0.1, -0.4])
    n /= np.linalg.norm(n)
    X0 = kinematics.X_LR(q0)
    probe = pose_error(X0, kinematics.X_LR(q0 + 1e-6 * n))[0] / 1e-6
    return [q0 + (p / probe) * n for p in pos_offset]


def test_level_set_value_near_the_manifold_converges_at_first_order(grasps):
    """K(level set through q) - K(M at q's foot point) as the offset shrinks from 1 mm.

    The issue (and the paper) expect a quadratic decrease; K is a smooth ambient field, so
    the difference is first order in the offset unless grad K happens to be tangent
    (docs/specs/curvature.md §7 measures the same). The observed order is asserted.
    """
    offsets = 1e-3 * 0.5 ** np.arange(5)  # 1 mm down to 62.5 um
    for q0 in grasps[:20]:
        K0 = kretschmann_task(q0[None]).K[0]
        pts = np.array(_normal_offsets(q0, offsets))
        X0 = kinematics.X_LR(q0)
        np.testing.assert_allclose(
            pose_error(X0, kinematics.X_LR_batch(pts))[0], offsets, rtol=1e-2
        )
        dK = np.abs(kretschmann_task(pts).K - K0) / K0
        assert dK[0] < 1e-2  # 1 mm off M changes K by under 1 %
        order = np.log2(dK[:-1] / dK[1:])
        np.testing.assert_allclose(order, 1.0, atol=0.1)  # observed 0.93-1.01 on 100 grasps


def test_curvature_along_trajectory(grasps):
    q0 = grasps[0]
    rng = np.random.default_rng(4)
    traj = q0 + np.cumsum(rng.normal(scale=1e-3, size=(30, 14)), axis=0)
    traj[0] = q0
    out = curvature_along_trajectory(traj, q0)
    assert out.K.shape == (30,) and not out.singular.any()
    assert out.pos_err[0] < 1e-12 and out.rot_err[0] < 1e-7
    pos, rot = pose_error(kinematics.X_LR(q0), kinematics.X_LR_batch(traj))
    np.testing.assert_allclose(out.pos_err, pos, atol=1e-15)
    np.testing.assert_allclose(out.K, kretschmann_task_autodiff(traj).K, rtol=1e-10)
    d = out.to_dict()
    assert set(d) == {"K", "sigma_ratio", "singular", "pos_err", "rot_err"}
    assert isinstance(d["K"][0], float)


def test_minimal_residual_with_smooth_log_agrees_on_the_manifold(grasps):
    """f6 at q0 itself (rotation angle exactly 0, where arccos-based logs give NaN)."""
    q = grasps[:40]
    K12 = kretschmann_task(q).K
    K6 = np.array([kretschmann_task_autodiff(qi[None], q0=qi, residual="f6").K[0] for qi in q[:10]])
    assert np.all(np.isfinite(K6))
    np.testing.assert_allclose(K6, K12[:10], rtol=1e-10)
    # Off the manifold, the chart centred at another grasp's X0 still gives the level set.
    rng = np.random.default_rng(5)
    q_off = q + rng.normal(scale=0.03, size=q.shape)
    K6_off = kretschmann_task_autodiff(q_off, q0=q[0], residual="f6").K
    np.testing.assert_allclose(K6_off, kretschmann_task(q_off).K, rtol=1e-10)


def test_smooth_log_matches_project_so3_log_and_is_finite_at_identity():
    rng = np.random.default_rng(6)
    for w in [
        np.zeros(3),
        1e-6 * rng.normal(size=3),
        0.3 * rng.normal(size=3),
        np.array([0, 0, 1.5]),
    ]:
        R = torch.as_tensor(so3_exp(w))
        np.testing.assert_allclose(so3_log_smooth(R).numpy(), w, atol=1e-15)

    def log_exp(v):
        z = torch.zeros((), dtype=v.dtype)
        hat = torch.stack([z, -v[2], v[1], v[2], z, -v[0], -v[1], v[0], z]).reshape(3, 3)
        return so3_log_smooth(torch.linalg.matrix_exp(hat))

    v0 = torch.zeros(3, dtype=torch.float64)  # log(exp(v)) = v: Jacobian I, Hessian 0
    np.testing.assert_allclose(torch.func.jacfwd(log_exp)(v0).numpy(), np.eye(3), atol=1e-14)
    H = torch.func.jacfwd(torch.func.jacfwd(log_exp))(v0).numpy()
    np.testing.assert_allclose(H, 0.0, atol=1e-12)
