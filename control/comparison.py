"""Statistics across evaluation runs (one run per policy), computed once in Python, and the
name pages give a run.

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
    block = (analysis.get("correlation") or {}).get(err) or {}
    return (block.get(coef) or {}).get("statistic")


def _js(analysis: Mapping, stat: str) -> float | None:
    return ((analysis.get("divergence") or {}).get(stat) or {}).get("js")


def summarize_across_policies(results: Sequence[Mapping]) -> dict[str, Any]:
    """`spread` across policies of each headline number, keyed `pos_err.pearson`, `js.K_max`…

    results: one `analyze_rollouts` output per policy. `n_policies` counts the policies with
    at least one of these numbers (an analysis without comparable groups or held knots has
    none and is not counted); each entry's `n` says how many gave that number.
    """
    out: dict[str, Any] = {}
    known = [False] * len(results)
    for err in ERROR_KEYS:
        for coef in COEFFICIENTS:
            vals = [_coefficient(r, err, coef) for r in results]
            known = [k or v is not None for k, v in zip(known, vals, strict=True)]
            out[f"{err}.{coef}"] = spread(vals)
    for stat in JS_STATISTICS:
        vals = [_js(r, stat) for r in results]
        known = [k or v is not None for k, v in zip(known, vals, strict=True)]
        out[f"js.{stat}"] = spread(vals)
    return {"n_policies": sum(known), **out}


def run_label(run_id: int, policy_name: str | None, baseline: str | None,
              execution: Mapping | None) -> str:  # fmt: skip
    """How pages name an evaluation run: the policy's name (or the baseline), the execution
    option when it is not plain, and the run's number, e.g. "cpu16 · project (left) · run 4"."""
    who = policy_name or (f"{baseline} baseline" if baseline else "deleted policy")
    ex = dict(execution or {})
    mode = ex.get("mode", "plain")
    parts = [who]
    if mode == "project":
        pr = ex.get("projection") or {}
        interp = " + interpolation" if pr.get("interpolation") else ""
        parts.append(f"project ({pr.get('leader', 'left')}{interp})")
    elif mode == "guide":
        g = ex.get("guide") or {}
        parts.append(f"guide (scale {g.get('scale', '?')}, {g.get('schedule', 'all')})")
    return " · ".join([*parts, f"run {run_id}"])


def hand_label_mark(
    params: Mapping | None, summary: Mapping | None, n_trials: int | None = None
) -> dict[str, Any] | None:
    """How pages mark a run whose outcomes were labelled by hand (a hardware rollout,
    control/hand_labels.py), None for a run judged in simulation: its labelled and total
    trials, the badge ("hand-labelled (2 of 3 labelled)") and, while some trials await a
    label, the note that its success counts only the labelled ones (the summary's counts and
    rates are over the labelled trials, control/hand_labels.relabel)."""
    if not (params or {}).get("labelled_by_hand"):
        return None
    sm = dict(summary or {})
    hw = sm.get("hardware") or {}
    labelled = int(hw.get("n_labelled", sm.get("n", 0)) or 0)
    total = int(hw.get("n_trials", n_trials if n_trials is not None else labelled) or 0)
    pending = max(0, total - labelled)
    note = None
    if pending:
        note = (f"success counts only the {labelled} labelled of its {total} trials "
                f"({pending} {'awaits' if pending == 1 else 'await'} a label)")  # fmt: skip
    return {"labelled": labelled, "trials": total, "pending": pending,
            "badge": f"hand-labelled ({labelled} of {total} labelled)", "note": note}  # fmt: skip
