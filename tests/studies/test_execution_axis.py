"""The study definition's `execution` axis: a definition without it plans exactly the jobs (and
content keys) it planned before the axis existed, so a study already running is reported by
the new code; with it, every cell's policy is evaluated once per option, a `plain` option
reuses the evaluation a study without the axis made, and the report has one row per
cell x execution (JSON, CSV, HTML) with the force next to success and constraint error."""

from __future__ import annotations

import csv
import hashlib
import io
import json

import httpx
import pytest
import yaml
from pydantic import ValidationError

from control.db import make_engine, make_session_factory, session_scope
from control.models import Job
from control.studies import ExecutionSpec, StudyDefinition, plan, submit
from tests.conftest import REPO
from tests.studies.test_studies import TWO_BY_TWO
from tests.studies.test_study_pages import STUDY, finish
from worker.evaluation.stats import wilson_interval

# Keys planned by the code before the axis existed (f63e804..96049b5), for TWO_BY_TWO.
KEYS_BEFORE = {
    "source": "111cad36010846579df32500519342f70231c1b9",
    "level/L0": "6e8d97e35ee0f959d25d3e26c507474ee0381b02",
    "level/L3": "75ed7dc66d256f9923025ca5c7e423dff45136c2",
    "subsets": "7c8d63a68ce7ac7d9e8fb34c8dfe6019faca4a5f",
    "train/2/L0/s0": "2b55c0c898aff685e9587c366f6ddf3146ab3999",
    "evaluate/2/L0/s0": "58aa16ea7f84ba604081542c75c91fe8fb3ac78d",
    "analyze/2/L0/s0": "26961d7884e5d6f171af02d00108c24ff86467d8",
    "train/2/L3/s0": "c8d240549ad8db14afa112fb25e8026b564c99e6",
    "evaluate/2/L3/s0": "65de02b60c18ce3e2c5c1a69348b69ab53e0186b",
    "analyze/2/L3/s0": "258b850bcc5672a636d9271c92bc49826f9d9c20",
    "train/3/L0/s0": "7fdba4091578a7f7a4d72efa82be5b911ad0f7f4",
    "evaluate/3/L0/s0": "de075d55a698dca216e2a28155a41d1f287548af",
    "analyze/3/L0/s0": "ce836a8f8680519edb541f956932f3534548d4a3",
    "train/3/L3/s0": "d34e27f313f7a837b800039f793d30fa4444cd24",
    "evaluate/3/L3/s0": "28d615f02d1502992f6e5d3c603a3e1282ba5906",
    "analyze/3/L3/s0": "6d3eece8d6107334adf2cf7bbb5931d4a9d3b7d7",
}  # fmt: skip
# TWO_BY_TWO with the defaults of that code made explicit (the world and the noise filter the
# studies' defaults have since changed), so it plans what that code planned
PRE_SMOOTHING = {**TWO_BY_TWO, "source": {**TWO_BY_TWO["source"], "world": "firm-16N"},
                 "smoothing_s": 0.0}  # fmt: skip
# sha256 of the JSON list of (name, key) of examples/studies/cpu-16N-small.yaml, same code.
SMALL_BEFORE = "2e7b8c18965813c34f88c0e4cdb916039cab361d9ff9dc129e7a0518e31ab316"
AXIS = [
    {"mode": "plain"},
    {"mode": "project", "leader": "left"},
    {"mode": "project", "leader": "left", "project_interpolation": True},
    {"mode": "guide", "guidance_scale": 0.01},
]


def test_a_definition_without_the_axis_plans_the_same_jobs_and_keys_as_before():
    defn = StudyDefinition.model_validate(PRE_SMOOTHING)
    assert defn.execution is None
    assert {j.name: j.key for j in plan(defn)} == KEYS_BEFORE
    # a row stored by that code (no `smoothing_s` key) is read as unfiltered: same keys
    row = defn.model_dump(mode="json")
    row.pop("smoothing_s")
    assert {j.name: j.key for j in plan(StudyDefinition.stored(row))} == KEYS_BEFORE
    example = yaml.safe_load((REPO / "examples" / "studies" / "cpu-16N-small.yaml").read_text())
    pairs = [(j.name, j.key) for j in plan(StudyDefinition.stored(example))]
    assert hashlib.sha256(json.dumps(pairs).encode()).hexdigest() == SMALL_BEFORE
    # an old stored config (no `execution` key) validates, and its YAML stays without one
    stored = defn.model_dump(mode="json")
    stored.pop("execution")
    assert StudyDefinition.model_validate(stored) == defn
    assert "execution" not in defn.to_yaml()


def test_the_axis_evaluates_every_cells_policy_once_per_option():
    defn = StudyDefinition.model_validate({**PRE_SMOOTHING, "execution": AXIS})
    assert [e.label for e in defn.execution] == [
        "plain", "project-left", "project-left+interp", "guide-0.01-all"]  # fmt: skip
    jobs = plan(defn)
    by = {j.name: j for j in jobs}
    kinds = [j.kind for j in jobs]
    assert kinds.count("train_policy") == 4  # one policy per cell, whatever the axis
    assert kinds.count("evaluate") == kinds.count("analyze_run") == 4 * len(AXIS)
    assert len({j.key for j in jobs}) == len(jobs)
    ev = {e.label: by["evaluate/2/L3/s0" + ("" if e.label == "plain" else f"/{e.label}")]
          for e in defn.execution}  # fmt: skip
    assert all(j.deps == ["train/2/L3/s0"] for j in ev.values())
    assert ev["plain"].params == {"n_trials": 2, "seed": 0, "processes": 1}
    assert ev["project-left+interp"].params == {
        "n_trials": 2, "seed": 0, "processes": 1, "execution": "project", "leader": "left",
        "project_interpolation": True}  # fmt: skip
    assert ev["guide-0.01-all"].params["execution"] == "guide"
    assert ev["guide-0.01-all"].params["guidance_scale"] == 0.01
    assert by["analyze/2/L3/s0/project-left"].deps == ["evaluate/2/L3/s0/project-left"]
    # the plain option is the evaluation (and analysis) a study without the axis plans: same
    # names and keys (reused), and everything upstream is unchanged
    assert {n: by[n].key for n in KEYS_BEFORE} == KEYS_BEFORE
    assert StudyDefinition.from_yaml(defn.to_yaml()) == defn


def test_axis_options_are_validated():
    with pytest.raises(ValidationError, match="distinct"):
        StudyDefinition(name="s", execution=[{"mode": "plain"}, {"mode": "plain"}])
    with pytest.raises(ValidationError):
        StudyDefinition(name="s", execution=[])
    with pytest.raises(ValidationError):
        StudyDefinition(name="s", execution=[{"mode": "teleport"}])
    with pytest.raises(ValidationError):
        ExecutionSpec(mode="guide", guidance_scale=-1.0)
    named = StudyDefinition(
        name="s", execution=[{"mode": "plain"}, {"mode": "plain", "name": "p2"}]
    )
    assert [e.label for e in named.execution] == ["plain", "p2"]


def test_adding_the_axis_to_a_submitted_study_reuses_its_plain_evaluations(queue):
    defn = StudyDefinition.model_validate(TWO_BY_TWO)
    axis = StudyDefinition.model_validate({**TWO_BY_TWO, "execution": AXIS[:2]})
    with session_scope(queue.sessions) as s:
        first = submit(s, defn)
        again = submit(s, axis)
        assert again.reused == first.created  # every job of the study without the axis
        assert again.created == 4 * 2  # one evaluate + analyze per cell for the new option
        params = [j.params for j in s.query(Job).filter(Job.kind == "evaluate")]
        assert sum(p.get("execution") == "project" for p in params) == 4


ROWS = [("L0", "plain"), ("L0", "project-left"), ("L3", "plain"), ("L3", "project-left")]


def _summary_of(node: str) -> dict:
    """Different counts and forces per option, so every row shows its own run."""
    projected = node.endswith("/project-left")
    counts = {"I": 4, "II": 0, "III": 0, "IV": 0} if projected else {"I": 1, "II": 0, "III": 3,
                                                                       "IV": 0}  # fmt: skip
    x = counts["I"]
    force = {"n_trials": 4, "n_knots": 80, "f_mean": 6.5 if projected else 13.5,
             "f_max": 40.0 if projected else 250.0, "filter": "carried",
             "per_trial": {"f_max": {"n": 4, "q50": 16.0 if projected else 18.0},
                           "tension_max": {"n": 4, "q50": 10.0}}}  # fmt: skip
    return {"counts": counts, "binary_success_rate": x / 4, "full_success_rate": x / 4,
            "wilson_full_success": wilson_interval(x, 4),
            "wilson_binary_success": wilson_interval(x, 4), "force": force,
            "command_errors": {"position_cm": {"n": 10, "mean": 0.01 if projected else 0.8,
                                               "max": 0.5}}}  # fmt: skip


def test_the_report_has_one_row_per_cell_and_execution_with_force(live_app, settings):
    defn = StudyDefinition.model_validate(
        {**STUDY, "name": "axis", "execution": [{"mode": "plain"}, {"mode": "project"}]}
    )
    with session_scope(make_session_factory(make_engine(settings.db_url))) as s:
        sid = submit(s, defn).study.id
        ids = finish(s, defn, summary_of=_summary_of)
    url = live_app.url
    status = httpx.get(f"{url}/api/studies/{sid}").json()
    assert [(c["level"], c["execution"]) for c in status["cells"]] == ROWS
    assert status["state"] == "succeeded"
    report = httpx.get(f"{url}/api/studies/{sid}/report.json").json()
    assert report["executions"] == ["plain", "project-left"]
    rows = {(c["level"], c["execution"]): c for c in report["cells"]}
    assert len(rows) == 4
    for lv in ("L0", "L3"):
        plain, proj = rows[(lv, "plain")], rows[(lv, "project-left")]
        assert plain["run_id"] == ids[f"evaluate/2/{lv}/s0"]
        assert proj["run_id"] == ids[f"evaluate/2/{lv}/s0/project-left"]
        assert plain["policy_id"] == proj["policy_id"] == ids[f"train/2/{lv}/s0"]
        assert (plain["outcomes"]["I"], proj["outcomes"]["I"]) == (1, 4)
        assert plain["force"]["mean"] == 13.5 and proj["force"]["mean"] == 6.5
        assert proj["force"]["peak_median"] == 16.0 and proj["force"]["peak_max"] == 40.0
        assert proj["command_pos_cm"]["mean"] == 0.01
    assert set(report["glm_by_execution"]) == {"plain", "project-left"}

    table = list(csv.DictReader(io.StringIO(httpx.get(f"{url}/api/studies/{sid}/report.csv").text)))
    assert [(r["level"], r["execution"]) for r in table] == ROWS
    assert [float(r["force_mean_n"]) for r in table] == [13.5, 6.5, 13.5, 6.5]
    assert [float(r["force_peak_max_n"]) for r in table] == [250.0, 40.0, 250.0, 40.0]

    doc = httpx.get(f"{url}/api/studies/{sid}/report.html").text
    assert doc.count("<td>project-left</td>") >= 4  # the cells table and Table II, 2 rows each
    assert "<td>6.50; 16.0 / 40.0</td>" in doc and "<td>13.50; 18.0 / 250.0</td>" in doc
    figs = httpx.get(f"{url}/api/studies/{sid}/figures.json").json()
    bars = [t for t in figs["fig3"]["data"] if t["type"] == "bar"]
    assert bars[0]["x"][1] == ["L0 s0 plain", "L0 s0 project-left", "L3 s0 plain",
                               "L3 s0 project-left"]  # fmt: skip
    page = httpx.get(f"{url}/studies/{sid}").text
    assert 'data-cell="2/L0/s0/project-left"' in page and "<th>execution</th>" in page
