"""Hand labels of a hardware evaluation run through the API: the outcome is validated (a 422
naming the field), stored on the trial with its note, and the run's hardware table follows
(counts, binary success with its Wilson interval, pooled constraint errors)."""

from __future__ import annotations

import httpx
import numpy as np
import pytest

from control.db import session_scope
from control.models import EvalRun, EvalTrial
from worker.evaluation.stats import wilson_interval

# per trial: (n_knots, pos mean, pos std) -> pooled over all knots
KNOTS = [(10, 0.5, 0.1), (30, 1.0, 0.2), (0, None, None)]


@pytest.fixture
def runs(queue):
    """A hand-labelled run with three unlabelled trials, and a simulated run."""
    with session_scope(queue.sessions) as s:
        hw = EvalRun(n_trials=3, seed=0, baseline="scripted",
                     params={"labelled_by_hand": True}, summary={})  # fmt: skip
        sim = EvalRun(n_trials=1, seed=0, baseline="scripted", params={}, summary={})
        s.add_all([hw, sim])
        s.flush()
        for i, (n, m, sd) in enumerate(KNOTS):
            metrics = {"n_knots": n, "pos_cm_mean": m, "pos_cm_std": sd,
                       "rot_deg_mean": m, "rot_deg_std": sd}  # fmt: skip
            s.add(EvalTrial(run_id=hw.id, index=i, seed=i, outcome=None, metrics=metrics))
        s.add(EvalTrial(run_id=sim.id, index=0, seed=0, outcome="I", metrics={}))
        return hw.id, sim.id


def test_label_validates_stores_and_updates_the_table(live_app, queue, runs) -> None:
    hw, sim = runs
    url = f"{live_app.url}/api/evals/{hw}/trials"
    for body, field in [({"outcome": "V"}, "outcome"), ({"note": "x"}, "outcome"),
                        ({"outcome": "I", "note": 3}, "note"),
                        ({"outcome": "I", "grade": 1}, "grade")]:  # fmt: skip
        r = httpx.post(f"{url}/0/label", json=body, timeout=10)
        assert r.status_code == 422, (body, r.text)
        assert any(field in d["loc"] for d in r.json()["detail"]), (body, r.text)
    assert httpx.post(f"{url}/7/label", json={"outcome": "I"}).status_code == 404
    r = httpx.post(f"{live_app.url}/api/evals/{sim}/trials/0/label", json={"outcome": "II"})
    assert r.status_code == 409 and "simulation" in r.text

    for i, o in enumerate(["I", "III"]):
        r = httpx.post(f"{url}/{i}/label", json={"outcome": o, "note": f"trial {i}"}, timeout=10)
        assert r.status_code == 200, r.text
    table = r.json()["hardware"]
    assert table["n_labelled"] == 2 and table["n_trials"] == 3
    assert table["counts"] == {"I": 1, "II": 0, "III": 1, "IV": 0}
    b = table["binary_success"]
    assert b["count"] == 1 and b["rate"] == 0.5
    assert b["wilson"] == wilson_interval(1, 2).model_dump()
    samples = np.concatenate([np.full(5, 0.4), np.full(5, 0.6), np.full(15, 0.8),
                              np.full(15, 1.2)])  # same n, means and stds as KNOTS  # fmt: skip
    assert table["errors"]["pos_cm"]["n"] == 40
    assert table["errors"]["pos_cm"]["mean"] == pytest.approx(samples.mean(), abs=1e-12)
    assert table["errors"]["pos_cm"]["std"] == pytest.approx(samples.std(), abs=1e-12)
    # Relabelling replaces the label; the run row and the page follow.
    r = httpx.post(f"{url}/1/label", json={"outcome": "II", "note": "second look"}, timeout=10)
    assert r.json()["hardware"]["binary_success"]["count"] == 2
    with session_scope(queue.sessions) as s:
        run = s.get(EvalRun, hw)
        t1 = next(t for t in run.trials if t.index == 1)
        assert t1.outcome == "II" and t1.metrics["label"]["note"] == "second look"
        assert t1.metrics["n_knots"] == 30  # the trial's own metrics are kept
        assert run.summary["counts"]["II"] == 1 and run.summary["status"].startswith("awaiting")
        trial_id = t1.id
    page = httpx.get(f"{live_app.url}/evaluation/{hw}", timeout=10).text
    assert 'id="hardware-table"' in page and "2 of 3" in page and "100%" in page
    trial_page = httpx.get(f"{live_app.url}/replay/trials/{trial_id}", timeout=10).text
    assert 'id="label-form"' in trial_page and "second look" in trial_page
