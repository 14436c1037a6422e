"""Correlations against published values and scipy; the rollout-cluster bootstrap."""

import numpy as np
import pytest
from scipy import stats

from worker.analysis.bootstrap import (
    bootstrap_counts,
    cluster_bootstrap_correlations,
    cluster_bootstrap_replicates,
    rank_correlation_rows,
    weighted_ranks,
)
from worker.analysis.correlate import pearson, pearson_log, spearman

# Anscombe's quartet, set I: r = 0.816 (Anscombe 1973).
ANSCOMBE_X = np.array([10, 8, 13, 9, 11, 14, 6, 4, 12, 7, 5], dtype=float)
ANSCOMBE_Y1 = np.array([8.04, 6.95, 7.58, 8.81, 8.33, 9.96, 7.24, 4.26, 10.84, 4.82, 5.68])
# Spearman's textbook example (IQ vs weekly TV hours): rho = -29/165, p = 0.627188.
IQ = np.array([106, 100, 86, 101, 99, 103, 97, 113, 112, 110], dtype=float)
TV = np.array([7, 27, 2, 50, 28, 29, 20, 12, 6, 17], dtype=float)


def test_pearson_published_anscombe():
    r = pearson(ANSCOMBE_X, ANSCOMBE_Y1)
    assert r.statistic == pytest.approx(0.816, abs=5e-4)
    ref = stats.pearsonr(ANSCOMBE_X, ANSCOMBE_Y1)
    assert r.statistic == pytest.approx(ref.statistic, rel=1e-14)
    assert r.pvalue == pytest.approx(ref.pvalue, rel=1e-12) and r.n == 11


def test_spearman_published_example():
    r = spearman(IQ, TV)
    assert r.statistic == pytest.approx(-29 / 165, rel=1e-12)
    assert r.pvalue == pytest.approx(0.627188, abs=1e-6)


def test_nan_pairs_are_dropped_and_ties_average():
    x = np.array([1.0, 2.0, 2.0, np.nan, 3.0, 5.0, 4.0])
    y = np.array([2.0, 1.0, 4.0, 3.0, np.inf, 6.0, 5.0])
    ok = np.isfinite(x) & np.isfinite(y)
    assert pearson(x, y).statistic == pytest.approx(stats.pearsonr(x[ok], y[ok]).statistic)
    assert spearman(x, y).statistic == pytest.approx(stats.spearmanr(x[ok], y[ok]).statistic)
    assert pearson(x, y).n == 5


def test_log_pearson_and_monotone_invariance():
    rng = np.random.default_rng(0)
    e = rng.lognormal(size=300)
    K = e**0.5 * rng.lognormal(size=300)
    assert pearson_log(e, K).statistic == pytest.approx(
        stats.pearsonr(np.log(e), np.log(K)).statistic, rel=1e-13
    )
    assert spearman(np.log(e), K).statistic == pytest.approx(spearman(e, K).statistic, abs=1e-15)


def test_constant_or_tiny_input_is_undefined_not_an_error():
    assert pearson(np.ones(10), np.arange(10.0)).statistic is None
    assert spearman(np.arange(2.0), np.arange(2.0)).statistic is None


def test_weighted_ranks_equal_scipy_on_the_expanded_sample():
    rng = np.random.default_rng(1)
    x = np.round(rng.normal(size=40), 1)  # ties on purpose
    y = x + rng.normal(size=40)
    w = rng.integers(0, 4, size=(3, 40)).astype(float)
    ranks = weighted_ranks(x, w)
    rho = rank_correlation_rows(ranks, weighted_ranks(y, w), w)
    for b in range(3):
        m = w[b].astype(int)
        xe, ye = np.repeat(x, m), np.repeat(y, m)
        np.testing.assert_allclose(np.repeat(ranks[b], m), stats.rankdata(xe))
        assert rho[b] == pytest.approx(stats.spearmanr(xe, ye).statistic, rel=1e-12)


def test_bootstrap_replicates_equal_scipy_on_resampled_rollouts():
    """Replicate b == the statistic on the rollouts drawn by bootstrap_counts(...)[b]."""
    rng = np.random.default_rng(8)
    cluster = np.repeat(np.arange(12), rng.integers(3, 9, size=12))
    x = np.round(rng.lognormal(size=cluster.size), 2)
    y = x * rng.lognormal(size=cluster.size) - 0.3  # some y <= 0: dropped by the log statistic
    est, reps = cluster_bootstrap_replicates(x, y, cluster, n_boot=6, seed=4)
    counts = bootstrap_counts(12, 6, 4).astype(int)
    for b in range(6):
        m = counts[b][cluster]
        xe, ye = np.repeat(x, m), np.repeat(y, m)
        pos = ye > 0
        assert reps["pearson"][b] == pytest.approx(stats.pearsonr(xe, ye).statistic, rel=1e-11)
        assert reps["spearman"][b] == pytest.approx(stats.spearmanr(xe, ye).statistic, rel=1e-11)
        ref_log = stats.pearsonr(np.log(xe[pos]), np.log(ye[pos])).statistic
        assert reps["pearson_log"][b] == pytest.approx(ref_log, rel=1e-11)
    assert est["spearman"] == pytest.approx(stats.spearmanr(x, y).statistic, rel=1e-12)


def test_bootstrap_estimate_and_interval_on_strong_association():
    rng = np.random.default_rng(2)
    cluster = np.repeat(np.arange(40), 25)
    x = rng.normal(size=1000)
    y = 2 * x + 0.5 * rng.normal(size=1000)
    ci = cluster_bootstrap_correlations(x, y, cluster, n_boot=300, seed=0)
    assert ci["pearson"].estimate == pytest.approx(stats.pearsonr(x, y).statistic, rel=1e-12)
    assert ci["spearman"].estimate == pytest.approx(stats.spearmanr(x, y).statistic, rel=1e-12)
    assert 0.9 < ci["pearson"].low < ci["pearson"].estimate < ci["pearson"].high < 1.0
    pos = (x > 0) & (y > 0)  # the log statistic only uses positive pairs
    assert ci["pearson_log"].estimate == pytest.approx(
        stats.pearsonr(np.log(x[pos]), np.log(y[pos])).statistic, rel=1e-12
    )


def _ar1(rng, R, T, phi):
    x = np.zeros((R, T))
    e = rng.normal(size=(R, T))
    x[:, 0] = e[:, 0] / np.sqrt(1 - phi**2)
    for t in range(1, T):
        x[:, t] = phi * x[:, t - 1] + e[:, t]
    return x


def test_bootstrap_over_rollouts_fixes_autocorrelated_false_positives():
    """docs/specs/statistics.md §1: independent AR(1) series, 20 rollouts x 100 steps, no
    association.

    Nominal pooled p-values call most datasets significant; rollout-bootstrap 95 % CIs
    include the true value 0 for most of them.
    """
    covered = significant = 0
    for seed in range(20):
        rng = np.random.default_rng(seed)
        x, y = _ar1(rng, 20, 100, 0.99).ravel(), _ar1(rng, 20, 100, 0.99).ravel()
        ci = cluster_bootstrap_correlations(x, y, np.repeat(np.arange(20), 100), 300, seed)
        covered += ci["spearman"].low <= 0.0 <= ci["spearman"].high
        significant += stats.spearmanr(x, y).pvalue < 0.05
    assert significant >= 12  # nominal test: mostly false positives
    assert covered >= 16  # bootstrap: near-nominal coverage
