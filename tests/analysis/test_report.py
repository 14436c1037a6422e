"""analyze_rollouts: JSON-able output whose numbers match direct computations."""

import json

import numpy as np
import pytest
from scipy import stats

from control.comparison import summarize_across_policies
from worker.analysis.divergence import js_divergence
from worker.analysis.report import AnalysisConfig, analyze_rollouts

FAST = AnalysisConfig(n_boot=200, n_perm=199, seed=0)


def make_records(seed=0, n=60, separated=False):
    rng = np.random.default_rng(seed)
    outcomes = ["I"] * 30 + ["II"] * 12 + ["III"] * 10 + ["IV"] * (n - 52)
    recs = []
    for i, o in enumerate(outcomes):
        T = 0 if o == "IV" else int(rng.integers(5, 30))
        shift = {"I": 0.0, "II": 3.0, "III": 6.0}.get(o, 0.0) if separated else 0.0
        K = np.exp(rng.normal(0.2, 0.3, T)) + shift
        e = 1e-3 * (1 + 0.5 * K) * rng.lognormal(0, 0.5, T)
        recs.append({"rollout_id": f"r{i}", "outcome": o, "K": K, "pos_err": e,
                     "rot_err": 1e-2 * rng.lognormal(0, 0.5, T)})  # fmt: skip
    return recs


def test_output_is_strict_json_and_matches_direct_statistics():
    recs = make_records()
    out = analyze_rollouts(recs, FAST)
    json.dumps(out, allow_nan=False)
    K = np.concatenate([r["K"] for r in recs])
    e = np.concatenate([r["pos_err"] for r in recs])
    corr = out["correlation"]["pos_err"]
    assert corr["pearson"]["statistic"] == pytest.approx(stats.pearsonr(e, K).statistic)
    assert corr["spearman"]["pvalue"] == pytest.approx(stats.spearmanr(e, K).pvalue)
    boot = corr["bootstrap"]["spearman"]
    assert boot["low"] < corr["spearman"]["statistic"] < boot["high"]
    assert corr["n_rollouts"] == 52 and out["n_pairs"] == K.size
    for r, rec in zip(out["rollouts"], recs, strict=True):
        if rec["K"].size:
            assert r["K_mean"] == pytest.approx(rec["K"].mean())
            assert r["K_max"] == pytest.approx(rec["K"].max())
        else:
            assert r["K_mean"] is None and r["outcome"] == "IV"
    div = out["divergence"]["K_mean"]
    assert div["group_sizes"] == {"I": 30, "II": 12, "III": 10}  # IV excluded
    means = {
        o: [r["K_mean"] for r in out["rollouts"] if r["outcome"] == o] for o in ("I", "II", "III")
    }
    assert div["js"] == pytest.approx(js_divergence(list(means.values())).js, abs=1e-12)
    assert 0 < div["pvalue"] <= 1 and div["n_perm"] == 199
    assert len(div["curves"]["x"]) == len(div["curves"]["I"]) > 100


def test_separated_outcomes_are_detected():
    out = analyze_rollouts(make_records(separated=True), FAST)
    for stat in ("K_mean", "K_max"):
        d = out["divergence"][stat]
        assert d["js"] > 0.9 and d["pvalue"] == pytest.approx(1 / 200)


def test_log_scale_and_small_or_degenerate_groups():
    recs = make_records()
    log_out = analyze_rollouts(recs, AnalysisConfig(n_boot=50, n_perm=99, kde_scale="log"))
    means = {
        o: [np.log(r["K"].mean()) for r in recs if r["outcome"] == o and r["K"].size]
        for o in ("I", "II", "III")
    }
    assert log_out["divergence"]["K_mean"]["js"] == pytest.approx(
        js_divergence(list(means.values())).js, abs=1e-12
    )
    few = [r for r in recs if r["outcome"] != "III"][:40] + [
        r for r in recs if r["outcome"] == "III"
    ][:1]
    out = analyze_rollouts(few, FAST)
    assert out["divergence"]["K_mean"]["status"] == "undefined"
    assert "III" in out["divergence"]["K_mean"]["small_groups"]
    json.dumps(out, allow_nan=False)


def test_invalid_records_are_rejected():
    rec = make_records(n=52)[0]
    with pytest.raises(ValueError):
        analyze_rollouts([rec | {"outcome": "V"}], FAST)
    with pytest.raises(ValueError):
        analyze_rollouts([rec | {"pos_err": rec["pos_err"][:-1]}], FAST)


def test_summary_across_policies():
    results = [analyze_rollouts(make_records(seed=s), FAST) for s in range(3)]
    summary = summarize_across_policies(results)
    vals = np.array([r["correlation"]["pos_err"]["pearson"]["statistic"] for r in results])
    s = summary["pos_err.pearson"]
    assert s["mean"] == pytest.approx(vals.mean()) and s["std"] == pytest.approx(vals.std(ddof=1))
    assert (s["min"], s["max"]) == pytest.approx((vals.min(), vals.max()))
    assert summary["n_policies"] == 3 and summary["js.K_max"]["n"] == 3
