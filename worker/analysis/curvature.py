"""Kretschmann scalar of an implicitly defined submanifold f(q) = c (docs/specs/curvature.md §2-5).

Pure numpy, batched over configurations. Inputs are the Jacobian J (B, m, n) and the
Hessians H (B, m, n, n) with ``H[b, k, i, j] = d^2 f_k / dq_i dq_j`` (any layout that is
symmetric on the tangent space works: the form is symmetrised here). The metric on M is
the one induced by the Euclidean metric of R^n (docs/specs/curvature.md §1), so K is in [q]^-4.

Route: SVD of J -> orthonormal tangent basis E and normal basis -> second fundamental
form A^a_ij = -sum_k U_ka / s_a * e_i^T H_k e_j -> Gauss equation -> K.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

TAU_FLOAT64 = 1e-9
"""Relative singular-value threshold for the rank decision in float64 (curvature.md §2)."""
TAU_FLOAT32 = 1e-4
"""The same for float32-derived Jacobians (numpy's old rcond=1e-15 gives garbage there)."""


@dataclass(frozen=True)
class SecondFundamentalForm:
    """Second fundamental form in orthonormal frames, for one rank r.

    A: (B, r, d, d) normal components A^a_ij, symmetric in (i, j).
    E: (B, n, d) orthonormal tangent basis; N: (B, n, r) orthonormal normal basis.
    sigma: (B, min(m, n)) singular values of J, descending.
    """

    A: np.ndarray
    E: np.ndarray
    N: np.ndarray
    sigma: np.ndarray

    @property
    def rank(self) -> int:
        return self.A.shape[1]


@dataclass(frozen=True)
class CurvatureResult:
    """Kretschmann scalar per configuration with rank diagnostics.

    K: (B,) Kretschmann scalar; rank: (B,) rank used; dim: (B,) manifold dimension n - r;
    sigma_ratio: (B,) s_r / s_1 (how far from a singularity); gap_ratio: (B,) s_{r+1} / s_1
    (0 when r = min(m, n); how clean the rank decision was).
    """

    K: np.ndarray
    rank: np.ndarray
    dim: np.ndarray
    sigma_ratio: np.ndarray
    gap_ratio: np.ndarray


def _svd_bases(J: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Full SVD of J (B, m, n): U (B, m, m), sigma (B, min(m, n)), V (B, n, n)."""
    U, s, Vt = np.linalg.svd(J, full_matrices=True)
    return U, s, np.swapaxes(Vt, -1, -2)


def decide_rank(sigma: np.ndarray, tau: float = TAU_FLOAT64) -> np.ndarray:
    """Rank per configuration from singular values (B, p): count of s_i > tau * s_1."""
    s1 = sigma[..., :1]
    return np.sum(sigma > tau * s1, axis=-1)


def second_fundamental_form(
    J: np.ndarray, H: np.ndarray, rank: int, svd: tuple | None = None
) -> SecondFundamentalForm:
    """II of f^-1(c) at a batch of points that all have rank ``rank``.

    J: (B, m, n); H: (B, m, n, n), need only be symmetric on T (it is symmetrised after the
    restriction to T, which covers analytic "Hessians" dJ). Uses the exact normal solution
    II(u, v) = -J^+ H[u, v] (docs/specs/curvature.md §3), so redundant rows are harmless once the
    rank is right.
    """
    U, s, V = svd if svd is not None else _svd_bases(J)
    n = J.shape[-1]
    r = int(rank)
    if not 0 < r <= min(J.shape[-2], n):
        raise ValueError(f"rank {r} out of range for J of shape {J.shape[-2:]}")
    E = V[:, :, r:]  # (B, n, d)
    N = V[:, :, :r]  # (B, n, r)
    B, m = J.shape[0], J.shape[1]
    W = U[:, :, :r] / s[:, None, :r]  # (B, m, r): columns U_a / s_a
    # Contract the rows first (sum_k W_ka H_k), then restrict to T and symmetrise there.
    Hw = (np.swapaxes(W, 1, 2) @ H.reshape(B, m, n * n)).reshape(B, r, n, n)
    A = np.swapaxes(E, 1, 2)[:, None] @ Hw @ E[:, None]  # (B, r, d, d)
    A = -0.5 * (A + np.swapaxes(A, -1, -2))
    return SecondFundamentalForm(A=A, E=E, N=N, sigma=s)


def kretschmann_from_sff(A: np.ndarray) -> np.ndarray:
    """K = 2 sum_ab [tr(A^a A^b)^2 - tr(A^a A^b A^a A^b)] for symmetric A (B, r, d, d) -> (B,).

    The two squared Gauss terms are equal after relabelling (docs/specs/curvature.md §5); cost
    O(r^2 d^3) without forming the d^4 Riemann tensor.
    """
    B, r, d = A.shape[:3]
    Af = A.reshape(B, r, d * d)
    G = Af @ np.swapaxes(Af, 1, 2)  # (B, r, r): tr(A^a A^b) for symmetric A^a
    M = (A[:, :, None] @ A[:, None, :]).reshape(B, r * r, d, d)  # A^a A^b
    cross = np.einsum("bxij,bxji->b", M, M)  # sum_ab tr(A^a A^b A^a A^b)
    return 2.0 * (np.sum(G * G, axis=(1, 2)) - cross)


def riemann_from_sff(A: np.ndarray) -> np.ndarray:
    """Riemann tensor R_ijkl = sum_a (A^a_il A^a_jk - A^a_ik A^a_jl), (B, d, d, d, d).

    Lee's convention: sectional curvature K(e_i, e_j) = R_ijji. For tests and small d.
    """
    t1 = np.einsum("bail,bajk->bijkl", A, A, optimize=True)
    t2 = np.einsum("baik,bajl->bijkl", A, A, optimize=True)
    return t1 - t2


def kretschmann(
    J: np.ndarray, H: np.ndarray, rank: int | None = None, tau: float = TAU_FLOAT64
) -> CurvatureResult:
    """Kretschmann scalar of the level sets of f at a batch of points.

    J: (B, m, n) or (m, n); H: (B, m, n, n) or (m, n, n). ``rank`` fixes the rank (r = 6 for
    the bimanual constraint); otherwise it is decided per point with s_i > tau * s_1.
    Points of different rank are processed in groups. A point of rank n (a 0-dimensional
    level set) gets K = 0.
    """
    single = J.ndim == 2
    if single:
        J, H = J[None], H[None]
    J = np.asarray(J, dtype=np.float64)
    H = np.asarray(H, dtype=np.float64)
    B, _, n = J.shape
    U, s, V = _svd_bases(J)
    ranks = np.full(B, int(rank)) if rank is not None else decide_rank(s, tau)
    K = np.zeros(B)
    for r in np.unique(ranks):
        if r == 0 or r >= n:
            continue
        if np.all(ranks == r):  # common case: no copies
            K = kretschmann_from_sff(second_fundamental_form(J, H, int(r), (U, s, V)).A)
            break
        idx = np.nonzero(ranks == r)[0]
        sff = second_fundamental_form(J[idx], H[idx], int(r), svd=(U[idx], s[idx], V[idx]))
        K[idx] = kretschmann_from_sff(sff.A)
    p = s.shape[-1]
    rows = np.arange(B)
    s1 = np.where(s[:, 0] > 0, s[:, 0], 1.0)
    sigma_ratio = np.where(ranks > 0, s[rows, np.clip(ranks - 1, 0, p - 1)] / s1, 0.0)
    gap_ratio = np.where(ranks < p, s[rows, np.clip(ranks, 0, p - 1)] / s1, 0.0)
    res = CurvatureResult(
        K=K, rank=ranks, dim=n - ranks, sigma_ratio=sigma_ratio, gap_ratio=gap_ratio
    )
    if single:
        return CurvatureResult(**{k: v[0] for k, v in res.__dict__.items()})
    return res


def effective_radius(K: np.ndarray, dim: int) -> np.ndarray:
    """Radius of the round d-sphere with the same K: (2d(d-1)/K)^(1/4) (curvature.md §5)."""
    with np.errstate(divide="ignore"):
        return (2.0 * dim * (dim - 1) / np.asarray(K)) ** 0.25


def kretschmann_single(J: np.ndarray, H: np.ndarray, rank: int) -> float:
    """Low-overhead K for one point: J (m, n), H (m, n, n), known rank (docs/specs/curvature.md §9).

    Same mathematics as ``kretschmann``; matmuls on small 2-D/3-D arrays only, because the
    batched einsum path is overhead-bound at batch size 1.
    """
    U, s, Vt = np.linalg.svd(J)
    r = int(rank)
    E = Vt[r:].T  # (n, d)
    d = E.shape[1]
    HE = E.T @ (H + np.swapaxes(H, -1, -2)) @ E  # (m, d, d), 2x the symmetrised form
    W = U[:, :r] / (-2.0 * s[:r])  # folds the 1/2 and the minus sign of II
    A = (W.T @ HE.reshape(HE.shape[0], d * d)).reshape(r, d, d)
    Af = A.reshape(r, d * d)
    G = Af @ Af.T  # tr(A^a A^b) for symmetric A
    M = A[:, None] @ A[None]  # (r, r, d, d)
    return float(2.0 * (np.sum(G * G) - np.sum(M * np.swapaxes(M, -1, -2))))
