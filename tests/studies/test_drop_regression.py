"""The drop-on-error regression against closed forms: with a two-valued covariate the slope is
the log odds ratio per unit, and the trials it must ignore are ignored."""

from __future__ import annotations

import math

import numpy as np
import pytest

from control.drop_regression import drop_on_error


def _trials(n_drop_lo: int, n_kept_lo: int, n_drop_hi: int, n_kept_hi: int, lo=1.0, hi=3.0):
    rows = [("III", {"pos_cm_mean": lo})] * n_drop_lo + [("I", {"pos_cm_mean": lo})] * n_kept_lo
    rows += [("III", {"pos_cm_mean": hi})] * n_drop_hi + [("II", {"pos_cm_mean": hi})] * n_kept_hi
    return rows


def test_two_error_levels_give_the_log_odds_ratio_per_cm() -> None:
    # 1 cm: 10 drops of 40; 3 cm: 30 drops of 40. Slope = log OR / (3 - 1) cm.
    ignored = [("IV", {"pos_cm_mean": 9.0}), (None, {"pos_cm_mean": 9.0}),
               ("III", {"pos_cm_mean": None}), ("I", {})]  # fmt: skip
    fit = drop_on_error(_trials(10, 30, 30, 10) + ignored)
    lor = math.log((30 / 10) / (10 / 30))
    se = math.sqrt(1 / 10 + 1 / 30 + 1 / 30 + 1 / 10)
    assert fit.slope.estimate == pytest.approx(lor / 2, rel=1e-9)
    assert fit.slope.se == pytest.approx(se / 2, rel=1e-7)
    assert fit.n == 80 and fit.n_dropped == 40 and fit.n_left_out == 4
    assert fit.mean_dropped == pytest.approx((10 * 1 + 30 * 3) / 40)
    assert fit.mean_kept == pytest.approx((30 * 1 + 10 * 3) / 40)
    assert fit.odds_ratio[0] == pytest.approx(math.exp(lor / 2), rel=1e-9)
    assert fit.odds_ratio[1] < fit.odds_ratio[0] < fit.odds_ratio[2]


def test_no_relation_gives_a_slope_whose_interval_holds_zero() -> None:
    fit = drop_on_error(_trials(20, 20, 20, 20))
    assert fit.slope.estimate == pytest.approx(0.0, abs=1e-9)
    assert fit.slope.low < 0 < fit.slope.high


def test_degenerate_inputs_are_refused_in_words() -> None:
    with pytest.raises(ValueError, match="every trial"):
        drop_on_error(_trials(0, 5, 0, 5))
    with pytest.raises(ValueError, match="covariate must be one of"):
        drop_on_error(_trials(1, 1, 1, 1), covariate="speed")
    with pytest.raises(ValueError, match="not estimable: 1 trials"):
        drop_on_error([("III", {"pos_cm_mean": 1.0}), ("IV", {"pos_cm_mean": 2.0})])
    with pytest.raises(ValueError, match="separate"):
        drop_on_error(_trials(0, 20, 20, 0))


def test_a_continuous_covariate_recovers_its_generating_slope() -> None:
    rng = np.random.default_rng(0)
    x = rng.uniform(0.0, 4.0, 20_000)
    p = 1 / (1 + np.exp(-(-2.0 + 1.0 * x)))
    drops = rng.random(len(x)) < p
    rows = [("III" if d else "I", {"pos_cm_mean": v}) for d, v in zip(drops, x, strict=True)]
    fit = drop_on_error(rows)
    assert fit.slope.low < 1.0 < fit.slope.high and abs(fit.slope.estimate - 1.0) < 0.1
