"""Binomial GLM (logit link) with Wald intervals, fitted by statsmodels: the study's trends with
uncertainty (does success rise with data, fall with perturbation?) instead of eyeballing bars.
The inputs are checked here first so that a degenerate study gets a reason in words (too few
distinct cells, every trial failed) rather than statsmodels' perfect-separation warnings and an
interval of ±1e8."""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
import statsmodels.api as sm
from statsmodels.tools.sm_exceptions import PerfectSeparationWarning

SEPARATED_SE = 1e3  # a logit coefficient's standard error this large means separation


@dataclass(frozen=True)
class Coefficient:
    name: str
    estimate: float
    se: float
    low: float
    high: float
    z: float
    p_value: float  # two-sided Wald test of estimate = 0


@dataclass(frozen=True)
class GLMFit:
    coefficients: list[Coefficient]
    n_obs: int
    deviance: float
    converged: bool

    def coef(self, name: str) -> Coefficient:
        return next(c for c in self.coefficients if c.name == name)


def fit_binomial(
    X: np.ndarray, successes: np.ndarray, trials: np.ndarray, names: list[str],
    confidence: float = 0.95, max_iter: int = 100, tol: float = 1e-10,
) -> GLMFit:  # fmt: skip
    """Logistic regression of successes/trials on X (n, p) (include a column of ones for the
    intercept). Raises ValueError when the design is rank-deficient."""
    X = np.asarray(X, dtype=float)
    y = np.asarray(successes, dtype=float)
    m = np.asarray(trials, dtype=float)
    if X.ndim != 2 or len(names) != X.shape[1] or not (len(y) == len(m) == len(X)):
        raise ValueError("X (n, p), successes (n,), trials (n,) and p names")
    if np.any(m <= 0) or np.any(y < 0) or np.any(y > m):
        raise ValueError("need 0 <= successes <= trials and trials > 0")
    if np.linalg.matrix_rank(X) < X.shape[1]:
        raise ValueError("the design is rank-deficient (too few distinct cells)")
    if y.sum() == 0 or y.sum() == m.sum():
        raise ValueError(
            "not estimable: every trial " + ("failed" if y.sum() == 0 else "succeeded")
        )
    model = sm.GLM(np.stack([y, m - y], axis=1), X, family=sm.families.Binomial())
    with warnings.catch_warnings():
        # statsmodels also warns for a saturated fit (fitted = observed proportions): not an error
        warnings.simplefilter("ignore", PerfectSeparationWarning)
        res = model.fit(method="IRLS", maxiter=max_iter, tol=tol)
    if not res.converged or np.any(np.asarray(res.bse) > SEPARATED_SE):
        raise ValueError("not estimable: the cells separate (an outcome is certain on one side)")
    low_high = np.asarray(res.conf_int(alpha=1.0 - confidence))
    coefs = [
        Coefficient(n, float(b), float(s), float(lo), float(hi), float(z), float(p))
        for n, b, s, (lo, hi), z, p in zip(
            names, res.params, res.bse, low_high, res.tvalues, res.pvalues, strict=True
        )
    ]
    return GLMFit(coefs, int(len(y)), float(res.deviance), bool(res.converged))
