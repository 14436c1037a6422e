"""The binomial GLM against closed forms and a saturated model's exact estimates."""

from __future__ import annotations

import math

import numpy as np
import pytest

from control.glm import fit_binomial


def test_two_groups_give_the_log_odds_ratio_and_its_woolf_standard_error():
    # group 0: 30 of 100; group 1: 60 of 100. Saturated: the slope is the log odds ratio.
    X = np.array([[1.0, 0.0], [1.0, 1.0]])
    fit = fit_binomial(X, np.array([30, 60]), np.array([100, 100]), ["a", "b"])
    lor = math.log((60 / 40) / (30 / 70))
    se = math.sqrt(1 / 30 + 1 / 70 + 1 / 60 + 1 / 40)
    b = fit.coef("b")
    assert b.estimate == pytest.approx(lor, rel=1e-10)
    assert b.se == pytest.approx(se, rel=1e-8)
    assert b.low == pytest.approx(lor - 1.959963984540054 * se, rel=1e-8)
    assert fit.coef("a").estimate == pytest.approx(math.log(30 / 70), rel=1e-10)
    assert fit.deviance == pytest.approx(0.0, abs=1e-9) and fit.converged


def test_recovers_a_known_slope_from_many_trials():
    x = np.linspace(-2, 2, 9)
    p = 1 / (1 + np.exp(-(0.5 + 1.5 * x)))
    m = np.full(9, 10**6)
    y = np.round(p * m)
    fit = fit_binomial(np.stack([np.ones(9), x], 1), y, m, ["c", "x"])
    assert fit.coef("x").estimate == pytest.approx(1.5, abs=1e-3)
    assert fit.coef("x").low < 1.5 < fit.coef("x").high


def test_rank_deficient_design_is_refused():
    X = np.array([[1.0, 2.0], [1.0, 2.0], [1.0, 2.0]])
    with pytest.raises(ValueError, match="rank"):
        fit_binomial(X, np.array([1, 2, 3]), np.array([5, 5, 5]), ["a", "b"])


def test_all_failures_are_not_estimable_rather_than_a_huge_interval():
    X = np.stack([np.ones(4), np.log([50, 100, 50, 100]), [0, 0, 0.005, 0.005]], 1)
    with pytest.raises(ValueError, match="every trial failed"):
        fit_binomial(X, np.zeros(4), np.full(4, 100), ["c", "log_size", "eta"])


def test_separated_cells_are_not_estimable():
    # size 50: 0 of 100, size 100: 100 of 100 -> the slope runs off to infinity
    X = np.stack([np.ones(2), np.log([50.0, 100.0])], 1)
    with pytest.raises(ValueError, match="separate"):
        fit_binomial(X, np.array([0, 100]), np.array([100, 100]), ["c", "log_size"])


def test_matches_a_non_saturated_fit_by_hand():
    # three doses, two parameters: the score equations X^T (y - m p) = 0 hold at the estimate
    X = np.stack([np.ones(3), [0.0, 1.0, 2.0]], 1)
    y, m = np.array([10, 25, 31]), np.array([40, 40, 40])
    fit = fit_binomial(X, y, m, ["c", "x"])
    beta = np.array([fit.coef("c").estimate, fit.coef("x").estimate])
    p = 1 / (1 + np.exp(-(X @ beta)))
    np.testing.assert_allclose(X.T @ (y - m * p), 0.0, atol=1e-8)
    w = m * p * (1 - p)
    se = np.sqrt(np.diag(np.linalg.inv(X.T @ (w[:, None] * X))))
    assert fit.coef("x").se == pytest.approx(se[1], rel=1e-5)  # last IRLS step's weights
    assert fit.n_obs == 3 and fit.deviance > 0
