"""Rollout-cluster bootstrap intervals for pooled correlations (docs/specs/statistics.md §1).

Per-step samples within a rollout are strongly autocorrelated, so nominal p-values of the
pooled correlation overstate significance by orders of magnitude. Resampling whole
rollouts with replacement keeps the within-rollout dependence. Vectorised: a bootstrap
replicate is a weight vector (the multiplicity of each rollout), Pearson comes from
per-rollout sums (one matmul for all replicates), and Spearman from weighted average
ranks -- both equal to the statistic on the expanded (duplicated) sample, without
building it.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

CHUNK = 64  # replicates per vectorised pass (memory ~ CHUNK * N * 8 bytes per array)


@dataclass(frozen=True)
class BootstrapCI:
    """Percentile interval of a statistic over rollout-resampled replicates.

    estimate: the statistic on the original sample; low/high: percentile bounds;
    se: replicate standard deviation; n_boot: replicates drawn; n_valid: replicates where
    the statistic was defined (not constant); confidence: e.g. 0.95.
    """

    estimate: float | None
    low: float | None
    high: float | None
    se: float | None
    n_boot: int
    n_valid: int
    confidence: float

    def to_dict(self) -> dict:
        return asdict(self)


def weighted_ranks(x: np.ndarray, w: np.ndarray, inv: np.ndarray | None = None) -> np.ndarray:
    """Average ranks (ties averaged) of x (N,) in the sample where x_i appears w_i times.

    w: (b, N) nonnegative integer-valued weights -> (b, N) ranks (1-based), as
    scipy.stats.rankdata would give on the expanded sample. ``inv``: the inverse of
    np.unique(x), if already known.
    """
    if inv is None:
        inv = np.unique(x, return_inverse=True)[1]
    b, U = w.shape[0], int(inv.max()) + 1 if inv.size else 0
    idx = (inv[None, :] + U * np.arange(b)[:, None]).ravel()
    W = np.bincount(idx, weights=w.ravel(), minlength=b * U).reshape(b, U)
    rank_u = np.cumsum(W, axis=1) - 0.5 * (W - 1.0)
    return (
        rank_u[:, inv] if b == 1 else np.take_along_axis(rank_u, np.broadcast_to(inv, w.shape), 1)
    )


def rank_correlation_rows(rx: np.ndarray, ry: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Weighted Pearson of weighted ranks (b, N) -> (b,): Spearman of each replicate.

    Ranks of the expanded sample have mean (sum w + 1)/2 exactly, which centres them.
    """
    sw = w.sum(axis=1, keepdims=True)
    cx, cy = rx - 0.5 * (sw + 1.0), ry - 0.5 * (sw + 1.0)
    wx = w * cx
    sxy = np.einsum("bn,bn->b", wx, cy)
    sxx = np.einsum("bn,bn->b", wx, cx)
    syy = np.einsum("bn,bn->b", w * cy, cy)
    with np.errstate(invalid="ignore", divide="ignore"):
        r = sxy / np.sqrt(sxx * syy)
    return np.where((sxx > 0) & (syy > 0), r, np.nan)


def pearson_from_cluster_sums(counts: np.ndarray, sums: np.ndarray) -> np.ndarray:
    """Pearson r per replicate from per-cluster sums (R, 6) of [1, x, y, x^2, y^2, xy].

    counts: (b, R) cluster multiplicities -> (b,). x, y should be centred beforehand.
    """
    n, sx, sy, sxx, syy, sxy = (counts @ sums).T
    vx, vy = n * sxx - sx * sx, n * syy - sy * sy
    with np.errstate(invalid="ignore", divide="ignore"):
        r = (n * sxy - sx * sy) / np.sqrt(vx * vy)
    ok = (vx > 1e-12 * n * sxx) & (vy > 1e-12 * n * syy)
    return np.where(ok, r, np.nan)


def _cluster_sums(x: np.ndarray, y: np.ndarray, cid: np.ndarray, R: int) -> np.ndarray:
    x, y = x - x.mean(), y - y.mean()
    cols = [np.ones_like(x), x, y, x * x, y * y, x * y]
    return np.stack([np.bincount(cid, weights=c, minlength=R) for c in cols], axis=1)


def bootstrap_counts(R: int, n_boot: int, seed: int) -> np.ndarray:
    """(n_boot, R) multiplicities of R clusters drawn with replacement, by seed."""
    return (
        np.random.default_rng(seed).multinomial(R, np.full(R, 1.0 / R), size=n_boot).astype(float)
    )


def cluster_bootstrap_replicates(
    x: np.ndarray, y: np.ndarray, cluster: np.ndarray, n_boot: int = 1000, seed: int = 0
) -> tuple[dict[str, float], dict[str, np.ndarray]]:
    """(estimates, replicates) of Pearson, Spearman and log-log Pearson over clusters.

    x, y: (N,) paired values; cluster: (N,) labels. Non-finite pairs are dropped; the log
    statistic also drops pairs <= 0. Replicates: (n_boot,) each, NaN where undefined;
    replicate b resamples clusters with ``bootstrap_counts(R, n_boot, seed)[b]``, the
    clusters ordered as np.unique(cluster).
    """
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    cluster = np.asarray(cluster)
    ok = np.isfinite(x) & np.isfinite(y)
    x, y, cluster = x[ok], y[ok], cluster[ok]
    labels, cid = np.unique(cluster, return_inverse=True)
    R = labels.size
    names = ("pearson", "spearman", "pearson_log")
    reps = {k: np.full(n_boot, np.nan) for k in names}
    if R == 0:
        return dict.fromkeys(names, np.nan), reps
    counts = bootstrap_counts(R, n_boot, seed)
    pos = (x > 0) & (y > 0)
    sums = _cluster_sums(x, y, cid, R)
    sums_log = _cluster_sums(np.log(x[pos]), np.log(y[pos]), cid[pos], R) if pos.any() else None
    inv_x, inv_y = np.unique(x, return_inverse=True)[1], np.unique(y, return_inverse=True)[1]
    ones = np.ones((1, R))
    w1 = np.ones((1, x.size))
    est = {
        "pearson": pearson_from_cluster_sums(ones, sums)[0],
        "spearman": rank_correlation_rows(
            weighted_ranks(x, w1, inv_x), weighted_ranks(y, w1, inv_y), w1
        )[0],
        "pearson_log": pearson_from_cluster_sums(ones, sums_log)[0] if pos.any() else np.nan,
    }
    reps["pearson"] = pearson_from_cluster_sums(counts, sums)
    if pos.any():
        reps["pearson_log"] = pearson_from_cluster_sums(counts, sums_log)
    for start in range(0, n_boot, CHUNK):
        w = counts[start : start + CHUNK][:, cid]  # (b, N)
        rx, ry = weighted_ranks(x, w, inv_x), weighted_ranks(y, w, inv_y)
        reps["spearman"][start : start + w.shape[0]] = rank_correlation_rows(rx, ry, w)
    return {k: float(v) for k, v in est.items()}, reps


def _interval(est: float, reps: np.ndarray, n_boot: int, confidence: float) -> BootstrapCI:
    ok = reps[np.isfinite(reps)]
    if ok.size == 0 or est is None or not np.isfinite(est):
        return BootstrapCI(None, None, None, None, n_boot, int(ok.size), confidence)
    a = 0.5 * (1.0 - confidence)
    lo, hi = np.quantile(ok, [a, 1.0 - a])
    se = float(ok.std(ddof=1)) if ok.size > 1 else None
    return BootstrapCI(float(est), float(lo), float(hi), se, n_boot, int(ok.size), confidence)


def cluster_bootstrap_correlations(
    x: np.ndarray,
    y: np.ndarray,
    cluster: np.ndarray,
    n_boot: int = 1000,
    seed: int = 0,
    confidence: float = 0.95,
) -> dict[str, BootstrapCI]:
    """Bootstrap CIs of Pearson, Spearman and log-log Pearson, resampling clusters.

    x, y: (N,) paired values (e.g. per-knot error and K); cluster: (N,) rollout label of
    each pair. Non-finite pairs are dropped; the log statistic also drops pairs <= 0.
    Returns {"pearson", "spearman", "pearson_log"} -> BootstrapCI.
    """
    est, reps = cluster_bootstrap_replicates(x, y, cluster, n_boot, seed)
    return {
        k: _interval(est[k] if np.isfinite(est[k]) else None, reps[k], n_boot, confidence)
        for k in reps
    }
