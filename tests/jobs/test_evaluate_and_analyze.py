"""evaluate + analyze_run through a real worker process: DB rows, artifacts, statistics."""

from __future__ import annotations

import numpy as np
import pytest

from control.db import make_engine, make_session_factory, session_scope
from control.models import EvalRun
from control.world import WORLDS, WorldConfig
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
        world = WorldConfig.model_validate(run.world)
    engine.dispose()
    assert summary["n"] == 2 and sum(summary["counts"].values()) == 2
    assert world == WORLDS["tight-9N"]  # the baseline has no training world: the default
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
    # the reported correlation is the one the knots give (every pair is in the scatter here)
    from scipy.stats import pearsonr

    scatter = analysis["scatter"]
    assert len(scatter["K"]) == analysis["n_pairs"]
    expected = pearsonr(scatter["K"], scatter["pos_cm"]).statistic
    reported = analysis["correlation"]["pos_err"]["pearson"]["statistic"]
    assert np.isfinite(expected) and reported == pytest.approx(expected, abs=1e-9)


def test_policy_is_evaluated_in_its_training_world_unless_asked(settings):
    """A policy whose row holds the 16 N world is evaluated there by default; a named world or
    a grip force in the params wins; the baseline gets the default world."""
    from types import SimpleNamespace

    from control.job_kinds import EvaluateParams
    from control.models import Policy
    from worker.jobs.evaluation import evaluation_world

    engine = make_engine(settings.db_url)
    sessions = make_session_factory(engine)
    with session_scope(sessions) as s:
        firm = WORLDS["firm-16N"].model_dump(mode="json")
        policy = Policy(name="p", preset="smoke", config={}, world=firm)
        s.add(policy)
        s.flush()
        policy_id = policy.id
    ctx = SimpleNamespace(sessions=sessions)
    assert evaluation_world(ctx, EvaluateParams(policy_id=policy_id)) == WORLDS["firm-16N"]
    asked = evaluation_world(ctx, EvaluateParams(policy_id=policy_id, grip_force_n=9.0))
    assert asked.grip_force_n == 9.0 and asked.name == "firm-16N*"
    named = EvaluateParams(policy_id=policy_id, world="tight-9N")
    assert evaluation_world(ctx, named) == WORLDS["tight-9N"]
    assert evaluation_world(ctx, EvaluateParams(baseline="scripted")) == WORLDS["tight-9N"]
    engine.dispose()
