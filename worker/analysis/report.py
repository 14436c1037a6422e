"""All of the study's curvature statistics for one evaluation run, as JSON-able data.

Input: per rollout, the constraint errors at each predicted knot point and the Kretschmann
scalar at that knot's configuration, plus the outcome. Output: pooled Pearson/Spearman
(nominal p-values and rollout-cluster bootstrap CIs), rollout-level mean/max curvature,
per-outcome KDEs and the three-way JS divergence of mean and max curvature with a
permutation p-value (docs/specs/statistics.md). The job, storage and pages are elsewhere;
this is pure.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field

import numpy as np

from control.vocab import CONSTRAINED_OUTCOMES, ERROR_KEYS, OUTCOMES
from worker.analysis.bootstrap import cluster_bootstrap_correlations
from worker.analysis.correlate import pearson, pearson_log, spearman
from worker.analysis.divergence import (
    MIN_GROUP,
    DegenerateGroupError,
    js_divergence,
    kde_curves,
    permutation_test,
)


@dataclass(frozen=True)
class RolloutRecord:
    """One rollout. K, pos_err (m), rot_err (rad): (T,) per predicted knot, aligned."""

    rollout_id: str | int
    outcome: str
    K: np.ndarray
    pos_err: np.ndarray
    rot_err: np.ndarray

    @classmethod
    def from_mapping(cls, m: Mapping) -> RolloutRecord:
        return cls(
            rollout_id=m.get("rollout_id", m.get("id", "")),
            outcome=str(m["outcome"]),
            K=np.asarray(m["K"], dtype=float).ravel(),
            pos_err=np.asarray(m["pos_err"], dtype=float).ravel(),
            rot_err=np.asarray(m["rot_err"], dtype=float).ravel(),
        )


@dataclass(frozen=True)
class AnalysisConfig:
    """kde_scale: 'linear' (the paper's, assumed) or 'log' (KDE of log K); JS is not invariant."""

    n_boot: int = 1000
    n_perm: int = 999
    seed: int = 0
    confidence: float = 0.95
    kde_scale: str = "linear"
    curve_points: int = 257


def _clean(obj):
    """numpy scalars/arrays -> Python; NaN/inf -> None, recursively."""
    if isinstance(obj, dict):
        return {str(k): _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _clean(obj.tolist())
    if isinstance(obj, (np.floating, float)):
        return float(obj) if math.isfinite(obj) else None
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.bool_):
        return bool(obj)
    return obj


def rollout_curvature(K: np.ndarray) -> tuple[float | None, float | None]:
    """(mean_t K_t, max_t K_t) over finite knots of one rollout; None if there are none."""
    k = np.asarray(K, dtype=float)
    k = k[np.isfinite(k)]
    return (float(k.mean()), float(k.max())) if k.size else (None, None)


def correlation_block(
    err: np.ndarray, K: np.ndarray, cluster: np.ndarray, config: AnalysisConfig
) -> dict:
    """Nominal Pearson / Spearman / log-log Pearson and their rollout-bootstrap CIs."""
    boot = cluster_bootstrap_correlations(
        err, K, cluster, config.n_boot, config.seed, config.confidence
    )
    return {
        "pearson": pearson(err, K).to_dict(),
        "spearman": spearman(err, K).to_dict(),
        "pearson_log": pearson_log(err, K).to_dict(),
        "bootstrap": {k: v.to_dict() for k, v in boot.items()},
        "n_rollouts": int(np.unique(cluster).size),
    }


def divergence_block(
    values: Sequence[float], outcomes: Sequence[str], config: AnalysisConfig
) -> dict:
    """KDE per constrained outcome, JS (nats), integration error and permutation p-value."""
    v = np.asarray(values, dtype=float)
    o = np.asarray(outcomes)
    keep = np.isfinite(v) & (v > 0 if config.kde_scale == "log" else True)
    if config.kde_scale == "log":
        v = np.log(np.where(keep, v, 1.0))
    groups = {c: v[keep & (o == c)] for c in CONSTRAINED_OUTCOMES}
    out: dict = {
        "scale": config.kde_scale,
        "group_sizes": {c: int(g.size) for c, g in groups.items()},
        "small_groups": [c for c, g in groups.items() if g.size < MIN_GROUP],
        "js_max_possible": math.log(len(CONSTRAINED_OUTCOMES)),
    }
    try:
        values_by_group = list(groups.values())
        res = js_divergence(values_by_group)
        perm = permutation_test(values_by_group, config.n_perm, config.seed)
        x, dens = kde_curves(values_by_group, config.curve_points)
    except DegenerateGroupError as exc:
        return out | {"status": "undefined", "reason": str(exc), "js": None}
    finite_null = perm.null[np.isfinite(perm.null)]
    return out | {
        "status": "ok",
        "js": res.js,
        "integration_error": res.integration_error,
        "quadrature_points": res.n_points,
        "bandwidths": dict(zip(CONSTRAINED_OUTCOMES, res.bandwidths.tolist(), strict=True)),
        "pvalue": perm.pvalue,
        "n_perm": int(perm.null.size),
        "n_perm_valid": perm.n_valid,
        "null_mean": float(finite_null.mean()) if finite_null.size else None,
        "null_p95": float(np.quantile(finite_null, 0.95)) if finite_null.size else None,
        "curves": {"x": x, **dict(zip(CONSTRAINED_OUTCOMES, dens, strict=True))},
    }


@dataclass
class _Pooled:
    K: list = field(default_factory=list)
    err: dict = field(default_factory=lambda: {k: [] for k in ERROR_KEYS})
    cluster: list = field(default_factory=list)


def analyze_rollouts(
    records: Sequence[RolloutRecord | Mapping], config: AnalysisConfig | None = None
) -> dict:
    """Every statistic of the curvature study for one run, as plain JSON-able data.

    records: one per rollout (RolloutRecord or a mapping with keys rollout_id, outcome
    in {'I','II','III','IV'}, K, pos_err, rot_err). Correlations pool all knots of all
    rollouts; the JS compares rollout mean/max curvature across outcomes I, II, III.
    """
    config = config or AnalysisConfig()
    recs = [r if isinstance(r, RolloutRecord) else RolloutRecord.from_mapping(r) for r in records]
    for r in recs:
        if r.outcome not in OUTCOMES:
            raise ValueError(f"rollout {r.rollout_id!r}: outcome {r.outcome!r} not in {OUTCOMES}")
        if not (r.K.shape == r.pos_err.shape == r.rot_err.shape):
            raise ValueError(f"rollout {r.rollout_id!r}: K and errors must align per knot")
    pooled = _Pooled()
    rollouts = []
    for i, r in enumerate(recs):
        pooled.K.append(r.K)
        for k in ERROR_KEYS:
            pooled.err[k].append(getattr(r, k))
        pooled.cluster.append(np.full(r.K.size, i))
        k_mean, k_max = rollout_curvature(r.K)
        rollouts.append(
            {"rollout_id": r.rollout_id, "outcome": r.outcome, "n_knots": int(r.K.size),
             "K_mean": k_mean, "K_max": k_max}
        )  # fmt: skip
    K = np.concatenate(pooled.K) if recs else np.zeros(0)
    cluster = np.concatenate(pooled.cluster) if recs else np.zeros(0, dtype=int)
    correlation = {
        k: correlation_block(
            np.concatenate(pooled.err[k]) if recs else np.zeros(0), K, cluster, config
        )
        for k in ERROR_KEYS
    }
    with_knots = [r for r in rollouts if r["K_mean"] is not None]
    outcomes = [r["outcome"] for r in with_knots]
    divergence = {
        stat: divergence_block([r[stat] for r in with_knots], outcomes, config)
        for stat in ("K_mean", "K_max")
    }
    return _clean(
        {
            "config": asdict(config),
            "n_rollouts": len(recs),
            "n_pairs": int(K.size),
            "outcome_counts": {c: sum(r.outcome == c for r in recs) for c in OUTCOMES},
            "correlation": correlation,
            "rollouts": rollouts,
            "divergence": divergence,
        }
    )
