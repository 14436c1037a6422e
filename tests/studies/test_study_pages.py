"""The Studies pages with a study in the DB: the list shows its state, the study page its grid
with every cell's dataset, policy and run linked, and figures.json the report's chart; the
example study files load and plan."""

from __future__ import annotations

from collections.abc import Callable

import httpx
import pytest

from control.db import make_engine, make_session_factory, session_scope
from control.models import Dataset, EvalRun, Job, JobState, Policy
from control.results import RunSummary
from control.studies import StudyDefinition, job_ids, plan, submit
from tests.conftest import REPO
from worker.evaluation.stats import wilson_interval

STUDY = {
    "name": "pages", "sizes": [2], "levels": [{"name": "L0", "eta": 0.0},
                                           {"name": "L3", "eta": 0.005}],
    "train": {"preset": "smoke"}, "evaluation": {"n_trials": 4}, "analysis": False,
}  # fmt: skip
COUNTS = {"I": 2, "II": 1, "III": 1, "IV": 0}
FULL = wilson_interval(2, 4)


def analysis(r: float, js: float) -> dict:
    """A run's curvature analysis as `analyze_run` stores it (the fields the report reads)."""
    boot = {c: {"low": r - 0.1, "high": r + 0.1} for c in ("pearson", "spearman")}
    corr = {c: {"statistic": r} for c in ("pearson", "spearman", "pearson_log")}
    return {
        "correlation": {e: {**corr, "bootstrap": boot} for e in ("pos_err", "rot_err")},
        "divergence": {k: {"js": js, "pvalue": 0.5} for k in ("K_mean", "K_max")},
    }


def finish(
    s,  # noqa: ANN001
    defn: StudyDefinition,
    analysed: dict | None = None,
    summary_of: Callable[[str], dict] | None = None,
) -> dict[str, int]:
    """Mark every job of the study succeeded with the rows its result names; `analysed`: the
    analysis stored on every run; `summary_of(node)`: a run's summary fields by its node."""
    ids: dict[str, int] = {}
    for node, job in job_ids(s, defn).items():
        if node.startswith(("source", "level/")):
            ds = Dataset(name=f"{defn.name}-{node}", kind="scripted")
            s.add(ds)
            s.flush()
            job.result, ids[node] = {"dataset_id": ds.id}, ds.id
        elif node == "subsets":
            cells = {}
            for size in defn.sizes:
                for lv in defn.levels:
                    ds = Dataset(name=f"{defn.name}-{size}-{lv.name}", kind="subset")
                    s.add(ds)
                    s.flush()
                    cells[f"{size}/{lv.name}"] = ids[f"dataset/{size}/{lv.name}"] = ds.id
            job.result = {"cells": cells}
        elif node.startswith("train/"):
            cell = "/".join(node.split("/")[1:3])
            p = Policy(name=node, dataset_id=ids[f"dataset/{cell}"])
            s.add(p)
            s.flush()
            job.result, ids[node] = {"policy_id": p.id}, p.id
        elif node.startswith("evaluate/"):
            fields = {"n": 4, "counts": COUNTS, "binary_success_rate": 0.75,
                      "full_success_rate": 0.5, "wilson_full_success": FULL,
                      "wilson_binary_success": wilson_interval(3, 4), "analysis": analysed,
                      **(summary_of(node) if summary_of else {})}  # fmt: skip
            summary = RunSummary(**fields)
            train = "train/" + "/".join(node.split("/")[1:4])  # less an execution suffix
            run = EvalRun(n_trials=4, policy_id=ids[train], summary=summary.model_dump(mode="json"))
            s.add(run)
            s.flush()
            job.result, ids[node] = {"run_id": run.id}, run.id
        job.state = JobState.succeeded.value
    s.flush()
    return ids


def test_study_pages_show_state_grid_links_and_the_chart(live_app, settings):
    defn = StudyDefinition.model_validate(STUDY)
    with session_scope(make_session_factory(make_engine(settings.db_url))) as s:
        sid = submit(s, defn).study.id
        ids = finish(s, defn)
    url = live_app.url

    listing = httpx.get(f"{url}/studies").text
    assert f'<a href="/studies/{sid}">pages</a>' in listing
    assert '<td class="state succeeded">succeeded</td>' in listing
    assert 'id="study-form"' in listing and 'id="yaml-file"' in listing

    page = httpx.get(f"{url}/studies/{sid}")
    assert page.status_code == 200
    html = page.text
    assert f'data-study-id="{sid}"' in html
    assert f'href="/api/studies/{sid}/study.yaml"' in html
    for lv in ("L0", "L3"):
        assert f'data-cell="2/{lv}/s0" data-state="succeeded"' in html
        assert f'href="/datasets/{ids[f"dataset/2/{lv}"]}"' in html  # the cell's subset
        assert f'href="/datasets/{ids[f"level/{lv}"]}"' in html  # the level's dataset
        assert f'href="/training/{ids[f"train/2/{lv}/s0"]}"' in html
        assert f'href="/evaluation/{ids[f"evaluate/2/{lv}/s0"]}"' in html
    assert f'href="/datasets/{ids["source"]}"' in html  # the generated source dataset
    assert "<th>analyse</th>" not in html  # analysis off: no stage column
    assert httpx.get(f"{url}/studies/{sid + 1}").status_code == 404

    figs = httpx.get(f"{url}/api/studies/{sid}/figures.json").json()
    bars = [t for t in figs["fig3"]["data"] if t["type"] == "bar"]
    assert [t["name"].split()[0] for t in bars] == ["I", "II", "III", "IV"]
    assert [t["y"] for t in bars] == [[100.0 * n / 4] * 2 for n in COUNTS.values()]
    assert bars[0]["error_y"]["array"] == pytest.approx([100 * FULL.high - 50.0] * 2)


def test_an_analysed_study_shows_the_analyse_stage_and_the_js_figure(live_app, settings):
    defn = StudyDefinition.model_validate({**STUDY, "name": "curv", "analysis": True})
    with session_scope(make_session_factory(make_engine(settings.db_url))) as s:
        sid = submit(s, defn).study.id
        ids = finish(s, defn, analysis(-0.2, 0.03))
    html = httpx.get(f"{live_app.url}/studies/{sid}").text
    assert "<th>analyse</th>" in html
    assert f'href="/evaluation/{ids["evaluate/2/L0/s0"]}#analysis-panel"' in html
    figs = httpx.get(f"{live_app.url}/api/studies/{sid}/figures.json").json()
    assert [t["y"] for t in figs["js"]["data"]] == [[0.03, 0.03], [0.03, 0.03]]


def test_a_refused_study_names_the_field(live_app):
    r = httpx.post(f"{live_app.url}/api/studies", json={**STUDY, "sizes": [2, "x"]})
    assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["body", "sizes", 1]


@pytest.mark.parametrize("name", ["cpu-16N-small", "cpu-compliant-small", "paper"])
def test_example_study_files_load_and_queue(name, queue):
    defn = StudyDefinition.from_yaml((REPO / "examples" / "studies" / f"{name}.yaml").read_text())
    assert defn.name == name and defn.analysis
    # the documented 16 N run used the unfiltered noise; the others the chosen world's
    world, smoothing = ("firm-16N", 0.0) if name == "cpu-16N-small" else ("compliant-9N", 0.25)
    assert (defn.source.world, defn.smoothing_s) == (world, smoothing)
    if name == "paper":
        assert (len(defn.sizes), len(defn.levels), defn.evaluation.n_trials) == (4, 4, 200)
        assert defn.train.preset == "paper" and defn.source.obs_mode == "image"
    elif name == "cpu-compliant-small":
        assert defn.sizes == [50, 100] and [lv.eta for lv in defn.levels] == [0.0, 0.005]
        assert defn.train.overrides == {}  # the preset's full 16000 steps
        assert (defn.train.preset, defn.evaluation.n_trials) == ("cpu", 100)
    else:
        assert defn.sizes == [50, 100] and [lv.eta for lv in defn.levels] == [0.0, 0.005]
        assert (defn.train.preset, defn.evaluation.n_trials) == ("cpu", 100)
        assert (defn.source.n_episodes, defn.source.seed) == (220, 300)
    with session_scope(queue.sessions) as s:  # every planned job's params pass its schema
        assert submit(s, defn).created == len(plan(defn))
        assert s.query(Job).count() == len(plan(defn))
