"""KDE and three-way JS divergence against closed values, scipy and quadrature."""

import numpy as np
import pytest
from scipy import integrate, stats

from worker.analysis.divergence import (
    NULL_SPACING_PER_H,
    DegenerateGroupError,
    js_divergence,
    kde_curves,
    kde_logpdf,
    permutation_indices,
    permutation_test,
    scott_bandwidth,
)

LN3 = np.log(3.0)


def test_scott_bandwidth_and_logpdf_match_scipy():
    rng = np.random.default_rng(0)
    v = rng.lognormal(size=137)
    kde = stats.gaussian_kde(v)
    assert kde.factor == pytest.approx(137**-0.2, rel=1e-15)
    h = scott_bandwidth(v)
    assert h == pytest.approx(np.sqrt(kde.covariance[0, 0]), rel=1e-13)
    x = np.linspace(-3, 15, 50)
    np.testing.assert_allclose(kde_logpdf(v, h, x), kde.logpdf(x), rtol=1e-12)
    # Far tail: linear-space densities underflow; the log density stays finite.
    assert np.isfinite(kde_logpdf(v, h, np.array([1e3]))).all()


def test_identical_samples_give_zero():
    v = np.random.default_rng(1).normal(size=150)
    assert js_divergence([v, v, v]).js < 1e-3
    assert js_divergence([v, v, v]).js == pytest.approx(0.0, abs=1e-14)


def test_well_separated_samples_give_ln3():
    v = np.random.default_rng(2).normal(size=150)
    res = js_divergence([v, v + 100, v + 200])
    assert res.js == pytest.approx(LN3, abs=1e-3)
    assert np.isfinite(res.js)


def test_two_equal_and_one_disjoint_give_closed_value():
    v = np.random.default_rng(3).normal(size=150)
    expected = (2 / 3) * np.log(1.5) + LN3 / 3  # 0.6365141682948128
    assert js_divergence([v, v, v + 100]).js == pytest.approx(expected, abs=1e-9)


def reference_js(groups, lo, hi, n_points):
    """Independent route: scipy KDEs, linear-space densities, one fine uniform Simpson grid."""
    x = np.linspace(lo, hi, n_points)
    p = np.array([stats.gaussian_kde(g)(x) for g in groups])
    m = p.mean(axis=0)
    safe = np.where(p > 0, p, 1.0)
    return integrate.simpson(np.where(p > 0, p * np.log(safe / m), 0.0).sum(axis=0) / 3, x=x)


def test_overlapping_case_matches_independent_quadrature():
    rng = np.random.default_rng(4)
    groups = [rng.lognormal(0, 0.5, 120), rng.lognormal(0.15, 0.5, 50), rng.lognormal(0, 0.7, 30)]
    res = js_divergence(groups)
    pad = 9 * res.bandwidths.max()
    lo, hi = min(g.min() for g in groups) - pad, max(g.max() for g in groups) + pad
    assert res.js == pytest.approx(reference_js(groups, lo, hi, 40001), abs=1e-11)
    assert res.integration_error < 1e-9


def test_outlier_case_is_accurate_on_a_small_grid():
    """One far outlier makes one KDE 200x wider than the others (a near-singular rollout).

    A single uniform grid at h_min / 10 needs ~10^5 points; the piecewise grid stays small
    and its reported integration error bounds the actual one.
    """
    rng = np.random.default_rng(9)
    a, b, c = rng.lognormal(0, 0.3, 120), rng.lognormal(0, 0.3, 50), rng.lognormal(0, 0.3, 30)
    a[0] = 1e3
    res = js_divergence([a, b, c])
    ref = reference_js([a, b, c], -400.0, 1400.0, 2**18 + 1)
    assert res.n_points < 5000
    assert abs(res.js - ref) <= res.integration_error + 1e-12
    assert abs(res.js - ref) < 1e-6


def test_plot_curves_are_normalised_densities():
    rng = np.random.default_rng(10)
    groups = [rng.normal(size=40), rng.normal(2, 0.5, 20), rng.normal(-1, 2, 30)]
    x, dens = kde_curves(groups, 2001)
    np.testing.assert_allclose(np.trapezoid(dens, x, axis=1), 1.0, atol=2e-3)  # +-3h cut


def test_bounded_in_zero_ln3_on_random_inputs():
    """Property test (seeded loop; hypothesis is not installed in this venv)."""
    rng = np.random.default_rng(5)
    for _ in range(60):
        groups = []
        for _g in range(3):
            n = int(rng.integers(2, 60))
            kind = rng.integers(3)
            loc, scale = rng.normal(scale=10 ** rng.uniform(-2, 2)), 10 ** rng.uniform(-2, 1)
            if kind == 0:
                g = rng.normal(loc, scale, n)
            elif kind == 1:
                g = loc + rng.lognormal(0, 1.5, n) * scale
            else:
                g = loc + scale * rng.standard_cauchy(n)
            groups.append(g)
        res = js_divergence(groups)
        assert 0.0 <= res.js <= LN3 * (1 + 1e-12)  # unclipped value
        assert np.isfinite(res.integration_error)


def test_degenerate_groups_raise():
    with pytest.raises(DegenerateGroupError):
        js_divergence([np.ones(5), np.arange(5.0), np.arange(5.0)])
    with pytest.raises(DegenerateGroupError):
        js_divergence([np.array([1.0]), np.arange(5.0), np.arange(5.0)])


def test_permutation_null_equals_direct_computation():
    rng = np.random.default_rng(6)
    groups = [rng.normal(size=30), rng.normal(size=12), rng.normal(0.3, 1, size=9)]
    res = permutation_test(groups, n_perm=20, seed=3)
    pooled = np.concatenate(groups)
    perms = permutation_indices(20, pooled.size, seed=3)
    for js_perm, idx in zip(res.null, perms, strict=True):
        v = pooled[idx]
        direct = js_divergence([v[:30], v[30:42], v[42:]], per_h=NULL_SPACING_PER_H).js
        assert js_perm == pytest.approx(direct, abs=1e-13)
    assert res.js_obs == pytest.approx(js_divergence(groups).js, abs=1e-6)  # coarser null grid
    assert res.pvalue == (1 + np.sum(res.null >= res.js_obs - 1e-12)) / 21


def test_permutation_p_value_separated_and_null():
    rng = np.random.default_rng(7)
    sep = permutation_test([rng.normal(size=40), rng.normal(5, 1, 20), rng.normal(10, 1, 15)])
    assert sep.pvalue == pytest.approx(1 / 1000) and sep.n_valid == 999
    # Same distribution, small groups: sizeable JS (upward bias) yet no significance.
    null = [rng.lognormal(size=n) for n in (120, 50, 30)]
    res = permutation_test(null, n_perm=999, seed=1)
    assert res.js_obs > 0.005 and res.pvalue > 0.05
    assert 0.005 < np.mean(res.null) < 0.06
