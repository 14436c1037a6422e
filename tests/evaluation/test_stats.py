"""Wilson score interval against published values and scipy."""

import pytest
from scipy import stats

from worker.evaluation.stats import wilson_interval


# Newcombe (1998), Stat. Med. 17:857, Table I, method 3 (score interval without correction).
@pytest.mark.parametrize(
    ("x", "n", "low", "high"),
    [
        (81, 263, 0.2553, 0.3662),
        (15, 148, 0.0624, 0.1605),
        (0, 20, 0.0, 0.1611),
        (1, 29, 0.0061, 0.1718),
    ],
)
def test_newcombe_published_values(x, n, low, high):
    ci = wilson_interval(x, n)
    assert ci.low == pytest.approx(low, abs=5e-5)
    assert ci.high == pytest.approx(high, abs=5e-5)


# docs/specs/statistics.md §4, n = 200, in counts: interval, half-width, +up / -down.
@pytest.mark.parametrize(
    ("x", "low", "high", "half", "up", "down"),
    [
        (132, 118.38, 144.42, 13.02, 12.42, 13.62),
        (158, 145.67, 168.14, 11.24, 10.14, 12.33),
        (93, 79.44, 106.83, 13.69, 13.83, 13.56),
    ],
)
def test_study_reference_values(x, low, high, half, up, down):
    ci = wilson_interval(x, 200)
    lo_c, hi_c = ci.counts
    assert lo_c == pytest.approx(low, abs=0.006) and hi_c == pytest.approx(high, abs=0.006)
    assert ci.half_width * 200 == pytest.approx(half, abs=0.006)
    assert ci.plus_minus_counts == pytest.approx((up, down), abs=0.006)
    assert ci.center != ci.p_hat  # centred at p~, not at x/n


@pytest.mark.parametrize("x", [0, 1, 7, 100, 173, 199, 200])
@pytest.mark.parametrize("confidence", [0.9, 0.95, 0.99])
def test_matches_scipy_binomtest(x, confidence):
    ci = wilson_interval(x, 200, confidence)
    ref = stats.binomtest(x, 200).proportion_ci(confidence, method="wilson")
    assert ci.low == pytest.approx(ref.low, abs=1e-13)
    assert ci.high == pytest.approx(ref.high, abs=1e-13)


def test_z_is_exact_and_paper_values_are_not_reproduced():
    ci = wilson_interval(132, 200)
    assert ci.z == pytest.approx(1.959963984540054, rel=1e-15)
    # The paper's ±13.2 for 132/200 is not the Wilson half-width (docs/specs/statistics.md §4).
    assert abs(ci.half_width * 200 - 13.2) > 0.1


def test_rejects_invalid_counts():
    for x, n in [(-1, 10), (11, 10), (0, 0)]:
        with pytest.raises(ValueError):
            wilson_interval(x, n)
