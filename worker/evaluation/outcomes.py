"""Outcome statistics of a run: counts I-IV, rates, binary success, Wilson intervals.

What the intervals are on (docs/specs/statistics.md §4; worker.evaluation.stats): the binomial
proportion of *trials*, two-sided 95 % Wilson score interval with z = Phi^-1(0.975), no
continuity correction, centred at p~ = (x + z^2/2) / (n + z^2).
  - `full_success.wilson`: x = number of outcome-I trials out of n completed trials (the
    interval the study's success bar draws on its green segment);
  - `binary_success.wilson`: x = outcome I + II trials out of n.
Both are reported as proportions (low, high) and as counts (low * n, high * n).
"""

from __future__ import annotations

from collections.abc import Iterable

from control.vocab import OUTCOMES, SUCCESS_OUTCOMES, Outcome
from worker.evaluation.stats import wilson_interval


def _interval(x: int, n: int) -> dict | None:
    if n == 0:
        return None
    w = wilson_interval(x, n, 0.95)
    lo, hi = w.counts
    return {**w.to_dict(), "low_count": lo, "high_count": hi, "on": f"{x} of {n} trials"}


def outcome_stats(outcomes: Iterable[str]) -> dict:
    """Counts, rates and intervals for a list of roman outcome labels."""
    labels = list(outcomes)
    bad = sorted({o for o in labels if o not in OUTCOMES})
    if bad:
        raise ValueError(f"unknown outcome labels {bad}")
    n = len(labels)
    counts = {o: labels.count(o) for o in OUTCOMES}
    rates = {o: (counts[o] / n if n else None) for o in OUTCOMES}
    full = counts[Outcome.FULL_SUCCESS.roman]
    binary = sum(counts[o] for o in SUCCESS_OUTCOMES)
    return {
        "n": n,
        "counts": counts,
        "rates": rates,
        "full_success": {
            "count": full,
            "rate": full / n if n else None,
            "wilson": _interval(full, n),
        },
        "binary_success": {
            "count": binary,
            "rate": binary / n if n else None,
            "wilson": _interval(binary, n),
        },
    }
