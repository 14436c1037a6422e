"""Typed results stored on rows: dataset statistics (with the study's Table I), an evaluation
run's summary and its curvature analysis. The worker builds them, the DB stores their JSON,
the API uses them as response models and the pages read their attributes; nested blobs that
only plots read (histograms, curves, scatter samples) stay open dictionaries."""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel, ConfigDict, Field

from control.vocab import OUTCOMES


class _Result(BaseModel):
    # extra="allow": a row written by a newer worker still loads in an older app
    model_config = ConfigDict(extra="allow", from_attributes=True)


class ErrorStats(_Result):
    """Distribution of a constraint error: n, mean, std (ddof 0), min, max and quantiles."""

    n: int = 0
    mean: float | None = None
    std: float | None = None
    min: float | None = None
    max: float | None = None
    q05: float | None = None
    q25: float | None = None
    q50: float | None = None
    q75: float | None = None
    q95: float | None = None


class WilsonInterval(_Result):
    """Two-sided Wilson score interval on a proportion (docs/specs/statistics.md §4).

    Proportions in [0, 1]: p_hat = x/n; center = p~; half_width = w; low/high = p~ -/+ w
    (inside [0, 1]). `worker/evaluation/stats.wilson_interval` computes it.
    """

    model_config = ConfigDict(extra="allow", from_attributes=True, frozen=True)

    x: int
    n: int
    confidence: float
    z: float
    p_hat: float
    center: float
    half_width: float
    low: float
    high: float

    @property
    def counts(self) -> tuple[float, float]:
        """(low, high) in successes."""
        return self.low * self.n, self.high * self.n

    @property
    def percent(self) -> tuple[float, float]:
        """(low, high) in percent."""
        return 100.0 * self.low, 100.0 * self.high

    @property
    def plus_minus_counts(self) -> tuple[float, float]:
        """(+up, -down) distances from x in successes: the asymmetric "+up / -down"."""
        return (self.high - self.p_hat) * self.n, (self.p_hat - self.low) * self.n

    def to_dict(self) -> dict:
        return self.model_dump()


class DatasetStats(_Result):
    """Counts, lengths and Table I transport errors (means over episodes of each episode's
    mean; `transport_*` from the commanded joints, `measured_transport_*` from the simulated
    ones). A subset's stats describe its own episodes."""

    episodes: int = 0
    outcomes: dict[str, int] = Field(default_factory=dict)
    length_mean: float | None = None
    length_std: float | None = None
    duration_s_mean: float | None = None
    transport_pos_err_cm_mean: float | None = None
    transport_pos_err_cm_std: float | None = None
    transport_rot_err_deg_mean: float | None = None
    transport_rot_err_deg_std: float | None = None
    measured_transport_pos_err_cm_mean: float | None = None
    measured_transport_pos_err_cm_std: float | None = None
    measured_transport_rot_err_deg_mean: float | None = None
    measured_transport_rot_err_deg_std: float | None = None
    derived_from: int | None = None


class RunErrors(_Result):
    """Constraint error at predicted knots while both grippers hold the box."""

    pos_cm: ErrorStats = ErrorStats()
    rot_deg: ErrorStats = ErrorStats()
    per_trial_means: dict[str, Any] = Field(default_factory=dict)
    by_outcome: dict[str, Any] = Field(default_factory=dict)
    n_knots: int = 0
    n_predictions: int = 0


class CorrelationStat(_Result):
    statistic: float | None = None


class ErrorCorrelation(_Result):
    """One error's coefficients against K, with rollout-cluster bootstrap intervals."""

    pearson: CorrelationStat = CorrelationStat()
    spearman: CorrelationStat = CorrelationStat()
    pearson_log: CorrelationStat = CorrelationStat()
    bootstrap: dict[str, Any] = Field(default_factory=dict)
    n_rollouts: int = 0


class AnalysisReport(_Result):
    """Curvature of the constraint manifold against knot error, pooled over a run's trials:
    correlations per error (`pos_err`, `rot_err`) and coefficient (`pearson`, `spearman`,
    `pearson_log`), and JS divergences of K_mean / K_max between outcomes."""

    n_rollouts: int = 0
    n_pairs: int = 0
    outcome_counts: dict[str, int] = Field(default_factory=dict)
    correlation: dict[str, ErrorCorrelation] = Field(default_factory=dict)
    divergence: dict[str, dict[str, Any]] = Field(default_factory=dict)
    config: dict[str, Any] = Field(default_factory=dict)
    scatter: dict[str, list[float]] = Field(default_factory=dict)


class RunSummary(_Result):
    """What an evaluation run's page, the comparison view and the study tables read."""

    status: str = "completed"
    n: int = 0
    counts: dict[str, int] = Field(default_factory=lambda: {o: 0 for o in OUTCOMES})
    rates: dict[str, float] = Field(default_factory=dict)
    binary_success_rate: float | None = None
    full_success_rate: float | None = None
    wilson_full_success: WilsonInterval | None = None
    wilson_binary_success: WilsonInterval | None = None
    interval_note: str = ""
    errors: RunErrors = RunErrors()
    histograms: dict[str, Any] = Field(default_factory=dict)
    timing: dict[str, Any] = Field(default_factory=dict)
    artifacts: dict[str, Any] = Field(default_factory=dict)
    restarts: int = 0
    resumed: bool = False
    execution: dict[str, Any] = Field(default_factory=lambda: {"mode": "plain"})
    command_errors: dict[str, Any] = Field(default_factory=dict)  # executed commands, held
    projection: dict[str, Any] = Field(default_factory=dict)  # projected / fallback counts
    force: dict[str, Any] = Field(default_factory=dict)  # internal force (internal_force.md)
    analysis: AnalysisReport | None = None
