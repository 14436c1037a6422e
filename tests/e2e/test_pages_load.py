"""Every page's script runs in a real browser without an uncaught error, on seeded rows: the run
page draws a stored curvature analysis, the comparison page shows the server's across-policy
summary, and a job that fails shows its last error line through the shared job component."""

from __future__ import annotations

import numpy as np
import pytest

from control.comparison import summarize_across_policies
from control.world import WORLDS
from tests.e2e.conftest import screenshot

pytestmark = pytest.mark.e2e


def _analysis(seed: int) -> dict:
    from worker.analysis.report import AnalysisConfig, analyze_rollouts

    rng = np.random.default_rng(seed)
    records = []
    for i, outcome in enumerate(["I"] * 12 + ["II"] * 6 + ["III"] * 6 + ["IV"] * 2):
        T = 0 if outcome == "IV" else 12
        K = np.exp(rng.normal(0.2, 0.3, T))
        records.append({"rollout_id": f"r{i}", "outcome": outcome, "K": K,
                        "pos_err": 1e-3 * (1 + K) * rng.lognormal(0, 0.5, T),
                        "rot_err": 1e-2 * rng.lognormal(0, 0.5, T)})  # fmt: skip
    out = analyze_rollouts(records, AnalysisConfig(n_boot=50, n_perm=49, seed=0))
    out["scatter"] = {"K": [1.0, 2.0], "pos_cm": [0.1, 0.2], "rot_deg": [1.0, 2.0]}
    return out


def _seed(data_dir) -> list[dict]:
    from control.db import make_engine, make_session_factory, session_scope
    from control.models import Dataset, Episode, EvalRun, Policy
    from control.settings import Settings

    world = WORLDS["firm-16N"].model_dump(mode="json")
    analyses = [_analysis(0), _analysis(1)]
    with session_scope(make_session_factory(make_engine(Settings(data_dir=data_dir).db_url))) as s:
        ds = Dataset(name="seeded", kind="scripted", world=world, stats={"episodes": 1})
        s.add(ds)
        s.flush()
        s.add(Episode(dataset_id=ds.id, index=0, length=3))
        policy = Policy(name="seeded-policy", dataset_id=ds.id, world=world)
        s.add(policy)
        s.flush()
        for a in analyses:
            s.add(EvalRun(n_trials=0, policy_id=policy.id, world=world, summary={"analysis": a}))
    return analyses


def test_every_page_runs_its_script_cleanly(system, browser_page):
    page, url = browser_page, system.url
    analyses = _seed(system.data_dir)
    errors: list[str] = []
    page.on("pageerror", lambda err: errors.append(f"{page.url}: {err}"))
    for path in ("/", "/jobs", "/datasets", "/datasets/1", "/training", "/training/1",
                 "/evaluation", "/studies", "/teleop"):  # fmt: skip
        page.goto(f"{url}{path}")
        page.wait_for_load_state("networkidle")
    assert page.locator("#teleop-job").inner_text() == "none"

    page.goto(f"{url}/evaluation/1")
    page.wait_for_selector("#analysis-body:not([hidden])", timeout=30_000)
    assert page.locator("#js-table tbody tr").count() == 2
    assert "firm-16N (16 N)" in page.locator("#world .world-label").inner_text()
    # the analysis job fails (the run has no trials): the job component says why
    page.click("#analyze-btn")
    page.wait_for_selector("#analysis-job:not([hidden])", timeout=30_000)
    page.wait_for_function(
        "() => document.querySelector('#notice').textContent.startsWith('Analysis failed: ')"
        " && document.querySelector('#notice').textContent.length > 17",
        timeout=120_000,
    )
    assert page.locator("#analysis-job [role=progressbar]").get_attribute("class") == "bar failed"

    page.goto(f"{url}/evaluation/compare?runs=1,2")
    page.wait_for_selector("#success-bars .barlayer .trace", state="attached", timeout=30_000)
    assert page.locator("#curv-table tbody tr[data-run-id]").count() == 2
    s = summarize_across_policies(analyses)["pos_err.pearson"]
    footer = page.locator("#curv-table tfoot .summary-row").inner_text()
    assert "2 policies" in footer
    assert f"{s['mean']:.3f} ± {s['std']:.3f} ({s['min']:.3f} to {s['max']:.3f})" in footer
    screenshot(page, "evaluation_compare")
    assert not errors, errors
