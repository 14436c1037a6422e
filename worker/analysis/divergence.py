"""Gaussian KDEs per outcome and their three-way equal-weight Jensen-Shannon divergence.

docs/specs/statistics.md §2-3. One 1-D Gaussian KDE per group, Scott's rule h = s * n^(-1/5) (s with
ddof = 1, as scipy.stats.gaussian_kde), evaluated as log densities (logsumexp), never in
linear space (they underflow for separated groups). JS in nats is the integral of

    sum_i w_i p_i (log p_i - log m) = m * KL(a || w),  a_i = w_i p_i / m,

which is pointwise in [0, m ln k]; the quadrature weights are positive, so the result is
>= 0 exactly and <= ln k times the quadrature of m (1 up to rounding). No clipping.

Quadrature: composite Simpson on a piecewise-uniform grid. The line is cut where groups
become active (within 9 h_g of one of their values: beyond that a kernel is < e^-40 of its
peak); each piece has spacing <= (smallest active h) / 10 and pieces where no group is
active are skipped. One uniform grid would need spacing h_min / 10 over the whole range,
which explodes when one group holds an outlier (a rollout near a singularity) and another
is narrow: 10^5 points here against ~10^3.

Integration error: reported as |JS - JS_coarse|, the same Simpson rule on every other
point of each piece. Checked against adaptive quadrature (tests: agreement ~1e-12).

Finite-sample bias: KDE-JS is biased upward for small groups (~0.02 nats with no real
difference at sizes 120/50/30), so ``permutation_test`` gives a p-value beside each value.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

TAIL_WIDTHS = 9.0
SPACING_PER_H = 10.0
NULL_SPACING_PER_H = 5.0  # permutation null: JS to ~1e-6, plenty to rank permutations
MIN_GROUP = 5  # groups smaller than this are flagged (docs/specs/statistics.md §2)
_LOG_2PI_HALF = 0.5 * np.log(2.0 * np.pi)


class DegenerateGroupError(ValueError):
    """A group has fewer than 2 values or zero variance: its KDE is undefined."""


def logsumexp(a: np.ndarray, axis: int) -> np.ndarray:
    """log sum exp along ``axis`` for finite input (scipy's is ~10x slower on big arrays)."""
    m = np.max(a, axis=axis, keepdims=True)
    return np.squeeze(m, axis=axis) + np.log(np.sum(np.exp(a - m), axis=axis))


def scott_bandwidth(v: np.ndarray) -> float:
    """Kernel standard deviation h = s n^(-1/5), s the ddof=1 std of v (n,)."""
    v = np.asarray(v, dtype=float)
    if v.size < 2:
        raise DegenerateGroupError(f"KDE needs at least 2 values, got {v.size}")
    s = float(np.std(v, ddof=1))
    if not s > 0:
        raise DegenerateGroupError("KDE of a constant group is undefined (zero variance)")
    return s * v.size ** (-0.2)


def kde_logpdf(v: np.ndarray, h: float | np.ndarray, x: np.ndarray) -> np.ndarray:
    """log of the Gaussian KDE of data v (..., n) with bandwidth h (...) at x (G,) or (..., G).

    Batched over leading axes: returns (..., G).
    """
    v = np.asarray(v, dtype=float)
    h = np.asarray(h, dtype=float)[..., None, None]
    z = (np.asarray(x)[..., None, :] - v[..., :, None]) / h  # (..., n, G)
    log_norm = np.log(v.shape[-1]) + np.log(h[..., 0, :]) + _LOG_2PI_HALF
    return logsumexp(-0.5 * z * z, axis=-2) - log_norm


def js_integrand(lp: np.ndarray) -> np.ndarray:
    """Equal-weight JS integrand from log densities lp (..., k, G) -> (..., G)."""
    k = lp.shape[-2]
    lm = logsumexp(lp, axis=-2) - np.log(k)  # log mixture
    return np.sum(np.exp(lp) * (lp - lm[..., None, :]), axis=-2) / k


def _active_intervals(v: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """Merged intervals (starts, ends) of the union of [v_j - 9h, v_j + 9h]."""
    v = np.sort(v)
    a, b = v - TAIL_WIDTHS * h, v + TAIL_WIDTHS * h
    start = np.r_[True, a[1:] > b[:-1]]
    end = np.r_[start[1:], True]
    return a[start], b[end]


@dataclass(frozen=True)
class QuadratureGrid:
    """Points x (G,) with composite Simpson weights (fine, and coarse on every other point).

    Piece endpoints appear once per piece (duplicates carry their own weights).
    """

    x: np.ndarray
    w_fine: np.ndarray
    w_coarse: np.ndarray


def quadrature_grid(
    groups: Sequence[np.ndarray], h: np.ndarray, per_h: float = SPACING_PER_H
) -> QuadratureGrid:
    """Piecewise-uniform Simpson grid covering every group's support (see module doc)."""
    ivals = [_active_intervals(g, hg) for g, hg in zip(groups, h, strict=True)]
    bp = np.unique(np.concatenate([np.concatenate(iv) for iv in ivals]))
    lo, hi = bp[:-1], bp[1:]
    mid = 0.5 * (lo + hi)
    seg_h = np.full(mid.shape, np.inf)
    for (a, b), hg in zip(ivals, h, strict=True):
        i = np.searchsorted(a, mid, side="right") - 1
        active = (i >= 0) & (mid < b[np.clip(i, 0, None)])
        seg_h = np.where(active, np.minimum(seg_h, hg), seg_h)
    keep = np.isfinite(seg_h)
    lo, hi, seg_h = lo[keep], hi[keep], seg_h[keep]
    n = 4 * np.ceil(per_h * (hi - lo) / seg_h / 4.0).astype(int)  # subintervals, multiple of 4
    n = np.maximum(n, 4)
    counts = n + 1
    seg = np.repeat(np.arange(n.size), counts)
    j = np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts)
    dx = ((hi - lo) / n)[seg]
    nj = n[seg]
    x = np.where(j == nj, hi[seg], lo[seg] + j * dx)
    ends = (j == 0) | (j == nj)
    w_fine = dx / 3.0 * np.where(ends, 1.0, np.where(j % 2 == 1, 4.0, 2.0))
    w_coarse = (
        2.0
        * dx
        / 3.0
        * np.where(j % 2 == 1, 0.0, np.where(ends, 1.0, np.where(j % 4 == 2, 4.0, 2.0)))
    )
    return QuadratureGrid(x=x, w_fine=w_fine, w_coarse=w_coarse)


@dataclass(frozen=True)
class JSResult:
    """JS divergence (nats, in [0, ln k]) of k groups.

    integration_error: |JS - JS_coarse| (module doc); n_points: quadrature points used;
    bandwidths, sizes: (k,).
    """

    js: float
    integration_error: float
    n_points: int
    bandwidths: np.ndarray
    sizes: np.ndarray


def js_divergence(groups: Sequence[np.ndarray], per_h: float = SPACING_PER_H) -> JSResult:
    """Equal-weight JS divergence (nats) of the Scott-rule KDEs of the groups (each (n_i,)).

    Raises DegenerateGroupError for a group with < 2 values or zero variance.
    """
    groups = [np.asarray(g, dtype=float).ravel() for g in groups]
    h = np.array([scott_bandwidth(g) for g in groups])
    grid = quadrature_grid(groups, h, per_h)
    lp = np.stack([kde_logpdf(g, hg, grid.x) for g, hg in zip(groups, h, strict=True)])
    f = js_integrand(lp)
    fine, coarse = f @ grid.w_fine, f @ grid.w_coarse
    return JSResult(
        js=float(fine),
        integration_error=float(abs(fine - coarse)),
        n_points=int(grid.x.size),
        bandwidths=h,
        sizes=np.array([g.size for g in groups]),
    )


def kde_curves(groups: Sequence[np.ndarray], n_points: int = 257) -> tuple[np.ndarray, np.ndarray]:
    """For plotting: uniform x (G,) over the data +- 3 h_max and densities (k, G)."""
    groups = [np.asarray(g, dtype=float).ravel() for g in groups]
    h = np.array([scott_bandwidth(g) for g in groups])
    allv = np.concatenate(groups)
    x = np.linspace(allv.min() - 3 * h.max(), allv.max() + 3 * h.max(), n_points)
    return x, np.exp(np.stack([kde_logpdf(g, hg, x) for g, hg in zip(groups, h, strict=True)]))


@dataclass(frozen=True)
class PermutationResult:
    """Permutation test of JS: p = (1 + #{JS_perm >= JS_obs}) / (n_valid + 1).

    js_obs: observed JS at the null's resolution; null: (n_perm,) permuted JS (NaN where a
    permuted group was degenerate); n_valid: finite null values; pvalue.
    """

    js_obs: float
    null: np.ndarray
    n_valid: int
    pvalue: float


def permutation_indices(n_perm: int, n: int, seed: int) -> np.ndarray:
    """(n_perm, n) independent uniform permutations of range(n), reproducible by seed."""
    return np.argsort(np.random.default_rng(seed).random((n_perm, n)), axis=1)


def _bandwidths(V: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """Scott bandwidths (b, k) of the groups V[:, edges[i]:edges[i+1]], NaN if degenerate."""
    hs = []
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        n = b - a
        s = np.std(V[:, a:b], axis=1, ddof=1) if n > 1 else np.zeros(V.shape[0])
        hs.append(np.where(s > 0, s * n ** (-0.2), np.nan))
    return np.stack(hs, axis=1)


def _js_rows(V: np.ndarray, H: np.ndarray, edges: np.ndarray, per_h: float) -> np.ndarray:
    """JS of each row's grouping (b,), grids padded to a common length with zero weight."""
    grids = [
        quadrature_grid([v[a:b] for a, b in zip(edges[:-1], edges[1:], strict=True)], h, per_h)
        for v, h in zip(V, H, strict=True)
    ]
    G = max(g.x.size for g in grids)
    X = np.stack([np.pad(g.x, (0, G - g.x.size), mode="edge") for g in grids])
    Wt = np.stack([np.pad(g.w_fine, (0, G - g.x.size)) for g in grids])
    lp = np.stack(
        [
            kde_logpdf(V[:, a:b], H[:, i], X)
            for i, (a, b) in enumerate(zip(edges[:-1], edges[1:], strict=True))
        ],
        axis=1,
    )  # (b, k, G)
    return np.einsum("bg,bg->b", js_integrand(lp), Wt)


def permutation_test(
    groups: Sequence[np.ndarray],
    n_perm: int = 999,
    seed: int = 0,
    per_h: float = NULL_SPACING_PER_H,
    chunk: int = 16,
) -> PermutationResult:
    """Permutation p-value of the k-group JS: shuffle labels, keep group sizes.

    Vectorised in chunks of permutations (one batched KDE evaluation per chunk, each
    permutation on its own quadrature grid). The observed value is recomputed at the same
    resolution, so observed and null are comparable (``per_h``: spacing h / per_h).
    """
    groups = [np.asarray(g, dtype=float).ravel() for g in groups]
    edges = np.cumsum([0, *[g.size for g in groups]])
    pooled = np.concatenate(groups)
    V = np.vstack([pooled[None, :], pooled[permutation_indices(n_perm, pooled.size, seed)]])
    H = _bandwidths(V, edges)  # (1 + n_perm, k); row 0: observed labelling
    if not np.all(np.isfinite(H[0])):
        raise DegenerateGroupError("an observed group is degenerate (n < 2 or constant)")
    rows = np.nonzero(np.all(np.isfinite(H), axis=1))[0]
    js = np.full(V.shape[0], np.nan)
    for start in range(0, rows.size, chunk):
        r = rows[start : start + chunk]
        js[r] = _js_rows(V[r], H[r], edges, per_h)
    null = js[1:]
    finite = null[np.isfinite(null)]
    p = (1.0 + np.sum(finite >= js[0] - 1e-12)) / (finite.size + 1.0)
    return PermutationResult(
        js_obs=float(js[0]), null=null, n_valid=int(finite.size), pvalue=float(p)
    )
