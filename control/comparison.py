"""Statistics across evaluation runs (one run per policy), computed once in Python.

The comparison page shows each policy's curvature coefficients and, under them, the study's
summary line ("Pearson -0.098 ± 0.033, range -0.165 to -0.036"). The numbers come from here so
that the page's JavaScript only displays them. Inputs are `analyze_rollouts` outputs as they
are stored in `EvalRun.summary["analysis"]`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from control.vocab import ERROR_KEYS

COEFFICIENTS = ("pearson", "spearman", "pearson_log")
JS_STATISTICS = ("K_mean", "K_max")


def _finite(x: float) -> float | None:
    return x if math.isfinite(x) else None


def spread(values: Sequence[float | None]) -> dict[str, Any]:
    """n, mean, sample std (ddof=1; None for fewer than two), min and max of the known values."""
    a = np.array([v for v in values if v is not None], dtype=float)
    if a.size == 0:
        return {"n": 0, "mean": None, "std": None, "min": None, "max": None}
    std = _finite(float(a.std(ddof=1))) if a.size > 1 else None
    return {
        "n": int(a.size),
        "mean": _finite(float(a.mean())),
        "std": std,
        "min": _finite(float(a.min())),
        "max": _finite(float(a.max())),
    }


def _coefficient(analysis: Mapping, err: str, coef: str) -> float | None:
    return (analysis["correlation"][err].get(coef) or {}).get("statistic")


def summarize_across_policies(results: Sequence[Mapping]) -> dict[str, Any]:
    """`spread` across policies of each headline number, keyed `pos_err.pearson`, `js.K_max`…

    results: one `analyze_rollouts` output per policy.
    """
    out: dict[str, Any] = {"n_policies": len(results)}
    for err in ERROR_KEYS:
        for coef in COEFFICIENTS:
            out[f"{err}.{coef}"] = spread([_coefficient(r, err, coef) for r in results])
    for stat in JS_STATISTICS:
        out[f"js.{stat}"] = spread([r["divergence"][stat].get("js") for r in results])
    return out
