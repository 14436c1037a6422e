"""A 2 sizes x 2 levels smoke study from a YAML file, drained by two real workers under
`app serve`: the report's counts, Wilson intervals, CSV and HTML (in a real browser)."""

from __future__ import annotations

import csv
import io

import httpx
import pytest
from scipy.stats import binomtest

from tests.conftest import wait_until
from tests.e2e.conftest import RunningSystem, screenshot

STUDY_YAML = """
name: smoke
source: {kind: generate, n_episodes: 6, seed: 1, world: firm-16N}
sizes: [2, 3]
levels: [{name: L0, eta: 0.0}, {name: L3, eta: 0.005}]
train: {preset: smoke, overrides: {train.num_steps: 30, train.checkpoint_every: 30}}
evaluation: {n_trials: 2, max_duration_s: 6.0}
analysis: false
"""


@pytest.mark.e2e
def test_smoke_study_end_to_end(tmp_path, data_dir, browser_page):
    system = RunningSystem(data_dir, workers=2)
    try:
        system.wait_ready()
        url = system.url
        r = httpx.post(f"{url}/api/studies", content=STUDY_YAML,
                       headers={"content-type": "application/yaml"}, timeout=30)  # fmt: skip
        assert r.status_code == 201, r.text
        sid, created = r.json()["id"], r.json()["created_jobs"]
        assert created == 1 + 2 + 1 + 4 * 2  # source, levels, subsets, train+evaluate per cell

        def finished() -> bool:
            st = httpx.get(f"{url}/api/studies/{sid}", timeout=30).json()
            return st["state"] in ("succeeded", "failed", "cancelled")

        wait_until(finished, timeout=1500, interval=2.0, what="the smoke study")
        status = httpx.get(f"{url}/api/studies/{sid}", timeout=30).json()
        assert status["state"] == "succeeded", status
        assert [(c["size"], c["level"]) for c in status["cells"]] == [
            (2, "L0"), (2, "L3"), (3, "L0"), (3, "L3")]  # fmt: skip
        assert all(c["dataset_id"] and c["policy_id"] and c["run_id"] for c in status["cells"])

        report = httpx.get(f"{url}/api/studies/{sid}/report.json", timeout=60).json()
        for cell in report["cells"]:
            assert sum(cell["outcomes"].values()) == cell["n_trials"] == 2
            x = cell["outcomes"]["I"] + cell["outcomes"]["II"]
            ci = binomtest(x, 2).proportion_ci(0.95, method="wilson")
            assert cell["binary_success_wilson"]["low"] == pytest.approx(ci.low, abs=1e-9)
            assert cell["binary_success_wilson"]["high"] == pytest.approx(ci.high, abs=1e-9)
        assert set(report["table1"]) == {"L0", "L3"}
        # the subsets are nested and shared across levels
        ds = {c["level"] + str(c["size"]): c["dataset_id"] for c in status["cells"]}
        src = {
            k: [
                e["attrs"]["source_episode"]
                for e in httpx.get(f"{url}/api/datasets/{v}").json()["episodes"]
            ]
            for k, v in ds.items()
        }
        assert set(src["L02"]) < set(src["L03"]) and src["L02"] == src["L32"]

        rows = list(
            csv.DictReader(io.StringIO(httpx.get(f"{url}/api/studies/{sid}/report.csv").text))
        )
        assert len(rows) == 4 and {r["level"] for r in rows} == {"L0", "L3"}

        again = httpx.post(f"{url}/api/studies/{sid}/resume", timeout=30).json()
        assert again["created_jobs"] == 0  # everything is reused

        page = browser_page
        html_path = tmp_path / "report.html"
        html_path.write_text(httpx.get(f"{url}/api/studies/{sid}/report.html", timeout=60).text)
        page.goto(html_path.as_uri())  # a file: no server, no network
        page.wait_for_selector("#fig3 .plot-container g.barlayer", timeout=30_000)
        assert page.locator("#fig3 g.barlayer path").count() >= 4
        screenshot(page, "study-report")
    finally:
        system.stop()
