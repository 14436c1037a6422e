"""evaluate + analyze_run through a real worker process: DB rows, artifacts, statistics."""

from __future__ import annotations

import numpy as np

from app.db import make_engine, make_session_factory, session_scope
from app.models import EvalRun
from worker.evaluation.record import load_trial


def test_scripted_baseline_evaluation_then_curvature_analysis(settings, queue, workers):
    ev = queue.enqueue("evaluate", {"baseline": "scripted", "n_trials": 2, "seed": 4})
    assert workers.start("--exit-when-idle").wait(timeout=600) == 0
    job = queue.get(ev.id)
    assert job.state == "succeeded", job.error
    params = {"run_id": job.result["run_id"], "n_boot": 200, "n_perm": 199}
    an = queue.enqueue("analyze_run", params)
    assert workers.start("--exit-when-idle").wait(timeout=600) == 0
    assert queue.get(an.id).state == "succeeded", queue.get(an.id).error
    engine = make_engine(settings.db_url)
    with session_scope(make_session_factory(engine)) as s:
        run = s.get(EvalRun, job.result["run_id"])
        summary, trials = run.summary, [(t.index, t.seed, t.outcome, t.metrics) for t in run.trials]
        out_dir = settings.data_dir / run.params["out_dir"]
        grip = run.params["grip_force_n"]
    engine.dispose()
    assert summary["n"] == 2 and sum(summary["counts"].values()) == 2
    assert grip == 9.0  # the baseline's world: the generation default
    assert summary["binary_success_rate"] == (summary["counts"]["I"] + summary["counts"]["II"]) / 2
    w = summary["wilson_full_success"]
    assert 0 <= w["low"] <= summary["full_success_rate"] <= w["high"] <= 1
    assert [t[0] for t in trials] == [0, 1] and trials[0][1] != trials[1][1]
    # the scripted demonstrator keeps the lock: its knot errors are tracking error only
    assert summary["errors"]["pos_cm"]["mean"] < 0.5
    rec = load_trial(out_dir, 0)
    assert rec.arrays["chunks"].shape[1:] == (16, 16)
    analysis = summary["analysis"]
    held = int(rec.arrays["chunk_held"].sum()) + int(
        load_trial(out_dir, 1).arrays["chunk_held"].sum()
    )
    assert analysis["n_pairs"] == 16 * held  # every held knot got a curvature value
    assert np.all(np.asarray(analysis["scatter"]["K"]) > 0)
    assert -1 <= analysis["correlation"]["pos_err"]["pearson"]["statistic"] <= 1


def test_policy_is_evaluated_in_its_training_world_unless_asked(settings):
    """A policy trained on a subset of a 16 N dataset is evaluated at 16 N by default."""
    from types import SimpleNamespace

    from app.job_params import EvaluateParams
    from app.models import Dataset, Policy
    from worker.jobs.evaluation import evaluation_grip_force

    engine = make_engine(settings.db_url)
    sessions = make_session_factory(engine)
    with session_scope(sessions) as s:
        parent = Dataset(name="firm", kind="scripted", params={"grip_force_n": 16.0})
        s.add(parent)
        s.flush()
        sub = Dataset(name="firm-10", kind="subset", parent_id=parent.id, params={"n": 10})
        s.add(sub)
        s.flush()
        policy = Policy(name="p", dataset_id=sub.id, preset="smoke", config={})
        s.add(policy)
        s.flush()
        policy_id = policy.id
    ctx = SimpleNamespace(sessions=sessions)
    assert evaluation_grip_force(ctx, EvaluateParams(policy_id=policy_id)) == 16.0
    asked = EvaluateParams(policy_id=policy_id, grip_force_n=9.0)
    assert evaluation_grip_force(ctx, asked) == 9.0
    assert evaluation_grip_force(ctx, EvaluateParams(baseline="scripted")) == 9.0
    engine.dispose()
