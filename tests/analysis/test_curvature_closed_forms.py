"""Kretschmann scalar against closed forms (docs/specs/curvature.md §8)."""

import numpy as np
import pytest
import torch

from worker.analysis.autodiff import jacobian_hessian, kretschmann_autodiff
from worker.analysis.curvature import (
    effective_radius,
    kretschmann,
    kretschmann_from_sff,
    kretschmann_single,
    riemann_from_sff,
    second_fundamental_form,
)

torch.set_num_threads(1)
RTOL = 1e-8


def sphere_points(rng, d, radius, count):
    x = rng.normal(size=(count, d + 1))
    return radius * x / np.linalg.norm(x, axis=1, keepdims=True)


def sphere_K(d, radius):
    return 2.0 * d * (d - 1) / radius**4


@pytest.mark.parametrize("d", [2, 3, 5])
@pytest.mark.parametrize("radius", [0.3, 1.0, 2.7])
def test_sphere_analytic_derivatives(d, radius):
    """f = |x|^2 - r^2 with J = 2x, H = 2I written by hand (no autodiff)."""
    x = sphere_points(np.random.default_rng(d), d, radius, 20)
    J = 2.0 * x[:, None, :]
    H = np.broadcast_to(2.0 * np.eye(d + 1), (20, 1, d + 1, d + 1))
    res = kretschmann(J, H)
    np.testing.assert_allclose(res.K, sphere_K(d, radius), rtol=RTOL)
    assert np.all(res.rank == 1) and np.all(res.dim == d)


SPHERE_FORMS = {
    "quadratic": lambda r: lambda x: (x @ x - r**2)[None],
    "norm": lambda r: lambda x: (torch.sqrt(x @ x) - r)[None],
    "redundant": lambda r: (
        lambda x: torch.stack(
            [x @ x - r**2, 2 * (x @ x - r**2), torch.sin(x @ x - r**2), (x @ x - r**2) ** 2]
        )
    ),
    "reparam": lambda r: (
        lambda x: ((x @ x - r**2) + (x @ x - r**2) ** 2 + torch.exp(x @ x - r**2) - 1)[None]
    ),
}


@pytest.mark.parametrize("form", sorted(SPHERE_FORMS))
@pytest.mark.parametrize("d", [2, 3, 5])
@pytest.mark.parametrize("radius", [0.5, 1.0, 3.0])
def test_sphere_any_defining_function(form, d, radius):
    """Rescaled, reparametrised and redundant defining functions give the same K."""
    x = sphere_points(np.random.default_rng(7 * d), d, radius, 8)
    res = kretschmann_autodiff(SPHERE_FORMS[form](radius), x)
    np.testing.assert_allclose(res.K, sphere_K(d, radius), rtol=RTOL)
    assert np.all(res.rank == 1)


@pytest.mark.parametrize("scale", [1e-3, 1.0, 1e4])
def test_invariant_to_rescaling_f(scale):
    x = sphere_points(np.random.default_rng(1), 3, 1.3, 6)
    res = kretschmann_autodiff(lambda q: scale * (q @ q - 1.69)[None], x)
    np.testing.assert_allclose(res.K, sphere_K(3, 1.3), rtol=RTOL)


def test_off_manifold_point_gives_level_set_through_it():
    x = sphere_points(np.random.default_rng(2), 3, 1.7, 6)  # |x| = 1.7, level set of r = 1
    res = kretschmann_autodiff(lambda q: (q @ q - 1.0)[None], x)
    np.testing.assert_allclose(res.K, sphere_K(3, 1.7), rtol=RTOL)


@pytest.mark.parametrize(("k", "l"), [(1, 1), (1, 3), (2, 2), (3, 1)])
def test_cylinder(k, l):
    """S^k(r) x R^l: K = 2k(k-1)/r^4, 0 for the circular cylinder."""
    rng = np.random.default_rng(k + 10 * l)
    radius = 0.8
    x = np.concatenate([sphere_points(rng, k, radius, 10), rng.normal(size=(10, l))], axis=1)
    res = kretschmann_autodiff(lambda q: (q[: k + 1] @ q[: k + 1] - radius**2)[None], x)
    np.testing.assert_allclose(res.K, sphere_K(k, radius), rtol=RTOL, atol=1e-12)


def test_clifford_torus_is_flat_with_nonzero_II():
    a, b = 0.7, 1.9
    th = np.random.default_rng(3).uniform(0, 2 * np.pi, size=(12, 2))
    x = np.stack(
        [a * np.cos(th[:, 0]), a * np.sin(th[:, 0]), b * np.cos(th[:, 1]), b * np.sin(th[:, 1])],
        axis=1,
    )
    J, H = jacobian_hessian(
        lambda q: torch.stack([q[0] ** 2 + q[1] ** 2 - a**2, q[2] ** 2 + q[3] ** 2 - b**2]), x
    )
    res = kretschmann(J, H)
    assert np.all(res.rank == 2)
    np.testing.assert_allclose(res.K, 0.0, atol=1e-12)
    sff = second_fundamental_form(J, H, 2)
    assert np.all(np.abs(sff.A).max(axis=(1, 2, 3)) > 0.5 / b)


def test_product_of_spheres():
    p, k, a, b = 2, 3, 0.9, 1.4
    rng = np.random.default_rng(4)
    x = np.concatenate([sphere_points(rng, p, a, 6), sphere_points(rng, k, b, 6)], axis=1)

    def f(q):
        return torch.stack([q[: p + 1] @ q[: p + 1] - a**2, q[p + 1 :] @ q[p + 1 :] - b**2])

    res = kretschmann_autodiff(f, x)
    np.testing.assert_allclose(res.K, sphere_K(p, a) + sphere_K(k, b), rtol=RTOL)


def test_torus_of_revolution_gaussian_curvature():
    """K = 4 K_G^2, K_G = cos(t) / (a (R + a cos t)), which changes sign on the torus."""
    R, a = 2.0, 0.6
    rng = np.random.default_rng(5)
    t, p = rng.uniform(0, 2 * np.pi, 40), rng.uniform(0, 2 * np.pi, 40)
    x = np.stack(
        [(R + a * np.cos(t)) * np.cos(p), (R + a * np.cos(t)) * np.sin(p), a * np.sin(t)], 1
    )

    def f(q):
        return ((torch.sqrt(q[0] ** 2 + q[1] ** 2) - R) ** 2 + q[2] ** 2 - a**2)[None]

    J, H = jacobian_hessian(f, x)
    K_G = np.cos(t) / (a * (R + a * np.cos(t)))
    np.testing.assert_allclose(kretschmann(J, H).K, 4 * K_G**2, rtol=RTOL, atol=1e-14)
    # Sign convention: R_1221 is the sectional curvature, which is K_G here.
    Rt = riemann_from_sff(second_fundamental_form(J, H, 1).A)
    np.testing.assert_allclose(Rt[:, 0, 1, 1, 0], K_G, rtol=RTOL, atol=1e-14)


def test_rotated_translated_ellipsoid():
    axes = np.array([0.5, 1.2, 2.0])
    rng = np.random.default_rng(6)
    Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    c = np.array([0.3, -1.0, 2.0])
    y = sphere_points(rng, 2, 1.0, 30) * axes  # body-frame points on the ellipsoid
    x = y @ Q.T + c
    Qt, ct, at = (torch.as_tensor(v) for v in (Q, c, axes))

    def f(q):
        yb = Qt.T @ (q - ct)
        return (((yb / at) ** 2).sum() - 1.0)[None]

    K_G = 1.0 / (np.prod(axes) ** 2 * ((y**2 / axes**4).sum(axis=1)) ** 2)
    np.testing.assert_allclose(kretschmann_autodiff(f, x).K, 4 * K_G**2, rtol=RTOL)


def test_saddle_sign_and_value():
    xy = np.random.default_rng(8).uniform(-1.5, 1.5, size=(20, 2))
    x = np.column_stack([xy, xy[:, 0] * xy[:, 1]])
    J, H = jacobian_hessian(lambda q: (q[2] - q[0] * q[1])[None], x)
    w = 1 + (xy**2).sum(axis=1)
    np.testing.assert_allclose(kretschmann(J, H).K, 4 / w**4, rtol=RTOL)
    Rt = riemann_from_sff(second_fundamental_form(J, H, 1).A)
    np.testing.assert_allclose(Rt[:, 0, 1, 1, 0], -1 / w**2, rtol=RTOL)


@pytest.mark.parametrize("rows", ["all9", "upper6"])
def test_so3_in_frobenius_metric(rows):
    """SO(3) in R^9 is locally a round S^3 of radius 2 sqrt(2): K = 3/16 (rank 6)."""
    rng = np.random.default_rng(9)
    Rs = np.linalg.qr(rng.normal(size=(10, 3, 3)))[0]
    Rs[np.linalg.det(Rs) < 0] *= -1
    iu = np.triu_indices(3)

    def f(q):
        M = q.reshape(3, 3)
        G = M.T @ M - torch.eye(3, dtype=q.dtype)
        return G.reshape(-1) if rows == "all9" else G[iu]

    res = kretschmann_autodiff(f, Rs.reshape(10, 9))
    assert np.all(res.rank == 6)
    np.testing.assert_allclose(res.K, 3.0 / 16.0, rtol=RTOL)


def test_riemann_symmetries_and_bianchi():
    rng = np.random.default_rng(11)
    A = rng.normal(size=(5, 3, 4, 4))
    A = A + np.swapaxes(A, -1, -2)
    Rt = riemann_from_sff(A)
    np.testing.assert_allclose(Rt, -np.swapaxes(Rt, 1, 2), atol=1e-13)
    np.testing.assert_allclose(Rt, -np.swapaxes(Rt, 3, 4), atol=1e-13)
    np.testing.assert_allclose(Rt, np.transpose(Rt, (0, 3, 4, 1, 2)), atol=1e-13)
    bianchi = Rt + np.transpose(Rt, (0, 2, 3, 1, 4)) + np.transpose(Rt, (0, 3, 1, 2, 4))
    np.testing.assert_allclose(bianchi, 0.0, atol=1e-13)
    # The trace formula equals the squared norm of the full tensor.
    np.testing.assert_allclose(kretschmann_from_sff(A), (Rt**2).sum(axis=(1, 2, 3, 4)), rtol=1e-12)


def test_redundant_rows_via_linear_combination():
    """Appending linear combinations of rows (rank stays 2) leaves K unchanged."""
    rng = np.random.default_rng(12)
    a, b = 0.9, 1.4
    x = np.concatenate([sphere_points(rng, 2, a, 5), sphere_points(rng, 2, b, 5)], axis=1)
    C = torch.as_tensor(rng.normal(size=(5, 2)))

    def base(q):
        return torch.stack([q[:3] @ q[:3] - a**2, q[3:] @ q[3:] - b**2])

    res = kretschmann_autodiff(lambda q: torch.cat([base(q), C @ base(q)]), x)
    assert np.all(res.rank == 2)
    assert np.all(res.gap_ratio < 1e-12)
    np.testing.assert_allclose(res.K, sphere_K(2, a) + sphere_K(2, b), rtol=RTOL)


def test_mixed_ranks_in_one_batch():
    """Points of rank 2 (Clifford torus) and rank 1 (sphere, duplicated row) together."""
    a, b = 0.7, 1.9
    th = np.random.default_rng(13).uniform(0, 2 * np.pi, size=(4, 2))
    torus = np.stack(
        [a * np.cos(th[:, 0]), a * np.sin(th[:, 0]), b * np.cos(th[:, 1]), b * np.sin(th[:, 1])],
        axis=1,
    )
    sphere = sphere_points(np.random.default_rng(14), 3, 1.5, 4)
    Jt, Ht = jacobian_hessian(
        lambda q: torch.stack([q[0] ** 2 + q[1] ** 2 - a**2, q[2] ** 2 + q[3] ** 2 - b**2]), torus
    )
    Js, Hs = jacobian_hessian(lambda q: torch.stack([q @ q - 2.25, 3 * (q @ q - 2.25)]), sphere)
    res = kretschmann(np.concatenate([Jt, Js]), np.concatenate([Ht, Hs]))
    np.testing.assert_array_equal(res.rank, [2] * 4 + [1] * 4)
    np.testing.assert_allclose(res.K[:4], 0.0, atol=1e-12)
    np.testing.assert_allclose(res.K[4:], sphere_K(3, 1.5), rtol=RTOL)
    np.testing.assert_allclose(effective_radius(res.K[4:], 3), 1.5, rtol=1e-8)


def test_single_point_path_matches_closed_form():
    x = sphere_points(np.random.default_rng(15), 5, 0.8, 3)
    J, H = jacobian_hessian(SPHERE_FORMS["redundant"](0.8), x)
    for Ji, Hi in zip(J, H, strict=True):
        assert kretschmann_single(Ji, Hi, 1) == pytest.approx(sphere_K(5, 0.8), rel=RTOL)
        k_batched = kretschmann(Ji, Hi).K
        assert k_batched == pytest.approx(sphere_K(5, 0.8), rel=RTOL)
