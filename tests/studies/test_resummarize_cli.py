"""`python -m worker resummarize STUDY`, run as a real subprocess on a temporary data dir: a
study's run summaries (and so its report) are rebuilt from what the runs stored, without a
rollout: a simulated run's from its trial records (a real scripted evaluation), a
hand-labelled run's from its labels; a run without records is skipped with the reason, and an
unknown study is a clear error (exit 2)."""

from __future__ import annotations

import json

import pytest

from control.db import make_engine, make_session_factory, session_scope
from control.hand_labels import relabel
from control.models import EvalRun, EvalTrial, Study
from control.studies import StudyDefinition, job_ids, submit
from control.study_report import study_report
from tests.conftest import json_out, worker_cli
from tests.studies.test_study_pages import STUDY, finish

STALE = {"n": 1, "counts": {"I": 0, "II": 0, "III": 0, "IV": 1}, "binary_success_rate": 0.0}


def test_resummarize_rebuilds_a_studys_runs_from_their_stored_trials(settings):
    data_dir = settings.data_dir
    # a real evaluation: two scripted trials recorded under evals/job_000001
    r = worker_cli(data_dir, "evaluate", "--baseline", "scripted", "--trials", "2", "--inline")
    assert r.returncode == 0, r.stderr
    real = json_out(r.stdout)["run_id"]
    metas = [json.loads(p.read_text()) for p in
             sorted((data_dir / "evals/job_000001/trials").glob("trial_*.json"))]  # fmt: skip
    recorded = {o: sum(m["outcome"] == o for m in metas) for o in ("I", "II", "III", "IV")}
    assert sum(recorded.values()) == 2
    records = sorted((data_dir / "evals/job_000001/trials").iterdir())
    stamps = [p.stat().st_mtime_ns for p in records]

    sessions = make_session_factory(make_engine(settings.db_url))
    defn = StudyDefinition.model_validate(STUDY)
    with session_scope(sessions) as s:
        sid = submit(s, defn).study.id
        ids = finish(s, defn)
        nodes = job_ids(s, defn)
        nodes["evaluate/2/L0/s0"].result = {"run_id": real}  # L0: the real run
        run = s.get(EvalRun, real)
        fresh = dict(run.summary)
        run.summary = {**fresh, **STALE, "force": {}, "analysis": {"kept": True}}  # stale row
        trial_force = {t.index: t.metrics["f_int_max"] for t in run.trials}
        assert fresh["force"]["n_trials"] == 2 and all(v > 0 for v in trial_force.values())
        for t in run.trials:
            t.metrics = {**t.metrics, "f_int_max": -1.0}
        # L3: a hand-labelled run (3 trials, labelled I, IV and not yet) with a stale summary
        hw = s.get(EvalRun, ids["evaluate/2/L3/s0"])
        hw.params = {"labelled_by_hand": True}
        for i, o in enumerate(["I", "IV", None]):
            s.add(EvalTrial(run_id=hw.id, index=i, seed=i, outcome=o, metrics={}))
        hw.summary = {**relabel({}, []), **STALE}
        hw_id = hw.id
        # a third run with no trial records, on a study of its own
        other = StudyDefinition.model_validate(
            {**STUDY, "name": "other", "levels": STUDY["levels"][:1]}
        )
        other_id = submit(s, other).study.id
        finish(s, other)

    r = worker_cli(data_dir, "resummarize", str(sid))
    assert r.returncode == 0, r.stderr
    out = json_out(r.stdout)
    assert out["study"] == sid and out["name"] == "pages"
    rows = {x["cell"]: x for x in out["runs"]}
    assert rows["2/L0/s0"]["status"] == "resummarized" and rows["2/L0/s0"]["run_id"] == real
    assert rows["2/L0/s0"]["counts"] == recorded
    assert rows["2/L3/s0"]["status"] == "relabelled"
    assert rows["2/L3/s0"]["counts"] == {"I": 1, "II": 0, "III": 0, "IV": 1}

    with session_scope(sessions) as s:
        run = s.get(EvalRun, real)
        sm = run.summary
        assert sm["counts"] == recorded == fresh["counts"]
        assert sm["binary_success_rate"] == fresh["binary_success_rate"]
        assert sm["wilson_full_success"] == fresh["wilson_full_success"]
        assert sm["force"] == fresh["force"]
        for key in ("pos_cm", "rot_deg"):  # the records hold the errors' arrays in float32
            new, old = sm["errors"][key], fresh["errors"][key]
            assert new["n"] == old["n"] > 0
            assert new["mean"] == pytest.approx(old["mean"], rel=1e-6)
            assert new["std"] == pytest.approx(old["std"], rel=1e-6)
        assert sm["analysis"] == {"kept": True}  # the curvature analysis is not redone
        assert {t.index: t.metrics["f_int_max"] for t in run.trials} == trial_force
        hw_sm = s.get(EvalRun, hw_id).summary
        assert hw_sm["hardware"]["n_labelled"] == 2 and hw_sm["binary_success_rate"] == 0.5
        cells = {c["key"]: c for c in study_report(s, s.get(Study, sid))["cells"]}
        assert cells["2/L0/s0"]["outcomes"] == recorded  # the report reads the rebuilt rows
        assert (
            cells["2/L3/s0"]["n_trials"] == 2 and cells["2/L3/s0"]["hand_labelled"]["pending"] == 1
        )
    assert sorted((data_dir / "evals/job_000001/trials").iterdir()) == records
    assert [p.stat().st_mtime_ns for p in records] == stamps  # nothing rolled out again
    stored = json.loads((data_dir / "evals/job_000001/summary.json").read_text())
    assert stored["outcomes"]["counts"] == recorded

    # by name; a study whose runs stored no records: skipped, saying why
    r = worker_cli(data_dir, "resummarize", "other")
    assert r.returncode == 0, r.stderr
    (only,) = json_out(r.stdout)["runs"]
    assert only["status"] == "skipped" and "no stored trial records" in only["reason"]
    assert json_out(r.stdout)["study"] == other_id

    for ref in ("nope", "99"):
        r = worker_cli(data_dir, "resummarize", ref)
        assert r.returncode == 2
        assert f"error: study: '{ref}' not found" in r.stderr and "Traceback" not in r.stderr
