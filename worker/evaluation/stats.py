"""Wilson score interval for a success count x out of n trials (docs/specs/statistics.md §4).

What it is on: the binomial proportion of *trials* (e.g. x = rollouts with outcome I or
II out of n = 200), at confidence 95 % by default, z = Phi^-1(0.975) = 1.959964 (not
1.96 rounded). The interval is centred at p~ = (x + z^2/2) / (n + z^2), not at x/n, so it
is asymmetric around x/n: report [low, high], or the half-width as "±" together with the
centre. No continuity correction. Equal to
``scipy.stats.binomtest(x, n).proportion_ci(0.95, method='wilson')``.

The study's ± values (13.2 / 12.4 / 13.4 for 132 / 158 / 93 of 200) match no standard
interval (docs/specs/statistics.md §4): this reports the Wilson interval from the formula,
and never tries to match them.
"""

from __future__ import annotations

import math

from scipy.stats import norm

from control.results import WilsonInterval


def wilson_interval(x: int, n: int, confidence: float = 0.95) -> WilsonInterval:
    """Two-sided Wilson score interval for x successes in n trials (0 <= x <= n, n >= 1)."""
    if n < 1 or not 0 <= x <= n:
        raise ValueError(f"need 0 <= x <= n and n >= 1, got x={x}, n={n}")
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must be in (0, 1), got {confidence}")
    z = float(norm.ppf(0.5 + 0.5 * confidence))
    z2 = z * z
    center = (x + 0.5 * z2) / (n + z2)
    half = z / (n + z2) * math.sqrt(x * (n - x) / n + 0.25 * z2)
    return WilsonInterval(
        x=int(x),
        n=int(n),
        confidence=confidence,
        z=z,
        p_hat=x / n,
        center=center,
        half_width=half,
        low=max(0.0, center - half),
        high=min(1.0, center + half),
    )
