"""Hand-labelled evaluation runs (policy rollouts on the real arms): the run's hardware table.

No classifier sees the real box, so a hardware trial's outcome is a person's label (I-IV, with
a note) given on the trial page; the run's summary is recomputed from the labels each time one
is given (`relabel`). The table is the seed's hardware table: outcome counts and rates over the
labelled trials, binary success (I + II) with its Wilson interval, and the constraint error of
the predicted knots while both grippers were closed, pooled over every trial's knots (the
errors do not depend on the labels). Kept in the control plane because the app recomputes it.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from typing import Any

from control.results import RunSummary, WilsonInterval
from control.vocab import OUTCOMES, SUCCESS_OUTCOMES

Z95 = 1.959963984540054  # Phi^-1(0.975), as worker/evaluation/stats.py uses (scipy's norm)
HARDWARE_NOTE = (
    "Outcomes labelled by hand on each trial page. Binary success = I + II over the labelled "
    "trials, with its two-sided 95% Wilson score interval (z = 1.96, no continuity correction)."
    " Constraint error: predicted knots while both grippers were commanded closed, pooled over "
    "all trials (mean ± std)."
)


def wilson(x: int, n: int, z: float = Z95) -> WilsonInterval:
    """Two-sided Wilson score interval for x successes in n trials at 95 % (statistics.md §4)."""
    if n < 1 or not 0 <= x <= n:
        raise ValueError(f"need 0 <= x <= n and n >= 1, got x={x}, n={n}")
    z2 = z * z
    center = (x + 0.5 * z2) / (n + z2)
    half = z / (n + z2) * math.sqrt(x * (n - x) / n + 0.25 * z2)
    return WilsonInterval(x=x, n=n, confidence=0.95, z=z, p_hat=x / n, center=center,
                          half_width=half, low=max(0.0, center - half),
                          high=min(1.0, center + half))  # fmt: skip


def pooled(parts: Iterable[tuple[int, float | None, float | None]]) -> dict[str, Any]:
    """Mean and std (ddof 0) of the union of samples given as (n, mean, std) per trial."""
    rows = [(n, m, s or 0.0) for n, m, s in parts if n and m is not None]
    total = sum(n for n, _, _ in rows)
    if not total:
        return {"n": 0, "mean": None, "std": None}
    mean = sum(n * m for n, m, _ in rows) / total
    second = sum(n * (s * s + m * m) for n, m, s in rows) / total
    return {"n": total, "mean": mean, "std": math.sqrt(max(0.0, second - mean * mean))}


def hardware_table(trials: Iterable[tuple[str | None, Mapping[str, Any]]]) -> dict[str, Any]:
    """The seed's hardware table from (outcome or None, trial metrics) per trial."""
    rows = list(trials)
    labels = [o for o, _ in rows if o is not None]
    bad = sorted({o for o in labels if o not in OUTCOMES})
    if bad:
        raise ValueError(f"unknown outcome labels {bad}")
    n = len(labels)
    counts = {o: labels.count(o) for o in OUTCOMES}
    binary = sum(counts[o] for o in SUCCESS_OUTCOMES)
    full = counts[OUTCOMES[0]]

    def err(key: str) -> dict[str, Any]:
        return pooled((m.get("n_knots", 0), m.get(f"{key}_mean"), m.get(f"{key}_std"))
                      for _, m in rows)  # fmt: skip

    return {
        "n_trials": len(rows),
        "n_labelled": n,
        "counts": counts,
        "rates": {o: (counts[o] / n if n else None) for o in OUTCOMES},
        "binary_success": {"count": binary, "rate": binary / n if n else None,
                           "wilson": wilson(binary, n).model_dump() if n else None},
        "full_success": {"count": full, "rate": full / n if n else None,
                         "wilson": wilson(full, n).model_dump() if n else None},
        "errors": {"pos_cm": err("pos_cm"), "rot_deg": err("rot_deg")},
        "note": HARDWARE_NOTE,
    }  # fmt: skip


def relabel(summary: Mapping[str, Any] | None, trials: Iterable[tuple[str | None, Mapping]]):
    """The run's summary (RunSummary JSON) with counts, rates and intervals from the labels
    and the hardware table under `hardware`."""
    table = hardware_table(trials)
    n = table["n_labelled"]
    b, f = table["binary_success"], table["full_success"]
    pending = table["n_trials"] - n
    out = {
        **dict(summary or {}),
        "status": "labelled" if not pending else f"awaiting labels ({pending} of "
                                                  f"{table['n_trials']} trials)",
        "n": n,
        "counts": table["counts"],
        "rates": {o: r for o, r in table["rates"].items() if r is not None},
        "binary_success_rate": b["rate"],
        "full_success_rate": f["rate"],
        "wilson_binary_success": b["wilson"],
        "wilson_full_success": f["wilson"],
        "interval_note": HARDWARE_NOTE,
        "hardware": table,
    }  # fmt: skip
    return RunSummary.model_validate(out).model_dump(mode="json")
