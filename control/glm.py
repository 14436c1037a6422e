"""Binomial GLM (logit link) fitted by iteratively reweighted least squares, with Wald
intervals: the study's trends with uncertainty (does success rise with data, fall with
perturbation?) instead of eyeballing bars. Pure numpy so the web app can fit it on request."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.stats import norm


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
    beta = np.zeros(X.shape[1])
    converged = False
    for _ in range(max_iter):
        eta = X @ beta
        p = 1.0 / (1.0 + np.exp(-eta))
        w = np.clip(m * p * (1 - p), 1e-12, None)
        z = eta + (y - m * p) / w
        new = np.linalg.solve(X.T @ (w[:, None] * X), X.T @ (w * z))
        if np.max(np.abs(new - beta)) < tol:
            beta, converged = new, True
            break
        beta = new
    p = 1.0 / (1.0 + np.exp(-(X @ beta)))
    w = np.clip(m * p * (1 - p), 1e-12, None)
    cov = np.linalg.inv(X.T @ (w[:, None] * X))
    se = np.sqrt(np.diag(cov))
    q = float(norm.ppf(0.5 + confidence / 2))
    with np.errstate(divide="ignore", invalid="ignore"):
        dev_terms = 2 * (
            np.where(y > 0, y * np.log(y / (m * p)), 0.0)
            + np.where(m - y > 0, (m - y) * np.log((m - y) / (m * (1 - p))), 0.0)
        )
    coefs = [
        Coefficient(n, float(b), float(s), float(b - q * s), float(b + q * s), float(b / s),
                    float(2 * norm.sf(abs(b / s))))
        for n, b, s in zip(names, beta, se, strict=True)
    ]  # fmt: skip
    return GLMFit(coefs, int(len(y)), float(dev_terms.sum()), converged)
