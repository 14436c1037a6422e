"""Outcome statistics against known values (docs/specs/statistics.md §4 reference table)."""

from __future__ import annotations

import pytest

from worker.evaluation.outcomes import outcome_stats


def test_counts_rates_and_binary_success():
    s = outcome_stats(["I", "II", "I", "IV", "III", "I", "II", "IV"])
    assert s["n"] == 8
    assert s["counts"] == {"I": 3, "II": 2, "III": 1, "IV": 2}
    assert s["rates"]["I"] == pytest.approx(3 / 8)
    assert s["full_success"]["count"] == 3
    assert s["binary_success"]["count"] == 5
    assert s["binary_success"]["rate"] == pytest.approx(5 / 8)


@pytest.mark.parametrize(
    "x, low, high", [(132, 118.38, 144.42), (158, 145.67, 168.14), (93, 79.44, 106.83)]
)
def test_wilson_on_full_success_count_matches_reference(x, low, high):
    labels = ["I"] * x + ["IV"] * (200 - x)
    w = outcome_stats(labels)["full_success"]["wilson"]
    assert w["low_count"] == pytest.approx(low, abs=0.01)
    assert w["high_count"] == pytest.approx(high, abs=0.01)
    assert w["on"] == f"{x} of 200 trials"


def test_wilson_is_on_outcome_I_only():
    labels = ["I"] * 93 + ["II"] * 65 + ["III"] * 42
    s = outcome_stats(labels)
    assert s["full_success"]["wilson"]["low_count"] == pytest.approx(79.44, abs=0.01)
    assert s["binary_success"]["wilson"]["low_count"] == pytest.approx(145.67, abs=0.01)


def test_empty_and_bad_labels():
    assert outcome_stats([])["full_success"]["wilson"] is None
    with pytest.raises(ValueError):
        outcome_stats(["I", "V"])
