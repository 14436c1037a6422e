"""The JSON API over real HTTP: create/list/get/cancel, 422s that name the field, 404s, tokens."""

from __future__ import annotations

import httpx
import pytest

from app.main import create_app
from control.settings import Settings
from tests.conftest import ThreadedServer


def test_health_and_openapi(live_app):
    r = httpx.get(f"{live_app.url}/api/health")
    assert r.status_code == 200 and r.json()["status"] == "ok"
    spec = httpx.get(f"{live_app.url}/openapi.json").json()
    assert "/api/jobs" in spec["paths"]
    assert httpx.get(f"{live_app.url}/docs").status_code == 200


def test_create_list_get_cancel(live_app):
    url = live_app.url
    r = httpx.post(f"{url}/api/jobs", json={"kind": "noop", "params": {"seconds": 1}})
    assert r.status_code == 201, r.text
    job = r.json()
    assert job["state"] == "queued" and job["params"]["seconds"] == 1.0
    listed = httpx.get(f"{url}/api/jobs").json()
    assert listed["total"] == 1 and listed["jobs"][0]["id"] == job["id"]
    assert httpx.get(f"{url}/api/jobs/{job['id']}").json()["kind"] == "noop"
    cancelled = httpx.post(f"{url}/api/jobs/{job['id']}/cancel").json()
    assert cancelled["state"] == "cancelled"
    assert httpx.get(f"{url}/api/jobs?state=cancelled").json()["total"] == 1


@pytest.mark.parametrize(
    ("body", "field"),
    [
        ({"kind": "noop", "params": {"seconds": -3}}, "seconds"),
        ({"kind": "noop", "params": {"seconds": "soon"}}, "seconds"),
        ({"kind": "noop", "params": {"bogus": 1}}, "bogus"),
        ({"kind": "no-such-kind", "params": {}}, "kind"),
        ({"params": {}}, "kind"),
    ],
)
def test_bad_jobs_get_422_naming_the_field(live_app, body, field):
    r = httpx.post(f"{live_app.url}/api/jobs", json=body)
    assert r.status_code == 422, r.text
    locs = [d["loc"] for d in r.json()["detail"]]
    assert any(field in loc for loc in locs), locs
    assert httpx.get(f"{live_app.url}/api/jobs").json()["total"] == 0  # nothing was queued


def test_unknown_ids_are_404(live_app):
    assert httpx.get(f"{live_app.url}/api/jobs/999").status_code == 404
    r = httpx.post(f"{live_app.url}/api/jobs/999/cancel")
    assert r.status_code == 404
    assert r.json()["detail"] == [
        {"loc": ["path", "job_id"], "msg": "job 999 not found", "type": "not_found"}
    ]


def test_pages_render_with_navigation_and_local_plotly(live_app):
    for path in ("/", "/jobs", "/datasets", "/teleop", "/training", "/evaluation", "/studies"):
        r = httpx.get(f"{live_app.url}{path}")
        assert r.status_code == 200, path
        for label in ("Datasets", "Teleop", "Training", "Evaluation", "Studies", "Jobs"):
            assert f">{label}</a>" in r.text
    js = httpx.get(f"{live_app.url}/vendor/plotly.min.js")
    assert js.status_code == 200 and "plotly" in js.text[:2000].lower()


def test_static_files_refuse_path_traversal(live_app):
    r = httpx.get(f"{live_app.url}/static/..%2F..%2Fapp%2Fconfig.py")
    assert r.status_code == 404


def test_non_loopback_without_token_is_refused_at_startup(data_dir):
    with pytest.raises(ValueError, match="CLAB_API_TOKEN"):
        Settings(data_dir=data_dir, host="0.0.0.0")


def test_token_required_for_mutations_beyond_loopback(settings):
    token = "s3cret-token-0123456789"
    exposed = settings.model_copy(update={"host": "0.0.0.0", "api_token": token})
    with ThreadedServer(create_app(exposed)) as server:
        url = f"{server.url}/api/jobs"
        body = {"kind": "noop", "params": {}}
        assert httpx.post(url, json=body).status_code == 401
        bad = httpx.post(url, json=body, headers={"Authorization": "Bearer nope"})
        assert bad.status_code == 401
        ok = httpx.post(url, json=body, headers={"Authorization": f"Bearer {token}"})
        assert ok.status_code == 201
        assert httpx.post(url, json=body, headers={"X-API-Token": token}).status_code == 201
        assert httpx.get(url).json()["total"] == 2  # reads stay open
        login = httpx.post(f"{server.url}/login", data={"token": token})
        assert login.status_code == 303 and "clab_session" in login.headers["set-cookie"]
        assert token not in login.headers["set-cookie"]  # the cookie never holds the token


def test_loopback_needs_no_token(live_app):
    r = httpx.post(f"{live_app.url}/api/jobs", json={"kind": "noop", "params": {}})
    assert r.status_code == 201
