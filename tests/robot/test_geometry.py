"""SE(3)/SO(3) helpers against closed forms, scipy and pybullet conventions."""

from __future__ import annotations

import math

import numpy as np
import pybullet as pb
import pytest
from scipy.spatial.transform import Rotation

from worker.robot import fastse3, geometry


def _random_rotvec(rng, n, max_angle=math.pi):
    axis = rng.normal(size=(n, 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    return axis * rng.uniform(0, max_angle, (n, 1))


def test_so3_exp_log_against_scipy_and_edges():
    rng = np.random.default_rng(40)
    w = _random_rotvec(rng, 2000, math.pi - 1e-6)
    R = geometry.so3_exp(w)
    np.testing.assert_allclose(R, Rotation.from_rotvec(w).as_matrix(), atol=1e-14)
    np.testing.assert_allclose(geometry.so3_log(R), w, atol=1e-8)
    # angle 0, tiny, and close to / exactly pi (axis from the symmetric part)
    for th in (0.0, 1e-12, 1e-7, math.pi - 1e-10, math.pi):
        n = np.array([2.0, -1.0, 0.5]) / np.linalg.norm([2.0, -1.0, 0.5])
        R = Rotation.from_rotvec(n * th).as_matrix()
        w_log = geometry.so3_log(R)
        np.testing.assert_allclose(geometry.so3_exp(w_log), R, atol=1e-9)
        assert abs(np.linalg.norm(w_log) - th) < 1e-9


def test_se3_exp_log_round_trip_and_closed_form():
    rng = np.random.default_rng(41)
    xi = np.concatenate([rng.normal(size=(500, 3)), _random_rotvec(rng, 500, 3.0)], axis=1)
    X = geometry.se3_exp(xi)
    np.testing.assert_allclose(geometry.se3_log(X), xi, atol=1e-9)
    # pure translation and a screw about z: closed forms
    np.testing.assert_allclose(geometry.se3_exp([1.0, 2.0, 3.0, 0, 0, 0])[:3, 3], [1, 2, 3])
    Xz = geometry.se3_exp([0.0, 0.0, 0.5, 0.0, 0.0, math.pi / 2])
    np.testing.assert_allclose(Xz[:3, 3], [0, 0, 0.5], atol=1e-15)
    np.testing.assert_allclose(Xz[:3, :3], Rotation.from_euler("z", 90, degrees=True).as_matrix(),
                               atol=1e-15)  # fmt: skip
    np.testing.assert_allclose(geometry.se3_log(np.eye(4)), np.zeros(6), atol=0)


def test_pose_error_and_angle_known_values():
    X_A = geometry.make_transform(np.eye(3), [1.0, 2.0, 3.0])
    X_B = geometry.make_transform(Rotation.from_euler("x", 0.3).as_matrix(), [1.0, 2.0, 3.5])
    e_p, e_r = geometry.pose_error(X_A, X_B)
    assert abs(e_p - 0.5) < 1e-15 and abs(e_r - 0.3) < 1e-15
    # tiny angles stay accurate (no arccos cancellation)
    R = Rotation.from_rotvec([1e-12, 0, 0]).as_matrix()
    assert abs(geometry.so3_angle(np.eye(3), R) - 1e-12) < 1e-20
    # batched shapes
    Xs = np.stack([X_A, X_B, X_B])
    e_p, e_r = geometry.pose_error(Xs, Xs[::-1])
    assert e_p.shape == (3,) and e_r.shape == (3,)
    # the float path agrees
    fe = fastse3.pose_error(fastse3.from_matrix(X_A), fastse3.from_matrix(X_B))
    assert abs(fe[0] - 0.5) < 1e-15 and abs(fe[1] - 0.3) < 1e-15


def test_inverse_and_fastse3_composition():
    rng = np.random.default_rng(42)
    X = geometry.se3_exp(np.concatenate([rng.normal(size=(3, 3)), _random_rotvec(rng, 3)], 1))
    np.testing.assert_allclose(geometry.inverse(X) @ X, np.broadcast_to(np.eye(4), X.shape),
                               atol=1e-14)  # fmt: skip
    A, B = fastse3.from_matrix(X[0]), fastse3.from_matrix(X[1])
    np.testing.assert_allclose(fastse3.to_matrix(fastse3.compose(A, B)), X[0] @ X[1], atol=1e-15)
    np.testing.assert_allclose(fastse3.to_matrix(fastse3.inverse(A)), np.linalg.inv(X[0]),
                               atol=1e-14)  # fmt: skip
    np.testing.assert_allclose(fastse3.to_matrix(fastse3.inv_compose(A, B)),
                               np.linalg.inv(X[0]) @ X[1], atol=1e-14)  # fmt: skip


def test_rate_limit_steps_on_line_and_geodesic():
    A = fastse3.IDENTITY
    X_B = geometry.make_transform(Rotation.from_rotvec([0, 0, 1.0]).as_matrix(), [0.3, 0.4, 0.0])
    T, clamped = fastse3.rate_limit(A, fastse3.from_matrix(X_B), 0.1, 0.2)
    X = fastse3.to_matrix(T)
    assert clamped
    np.testing.assert_allclose(X[:3, 3], [0.06, 0.08, 0.0], atol=1e-15)
    np.testing.assert_allclose(geometry.so3_log(X[:3, :3]), [0, 0, 0.2], atol=1e-15)
    T2, clamped2 = fastse3.rate_limit(A, fastse3.from_matrix(X_B), 1.0, 2.0)
    assert not clamped2 and np.allclose(fastse3.to_matrix(T2), X_B, atol=0)


def test_quaternions_match_pybullet_convention():
    rng = np.random.default_rng(43)
    for w in _random_rotvec(rng, 100):
        R = geometry.so3_exp(w)
        q = geometry.matrix_to_quat_xyzw(R)
        R_pb = np.array(pb.getMatrixFromQuaternion(q.tolist())).reshape(3, 3)
        np.testing.assert_allclose(R_pb, R, atol=1e-6)  # pybullet returns float32 precision
        np.testing.assert_allclose(geometry.quat_xyzw_to_matrix(q), R, atol=1e-14)


def test_validators_name_the_argument():
    with pytest.raises(ValueError, match="X_foo.*shape"):
        geometry.as_transform(np.eye(3), "X_foo")
    bad = np.eye(4)
    bad[0, 1] = 0.1
    with pytest.raises(ValueError, match="X_foo.*orthonormal"):
        geometry.as_transform(bad, "X_foo")
    with pytest.raises(ValueError, match="X_foo.*NaN"):
        geometry.as_transform(np.full((4, 4), math.nan), "X_foo")
    with pytest.raises(ValueError, match="R_x.*reflection"):
        geometry.as_rotation(np.diag([1.0, 1.0, -1.0]), "R_x")
    with pytest.raises(ValueError, match="X_b.*bottom row"):
        geometry.as_transform(np.ones((4, 4)) * 0 + np.eye(4) + np.eye(4, k=-3), "X_b")
    with pytest.raises(ValueError, match="v.*shape"):
        geometry.as_vector(np.zeros(4), 3, "v")
    R = geometry.orthonormalize(np.eye(3) + 1e-4)
    geometry.as_rotation(R, "R")  # projected back onto SO(3)
