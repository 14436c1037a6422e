"""Evaluation and policy API over real HTTP: validation, 404s, comparison parsing."""

from __future__ import annotations

import httpx
import pytest

from control.db import make_engine, make_session_factory, session_scope
from control.models import EvalRun, EvalTrial


@pytest.mark.parametrize(
    ("params", "field"),
    [
        ({"policy_id": 42}, "policy_id"),  # no such policy
        ({}, "policy_id"),  # neither policy nor baseline
        ({"baseline": "scripted", "n_trials": 0}, "n_trials"),
        ({"baseline": "scripted", "processes": 99}, "processes"),
        ({"baseline": "oracle"}, "baseline"),
    ],
)
def test_bad_evaluate_params_are_422(live_app, params, field):
    r = httpx.post(f"{live_app.url}/api/jobs", json={"kind": "evaluate", "params": params})
    assert r.status_code == 422, r.text
    detail = r.json()["detail"]
    assert any(field in d["loc"] or field in d["msg"] for d in detail), detail


@pytest.mark.parametrize(
    ("params", "field"),
    [
        ({"dataset_id": 5}, "dataset_id"),
        ({"dataset_id": 1, "preset": "huge"}, "preset"),
    ],
)
def test_bad_train_params_are_422(live_app, params, field):
    r = httpx.post(f"{live_app.url}/api/jobs", json={"kind": "train_policy", "params": params})
    assert r.status_code == 422
    assert any(field in d["loc"] for d in r.json()["detail"])


def test_unknown_override_names_the_config_field(live_app, settings):
    from control.models import Dataset

    engine = make_engine(settings.db_url)
    with session_scope(make_session_factory(engine)) as s:
        s.add(Dataset(name="d", kind="scripted"))
    engine.dispose()
    body = {"kind": "train_policy", "params": {"dataset_id": 1, "overrides": {"train.lr_x": 1}}}
    r = httpx.post(f"{live_app.url}/api/jobs", json=body)
    assert r.status_code == 422 and "train.lr_x" in r.json()["detail"][0]["msg"]


def test_runs_trials_and_compare(live_app, settings):
    engine = make_engine(settings.db_url)
    with session_scope(make_session_factory(engine)) as s:
        for k in range(2):
            run = EvalRun(baseline="scripted", n_trials=2, seed=k,
                          summary={"n": 2, "counts": {"I": 2 - k, "IV": k}})  # fmt: skip
            s.add(run)
            s.flush()
            for i in range(2):
                s.add(EvalTrial(run_id=run.id, index=i, seed=i, outcome="I", box_pose=[0, 0.6, 0]))
    engine.dispose()
    url = live_app.url
    assert len(httpx.get(f"{url}/api/evals").json()) == 2
    detail = httpx.get(f"{url}/api/evals/1").json()
    assert [t["index"] for t in detail["trials"]] == [0, 1]
    assert httpx.get(f"{url}/api/evals/1/trials/1").json()["seed"] == 1
    assert httpx.get(f"{url}/api/evals/1/trials/9").status_code == 404
    assert httpx.get(f"{url}/api/evals/9").status_code == 404
    assert [r["id"] for r in httpx.get(f"{url}/api/evals?runs=2").json()] == [2]
    assert httpx.get(f"{url}/api/evals?runs=a,b").status_code == 422
    for path in ("/evaluation", "/evaluation/1", "/evaluation/compare?runs=1,2"):
        assert httpx.get(f"{url}{path}").status_code == 200, path
    assert httpx.get(f"{url}/evaluation/7").status_code == 404
    assert httpx.get(f"{url}/api/policies/3").status_code == 404
