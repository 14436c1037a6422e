"""Regression of issue 16 (`make fuzz-postgres`): ids are INTEGER columns, int4 on PostgreSQL,
so an id past 2**31 - 1 in a path or in job params made the bound cast fail (a 500 on every
route that looks a row up). Over real HTTP, on PostgreSQL under `make test-postgres`: such an
id is a 422 naming the field, the largest valid id a 404."""

from __future__ import annotations

import httpx
import pytest

from control.db import ROW_ID_MAX

PAST_INT4 = 2**31

PATHS = [
    ("get", "/api/jobs/{}", ["path", "job_id"]),
    ("post", "/api/jobs/{}/cancel", ["path", "job_id"]),
    ("get", "/api/datasets/{}", ["path", "dataset_id"]),
    ("delete", "/api/datasets/{}", ["path", "dataset_id"]),
    ("get", "/api/episodes/{}", ["path", "episode_id"]),
    ("get", "/api/policies/{}", ["path", "policy_id"]),
    ("get", "/api/evals/{}", ["path", "run_id"]),
    ("get", "/api/evals/1/trials/{}", ["path", "index"]),
    ("get", "/api/studies/{}", ["path", "study_id"]),
    ("get", "/api/teleop/sessions/{}", ["path", "job_id"]),
    ("get", "/api/hardware/sessions/{}", ["path", "job_id"]),
]


@pytest.mark.parametrize(("method", "path", "loc"), PATHS)
def test_an_id_past_int4_in_a_path_is_422_and_the_largest_id_is_404(live_app, method, path, loc):
    with httpx.Client(base_url=live_app.url) as client:
        r = client.request(method, path.format(PAST_INT4))
        assert r.status_code == 422, r.text
        assert loc in [d["loc"] for d in r.json()["detail"]], r.text
        r = client.request(method, path.format(ROW_ID_MAX))
        assert r.status_code == 404, r.text
        assert client.get("/api/health").status_code == 200


@pytest.mark.parametrize(
    ("kind", "params"),
    [("evaluate", {"policy_id": PAST_INT4}), ("train_policy", {"dataset_id": PAST_INT4})],
)
def test_an_id_past_int4_in_job_params_is_422(live_app, kind, params):
    (field,) = params
    r = httpx.post(f"{live_app.url}/api/jobs", json={"kind": kind, "params": params})
    assert r.status_code == 422, r.text
    assert ["body", "params", field] in [d["loc"] for d in r.json()["detail"]], r.text
    assert httpx.get(f"{live_app.url}/api/jobs").json()["total"] == 0
