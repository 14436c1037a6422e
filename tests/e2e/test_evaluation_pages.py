"""The evaluation pages in a real browser, on seeded runs, asserting what a user sees: the
Wilson whisker of a run with no full success, each trial's reason and duration, histograms on
the data's range and empty ones said in words, an analysis without comparable groups said in
words (no "undefined"), the comparison naming runs by policy and execution with force next to
success and error and counting only policies with data, and one trial's force over time."""

from __future__ import annotations

import numpy as np
import pytest

from control.world import WORLDS
from tests.e2e.conftest import screenshot
from tests.e2e.test_pages_load import _analysis
from worker.evaluation.stats import wilson_interval

pytestmark = pytest.mark.e2e
FORCE = {"n_trials": 1, "n_knots": 40, "f_mean": 6.5, "f_max": 40.0, "filter": "carried",
         "per_trial": {"f_max": {"n": 1, "q50": 16.0}}}  # fmt: skip


def _no_groups() -> dict:
    """An analysis of a run where every rollout succeeded with the same error: no comparable
    outcome groups and no correlation."""
    from worker.analysis.report import AnalysisConfig, analyze_rollouts

    rng = np.random.default_rng(3)
    flat = {"pos_err": np.full(5, 1e-3), "rot_err": np.full(5, 1e-2)}
    recs = [{"rollout_id": f"r{i}", "outcome": "I", "K": np.exp(rng.normal(0, 0.3, 5)), **flat}
            for i in range(6)]  # fmt: skip
    return analyze_rollouts(recs, AnalysisConfig(n_boot=20, n_perm=19, seed=0))


def _summary(counts: dict, *, hist_top: float | None, execution: dict, force: dict | None,
             analysis: dict | None) -> dict:  # fmt: skip
    n = sum(counts.values())
    x = counts["I"]
    hist = {"edges": [0.0], "counts": [], "overflow": 0}
    if hist_top is not None:
        edges = list(np.linspace(0.0, hist_top, 51))
        hist = {"edges": edges, "counts": [0] * 10 + [5] * 30 + [0] * 10, "overflow": 0}
    stats = {"n": 150, "mean": 0.01, "std": 0.002, "q50": 0.01} if hist_top else {"n": 0}
    return {"n": n, "counts": counts, "binary_success_rate": (x + counts["II"]) / n,
            "full_success_rate": x / n, "wilson_full_success": wilson_interval(x, n).model_dump(),
            "wilson_binary_success": wilson_interval(x + counts["II"], n).model_dump(),
            "errors": {"pos_cm": stats, "rot_deg": stats},
            "histograms": {"pos_cm": hist, "rot_deg": hist}, "execution": execution,
            "force": force or {}, "analysis": analysis}  # fmt: skip


def _seed(data_dir) -> None:
    from control.db import make_engine, make_session_factory, session_scope
    from control.models import Dataset, EvalRun, EvalTrial, Policy
    from control.settings import Settings

    world = WORLDS["firm-16N"].model_dump(mode="json")
    rel = "evals/job_000002/trials/trial_00000.npz"
    (data_dir / rel).parent.mkdir(parents=True)
    t = np.arange(30) / 10
    f = np.full((30, 6), np.nan)
    f[10:25, 0], f[10:25, 1] = 5.0, np.linspace(2.0, 30.0, 15)
    held = np.zeros(30, dtype=bool)
    held[8:26] = True
    np.savez(data_dir / rel, t=t, knot_held=held, internal_force=f, cmd_pos_cm=np.full(30, np.nan),
             chunk_t=np.array([0.0, 0.8, 1.6]), chunk_held=np.array([False, True, True]),
             chunk_pos_cm=np.full((3, 16), 0.4))  # fmt: skip
    with session_scope(make_session_factory(make_engine(Settings(data_dir=data_dir).db_url))) as s:
        ds = Dataset(name="seeded", kind="scripted", world=world, stats={"episodes": 1})
        s.add(ds)
        s.flush()
        policy = Policy(name="cpu16-seeded", dataset_id=ds.id, world=world)
        s.add(policy)
        s.flush()
        zero = EvalRun(n_trials=10, policy_id=policy.id, world=world, summary=_summary(
            {"I": 0, "II": 0, "III": 7, "IV": 3}, hist_top=None, execution={"mode": "plain"},
            force=None, analysis=_no_groups()))  # fmt: skip
        proj = EvalRun(n_trials=10, policy_id=policy.id, world=world, summary=_summary(
            {"I": 8, "II": 1, "III": 1, "IV": 0}, hist_top=0.02, force=FORCE,
            execution={"mode": "project", "projection": {"leader": "left", "interpolation": False}},
            analysis=_analysis(0)))  # fmt: skip
        third = EvalRun(n_trials=10, policy_id=policy.id, world=world, summary=_summary(
            {"I": 5, "II": 0, "III": 5, "IV": 0}, hist_top=0.5, execution={"mode": "plain"},
            force=None, analysis=_analysis(1)))  # fmt: skip
        s.add_all([zero, proj, third])
        s.flush()
        s.add(EvalTrial(run_id=zero.id, index=0, seed=1, outcome="IV", box_pose=[0, 0.6, 0],
                        metrics={"reason": "never lifted: released before the lift", "t_end": 1.0,
                                 "pos_cm_mean": None, "n_knots": 0}))  # fmt: skip
        s.add(EvalTrial(run_id=proj.id, index=0, seed=2, outcome="I", box_pose=[0, 0.6, 0],
                        metrics={"reason": "placed on the target shelf", "t_end": 12.3,
                                 "f_int_mean": 5.0, "f_int_max": 30.0},
                        artifact_path=rel))  # fmt: skip


def test_evaluation_pages_say_what_they_show(system, browser_page):
    page, url = browser_page, system.url
    _seed(system.data_dir)
    errors: list[str] = []
    page.on("pageerror", lambda err: errors.append(f"{page.url}: {err}"))

    # run 1: no full success, no held knots, an analysis without comparable groups
    page.goto(f"{url}/evaluation/1")
    page.wait_for_selector("#success-bar .errorbar path", state="attached", timeout=30_000)
    widths = page.eval_on_selector_all(
        "#success-bar .errorbar path", "els => els.map(e => e.getBBox().width)"
    )
    w = wilson_interval(0, 10)
    assert w.low == 0 and w.high > 0.25  # a whisker from 0 to ~28 %: it has to be drawn
    assert len(widths) == 1 and widths[0] > 20, widths
    row = page.locator('#trials-table tr[data-trial="0"]')
    assert row.locator(".trial-reason").inner_text() == "never lifted: released before the lift"
    assert row.locator(".trial-duration").inner_text() == "1.0"
    hist = page.locator("#hist-pos")
    assert "no prediction was made while both grippers held the box" in hist.inner_text()
    assert hist.locator(".main-svg").count() == 0  # no empty axes
    page.wait_for_selector("#analysis-body:not([hidden])", timeout=30_000)
    kde = page.locator("#kde-mean").inner_text()
    assert "No JS divergence of the mean curvature" in kde and "I 6, II 0, III 0" in kde
    assert "undefined" not in page.locator("#analysis-panel").inner_text()
    screenshot(page, "evaluation_run_empty_states")

    # run 2: histograms on the data's range, force, one trial's force over time
    page.goto(f"{url}/evaluation/2")
    page.wait_for_selector("#hist-pos .main-svg", timeout=30_000)
    top = page.evaluate("document.getElementById('hist-pos')._fullLayout.xaxis.range[1]")
    assert top == pytest.approx(0.02 * 40 / 50)  # the last bin with data, not 10 cm
    assert page.locator("#error-table .force").inner_text() == "6.50; 16.0 / 40.0"
    page.click('#trials-table .plot-link[data-index="0"]')
    page.wait_for_selector("#trial-force .scatterlayer .trace", state="attached", timeout=30_000)
    assert (
        "ended at 12.3 s (placed on the target shelf)" in page.locator("#trial-title").inner_text()
    )
    colours = page.evaluate("document.getElementById('trial-force').data[1].marker.color")
    assert colours[10] == 2.0 and colours[24] == 30.0  # coloured by the per-knot peak
    assert "internal force on the box" in page.locator("#trial-force .gtitle").text_content()
    screenshot(page, "evaluation_run_trial_force")

    # the comparison: names, force, and the summary row counts policies with data only
    page.goto(f"{url}/evaluation/compare?runs=1,2,3")
    page.wait_for_selector("#compare-table tbody tr", timeout=30_000)
    labels = page.locator("#compare-table tbody tr td:first-child").all_inner_texts()
    assert labels == ["cpu16-seeded · run 1", "cpu16-seeded · project (left) · run 2",
                      "cpu16-seeded · run 3"]  # fmt: skip
    assert page.locator('#curv-table tr[data-run-id="2"] .run-label').inner_text() == labels[1]
    forces = page.locator("#compare-table tbody .force").all_inner_texts()
    assert forces == ["—", "6.50; 16.0 / 40.0", "—"]
    footer = page.locator("#curv-table tfoot .summary-row").inner_text()
    assert "2 policies with data" in footer  # run 1's analysis has no coefficient
    page.wait_for_selector("#success-bars .errorbar path", state="attached", timeout=30_000)
    assert page.locator("#success-bars .errorbar path").count() == 3
    screenshot(page, "evaluation_compare_named")
    assert not errors, errors
