"""Pearson and Spearman correlation between per-knot constraint error and curvature.

Thin, NaN-safe wrappers around scipy (docs/specs/statistics.md §1). Pearson is also reported
on the logs, because error and K are positive and right-skewed and Pearson is not scale-invariant;
Spearman is (identical on logs). Nominal p-values assume independent pairs, which pooled
per-step samples are not: see bootstrap.py for rollout-cluster intervals.
"""

from __future__ import annotations

import warnings
from dataclasses import asdict, dataclass

import numpy as np
from scipy import stats


@dataclass(frozen=True)
class Correlation:
    """A coefficient with its nominal two-sided p-value and the number of pairs used."""

    statistic: float | None
    pvalue: float | None
    n: int

    def to_dict(self) -> dict:
        return asdict(self)


def finite_pairs(x: np.ndarray, y: np.ndarray, positive: bool = False) -> np.ndarray:
    """Mask (N,) of pairs where both are finite (and > 0 if ``positive``)."""
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    ok = np.isfinite(x) & np.isfinite(y)
    if positive:
        ok &= (x > 0) & (y > 0)
    return ok


def _safe(fn, x: np.ndarray, y: np.ndarray) -> Correlation:
    n = int(x.size)
    if n < 3 or np.ptp(x) == 0 or np.ptp(y) == 0:
        return Correlation(None, None, n)  # undefined: too few pairs or constant input
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", stats.ConstantInputWarning)
        res = fn(x, y)
    r, p = float(res.statistic), float(res.pvalue)
    return Correlation(r if np.isfinite(r) else None, p if np.isfinite(p) else None, n)


def pearson(x: np.ndarray, y: np.ndarray) -> Correlation:
    """Pearson r of x (N,), y (N,) over finite pairs; exact p under bivariate normality."""
    ok = finite_pairs(x, y)
    return _safe(stats.pearsonr, np.asarray(x, float)[ok], np.asarray(y, float)[ok])


def spearman(x: np.ndarray, y: np.ndarray) -> Correlation:
    """Spearman rho (average ranks for ties) over finite pairs; t-approximation p-value."""
    ok = finite_pairs(x, y)
    return _safe(stats.spearmanr, np.asarray(x, float)[ok], np.asarray(y, float)[ok])


def pearson_log(x: np.ndarray, y: np.ndarray) -> Correlation:
    """Pearson r of (log x, log y) over pairs where both are finite and positive."""
    ok = finite_pairs(x, y, positive=True)
    return _safe(stats.pearsonr, np.log(np.asarray(x, float)[ok]), np.log(np.asarray(y, float)[ok]))
