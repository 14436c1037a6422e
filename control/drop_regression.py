"""Does breaking the constraint cost the task? A logistic regression of a box drop (outcome III)
against a kept grasp (I or II) on each trial's knot constraint error.

A study's bars say how often a policy succeeds; this says whether, trial by trial, the trials
whose knots broke the bimanual constraint more are the ones that dropped the box. The slope is
the change in the log-odds of a drop per unit of error (per cm, or per degree), with its Wald
interval. Trials that never lifted the box (IV) and unlabelled trials carry no information on
a drop and are left out, as are trials without held knots (no error to regress on).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

import numpy as np

from control.glm import Coefficient, fit_binomial
from control.vocab import SUCCESS_OUTCOMES, Outcome

DROPPED = Outcome.BOX_DROP.roman
KEPT = SUCCESS_OUTCOMES
COVARIATES = {"pos_cm_mean": "cm", "rot_deg_mean": "deg", "f_int_mean": "N"}


@dataclass(frozen=True)
class DropRegression:
    covariate: str
    unit: str
    n: int  # trials in the fit
    n_dropped: int
    n_left_out: int  # IV, unlabelled, or no held knots
    intercept: Coefficient
    slope: Coefficient  # log-odds of a drop per unit of the covariate
    mean_dropped: float  # the covariate's mean over dropped trials
    mean_kept: float

    @property
    def odds_ratio(self) -> tuple[float, float, float]:
        """exp(slope) with its interval: the factor on the odds of a drop per unit."""
        s = self.slope
        return math.exp(s.estimate), math.exp(s.low), math.exp(s.high)


def drop_on_error(
    trials: Iterable[tuple[str | None, Mapping]], covariate: str = "pos_cm_mean"
) -> DropRegression:
    """Fit drop ~ 1 + covariate over (outcome, metrics) pairs. ValueError, in words, when the
    covariate is unknown or the fit is not estimable (no drops, no kept grasps, separation)."""
    if covariate not in COVARIATES:
        raise ValueError(f"covariate must be one of {sorted(COVARIATES)}, got {covariate!r}")
    x, y, left_out = [], [], 0
    for outcome, metrics in trials:
        value = (metrics or {}).get(covariate)
        if outcome not in (DROPPED, *KEPT) or value is None or not math.isfinite(value):
            left_out += 1
            continue
        x.append(float(value))
        y.append(1.0 if outcome == DROPPED else 0.0)
    xs, ys = np.asarray(x), np.asarray(y)
    if len(xs) < 3:
        raise ValueError(f"not estimable: {len(xs)} trials with an outcome I-III and {covariate}")
    fit = fit_binomial(
        np.column_stack([np.ones_like(xs), xs]), ys, np.ones_like(ys), ["intercept", covariate]
    )
    return DropRegression(
        covariate=covariate,
        unit=COVARIATES[covariate],
        n=len(xs),
        n_dropped=int(ys.sum()),
        n_left_out=left_out,
        intercept=fit.coef("intercept"),
        slope=fit.coef(covariate),
        mean_dropped=float(xs[ys == 1].mean()),
        mean_kept=float(xs[ys == 0].mean()),
    )
