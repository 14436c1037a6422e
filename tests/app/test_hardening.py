"""Regressions of issue 19, each reproduced over real HTTP against a live app: ids beyond the
DB's integer range, null labels, enqueue-time references and names, the OpenAPI contract (typed
submissions, declared codes, one error shape, strict bodies), security edges."""

from __future__ import annotations

import json
import threading

import httpx
import pytest

from app.main import create_app
from control.db import ROW_ID_MAX, make_engine, make_session_factory, session_scope
from control.job_kinds import JOB_KINDS
from control.models import Dataset, Episode, Job, Policy
from control.settings import Settings
from control.world import WORLDS
from tests.conftest import ThreadedServer

BIG = 2**63
SMALL = -(2**63) - 1
TOKEN = "a-long-enough-token-42"


def add_rows(settings, name: str = "demo", n_episodes: int = 3) -> tuple[int, list[int]]:
    engine = make_engine(settings.db_url)
    with session_scope(make_session_factory(engine)) as s:
        ds = Dataset(
            name=name,
            kind="scripted",
            store_path=f"datasets/{name}/store.zarr",
            world=WORLDS["tight-9N"].model_dump(mode="json"),
        )
        s.add(ds)
        s.flush()
        eps = [Episode(dataset_id=ds.id, index=i, length=10, seed=i) for i in range(n_episodes)]
        s.add_all(eps)
        s.flush()
        ids = (ds.id, [e.id for e in eps])
    engine.dispose()
    return ids


@pytest.fixture
def rows(settings) -> tuple[int, list[int]]:
    return add_rows(settings)


# -- 1. ids beyond the DB's integer range ---------------------------------------------------


PATH_CASES = [
    ("GET", "/api/jobs/{x}", "job_id"),
    ("POST", "/api/jobs/{x}/cancel", "job_id"),
    ("GET", "/api/datasets/{x}", "dataset_id"),
    ("DELETE", "/api/datasets/{x}", "dataset_id"),
    ("GET", "/api/datasets/{x}/episodes", "dataset_id"),
    ("GET", "/api/episodes/{x}", "episode_id"),
    ("PATCH", "/api/episodes/{x}", "episode_id"),
    ("GET", "/api/episodes/{x}/summary.json", "episode_id"),
    ("GET", "/api/episodes/{x}/thumbnail.png", "episode_id"),
    ("GET", "/api/policies/{x}", "policy_id"),
    ("GET", "/api/policies/{x}/curves", "policy_id"),
    ("GET", "/api/evals/{x}", "run_id"),
    ("GET", "/api/evals/1/trials/{x}", "index"),
    ("GET", "/api/teleop/sessions/{x}", "job_id"),
    ("GET", "/datasets/{x}", "dataset_id"),
    ("GET", "/training/{x}", "policy_id"),
    ("GET", "/evaluation/{x}", "run_id"),
    ("GET", "/replay/episodes/{x}", "episode_id"),
    ("GET", "/replay/trials/{x}", "trial_id"),
]


@pytest.mark.parametrize("value", [BIG, SMALL])
def test_out_of_range_ids_in_paths_are_422_naming_the_field(live_app, value):
    with httpx.Client(base_url=live_app.url) as client:  # one keep-alive connection for all
        for method, path, field in PATH_CASES:
            body = {} if method == "PATCH" else None
            r = client.request(method, path.format(x=value), json=body)
            assert r.status_code == 422, (method, path, r.status_code, r.text)
            assert ["path", field] in [d["loc"] for d in r.json()["detail"]], (path, r.text)
        r = client.post(f"/api/datasets/{value}/subset", json={"name": "s", "n": 1})
        assert r.status_code == 422 and ["path", "dataset_id"] in [
            d["loc"] for d in r.json()["detail"]
        ]
        assert client.get("/api/health").status_code == 200  # the connection survived


@pytest.mark.parametrize("value", [BIG, SMALL, ROW_ID_MAX + 1])
def test_out_of_range_ids_in_queries_and_job_params_are_422(live_app, value):
    url = live_app.url
    r = httpx.get(f"{url}/api/jobs", params={"offset": value})
    assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["query", "offset"]
    r = httpx.get(f"{url}/api/evals", params={"runs": str(value)})
    assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["query", "runs"]
    cases = [
        ("perturb_dataset", {"source_dataset_id": value, "name": "p", "eta": 0.01}),
        ("train_policy", {"dataset_id": value}),
        ("evaluate", {"policy_id": value}),
        ("analyze_run", {"run_id": value}),
        ("teleop_replay", {"episode_id": value}),
        ("teleop_replay", {"trial_id": value}),
    ]
    for kind, params in cases:
        field = next(k for k, v in params.items() if v == value)
        r = httpx.post(f"{url}/api/jobs", json={"kind": kind, "params": params})
        assert r.status_code == 422, (kind, r.text)
        assert ["body", "params", field] in [d["loc"] for d in r.json()["detail"]], r.text
    r = httpx.post(f"{url}/api/teleop/replays", json={"episode_id": value})
    assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["body", "episode_id"]
    assert httpx.get(f"{url}/api/jobs").json()["total"] == 0


# -- 2. null labels ----------------------------------------------------------------------------


@pytest.mark.parametrize("field", ["include", "note", "tags"])
def test_patch_null_label_is_422_and_the_schema_says_not_nullable(live_app, rows, field):
    _, episodes = rows
    r = httpx.patch(f"{live_app.url}/api/episodes/{episodes[0]}", json={field: None})
    assert r.status_code == 422, r.text
    assert r.json()["detail"][0]["loc"] == ["body", field]
    spec = httpx.get(f"{live_app.url}/openapi.json").json()
    prop = spec["components"]["schemas"]["EpisodeLabels"]["properties"][field]
    assert "anyOf" not in prop and prop.get("type") != "null" and "default" not in prop


def test_patch_null_outcome_clears_the_manual_label(live_app, rows):
    _, episodes = rows
    url = f"{live_app.url}/api/episodes/{episodes[0]}"
    assert httpx.patch(url, json={"outcome_manual": "III"}).json()["outcome_manual"] == "III"
    cleared = httpx.patch(url, json={"outcome_manual": None})
    assert cleared.status_code == 200 and cleared.json()["outcome_manual"] is None


# -- 4. enqueue-time validation -----------------------------------------------------------------


@pytest.mark.parametrize(
    "overrides",
    [
        '{"train.lr": NaN}',
        '{"train.lr": Infinity}',
        '{"train.lr": -0.001}',
        '{"train.num_steps": 1e26}',
        '{"train.num_steps": 100000000000000000000000000}',
    ],
)
def test_bad_training_overrides_are_422(live_app, rows, overrides):
    dataset_id, _ = rows
    raw = f'{{"kind": "train_policy", "params": {{"dataset_id": {dataset_id}, '
    raw += f'"overrides": {overrides}}}}}'
    r = httpx.post(
        f"{live_app.url}/api/jobs", content=raw, headers={"content-type": "application/json"}
    )
    assert r.status_code == 422, r.text
    assert any("overrides" in d["loc"] for d in r.json()["detail"]), r.text
    assert httpx.get(f"{live_app.url}/api/jobs").json()["total"] == 0


def test_teleop_replay_of_a_missing_episode_or_trial_is_422_at_enqueue(live_app):
    for field in ("episode_id", "trial_id"):
        r = httpx.post(
            f"{live_app.url}/api/jobs", json={"kind": "teleop_replay", "params": {field: 4242}}
        )
        assert r.status_code == 422, r.text
        assert r.json()["detail"][0]["loc"] == ["body", "params", field]
    assert httpx.get(f"{live_app.url}/api/jobs").json()["total"] == 0


def test_dataset_names_are_normalised_and_reserved_at_enqueue(live_app):
    url = f"{live_app.url}/api/jobs"
    first = httpx.post(url, json={"kind": "generate_demos", "params": {"name": " Fresh "}})
    assert first.status_code == 201 and first.json()["params"]["name"] == "Fresh"
    for name in ("Fresh", "fresh", "FRESH  "):  # queued, not yet a dataset: still reserved
        r = httpx.post(url, json={"kind": "generate_demos", "params": {"name": name}})
        assert r.status_code == 409, r.text
        assert r.json()["detail"][0]["loc"] == ["body", "params", "name"]
    httpx.post(f"{url}/{first.json()['id']}/cancel")  # a cancelled job frees its name
    again = httpx.post(url, json={"kind": "generate_demos", "params": {"name": "fresh"}})
    assert again.status_code == 201


def test_racing_submissions_of_one_name_get_one_201(live_app):
    url = f"{live_app.url}/api/jobs"
    codes: list[int] = []
    barrier = threading.Barrier(12)

    def submit() -> None:
        barrier.wait()
        body = {"kind": "generate_demos", "params": {"name": "raced"}}
        codes.append(httpx.post(url, json=body, timeout=60).status_code)

    threads = [threading.Thread(target=submit) for _ in range(12)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert sorted(codes) == [201] + [409] * 11, codes


# -- 5. the OpenAPI contract --------------------------------------------------------------------


def test_job_submissions_are_a_discriminated_union_of_every_kind(live_app):
    spec = httpx.get(f"{live_app.url}/openapi.json").json()
    body = spec["paths"]["/api/jobs"]["post"]["requestBody"]["content"]["application/json"]
    schema = body["schema"]
    assert schema["discriminator"]["propertyName"] == "kind"
    mapping = schema["discriminator"]["mapping"]
    assert set(mapping) == set(JOB_KINDS)
    components = spec["components"]["schemas"]
    for kind, params in JOB_KINDS.items():
        job = components[mapping[kind].rsplit("/", 1)[1]]
        assert job["properties"]["kind"]["const"] == kind
        ref = job["properties"]["params"]["$ref"].rsplit("/", 1)[1]
        assert set(components[ref]["properties"]) == set(params.model_fields), kind


def test_documented_status_codes_are_declared(live_app):
    spec = httpx.get(f"{live_app.url}/openapi.json").json()
    paths = spec["paths"]
    assert {"201", "409", "422"} <= set(paths["/api/jobs"]["post"]["responses"])
    for path in ("/api/jobs/{job_id}", "/api/datasets/{dataset_id}", "/api/episodes/{episode_id}"):
        assert "404" in paths[path]["get"]["responses"], path
    assert "409" in paths["/api/datasets/{dataset_id}/subset"]["post"]["responses"]
    assert {"400", "401", "413"} <= set(paths["/api/jobs"]["get"]["responses"])


def test_every_error_has_one_body_shape(live_app, rows):
    dataset_id, _ = rows
    url = live_app.url
    replies = [
        httpx.get(f"{url}/api/jobs/5"),  # 404
        httpx.get(f"{url}/no/such/page"),  # 404 from the router
        httpx.put(f"{url}/api/jobs"),  # 405
        httpx.post(f"{url}/api/datasets/{dataset_id}/subset", json={"name": "demo", "n": 1}),
        httpx.post(f"{url}/api/jobs", json={"kind": "noop", "params": {"seconds": -1}}),
        httpx.get(f"{url}/api/teleop/sessions", params={"kind": "nope"}),
        httpx.get(f"{url}/api/evals", params={"runs": "a,b"}),
    ]
    assert [r.status_code for r in replies] == [404, 404, 405, 409, 422, 422, 422]
    for r in replies:
        detail = r.json()["detail"]
        assert isinstance(detail, list) and detail, r.text
        for d in detail:
            assert isinstance(d["loc"], list) and isinstance(d["msg"], str) and d["type"], r.text


@pytest.mark.parametrize(
    ("path", "body", "field"),
    [
        ("/api/episodes/{ep}", {"include": 0}, "include"),
        ("/api/episodes/{ep}", {"include": "yes"}, "include"),
        ("/api/episodes/{ep}", {"note": 5}, "note"),
        ("/api/jobs", {"kind": "generate_demos", "params": {"name": "x", "seed": False}}, "seed"),
        ("/api/jobs", {"kind": "noop", "params": {"steps": "3"}}, "steps"),
        ("/api/jobs", {"kind": "noop", "params": {"fail": 1}}, "fail"),
        ("/api/datasets/{ds}/subset", {"name": "s", "n": 1, "seed": False}, "seed"),
        ("/api/datasets/{ds}/subset", {"name": "s", "n": True}, "n"),
    ],
)
def test_bodies_are_not_coerced(live_app, rows, path, body, field):
    dataset_id, episodes = rows
    method = "PATCH" if path.startswith("/api/episodes") else "POST"
    r = httpx.request(method, live_app.url + path.format(ep=episodes[0], ds=dataset_id), json=body)
    assert r.status_code == 422, r.text
    assert any(field in d["loc"] for d in r.json()["detail"]), r.text


def test_integers_written_with_a_zero_fraction_are_integers(live_app, rows):
    """JSON Schema's `integer` includes 3.0, so the API takes it (as 3) where it takes 3."""
    dataset_id, _ = rows
    r = httpx.post(f"{live_app.url}/api/jobs", json={"kind": "noop", "params": {"steps": 3.0}})
    assert r.status_code == 201 and r.json()["params"]["steps"] == 3
    sub = httpx.post(
        f"{live_app.url}/api/datasets/{dataset_id}/subset", json={"name": "s", "n": 2.0}
    )
    assert sub.status_code == 201 and sub.json()["n_episodes"] == 2


def test_job_list_total_counts_the_filtered_kind(live_app):
    url = f"{live_app.url}/api/jobs"
    for _ in range(3):
        httpx.post(url, json={"kind": "noop", "params": {}})
    httpx.post(url, json={"kind": "selftest"})
    assert httpx.get(url).json()["total"] == 4
    noop = httpx.get(url, params={"kind": "noop"}).json()
    assert noop["total"] == 3 and len(noop["jobs"]) == 3
    assert httpx.get(url, params={"kind": "selftest", "state": "queued"}).json()["total"] == 1
    assert httpx.get(url, params={"kind": "bogus"}).status_code == 422


def test_options_and_unsupported_methods_name_the_allowed_ones(live_app):
    url = live_app.url
    r = httpx.options(f"{url}/api/jobs")
    assert r.status_code == 204
    assert set(r.headers["allow"].split(", ")) == {"GET", "HEAD", "OPTIONS", "POST"}
    r = httpx.put(f"{url}/api/jobs")
    assert r.status_code == 405
    assert set(r.headers["allow"].split(", ")) == {"GET", "HEAD", "OPTIONS", "POST"}
    r = httpx.delete(f"{url}/api/episodes/1")
    assert r.status_code == 405
    assert set(r.headers["allow"].split(", ")) == {"GET", "HEAD", "OPTIONS", "PATCH"}
    assert httpx.options(f"{url}/no/such/thing").status_code == 404


# -- 7. security --------------------------------------------------------------------------------


def exposed_app(settings, **extra):
    fields = {"host": "0.0.0.0", "api_token": TOKEN, **extra}
    return ThreadedServer(create_app(settings.model_copy(update=fields)))


def test_untrusted_host_header_is_refused(live_app, settings):
    url = f"{live_app.url}/api/jobs"
    body = {"kind": "noop", "params": {}}
    r = httpx.post(url, json=body, headers={"Host": "attacker.example"})
    assert r.status_code == 400 and r.json()["detail"][0]["loc"] == ["header", "host"]
    r = httpx.post(url, json=body, headers={"Host": f"attacker.example:{live_app.port}"})
    assert r.status_code == 400
    assert httpx.get(url, headers={"Host": f"localhost:{live_app.port}"}).status_code == 200
    assert httpx.get(url).json()["total"] == 0  # nothing got in
    named = settings.model_copy(update={"allowed_hosts": ["lab.example"]})
    with ThreadedServer(create_app(named)) as server:
        ok = httpx.get(f"{server.url}/api/jobs", headers={"Host": "lab.example"})
        assert ok.status_code == 200


@pytest.mark.parametrize("token", ["short", "sixteen chars ok", " " * 20, "x" * 15])
def test_weak_tokens_are_refused_at_startup(data_dir, token):
    with pytest.raises(ValueError, match="at least 16"):
        Settings(data_dir=data_dir, api_token=token)


def test_login_is_401_on_a_wrong_token_and_rate_limited(settings):
    with exposed_app(settings, login_attempts_per_minute=3) as server:
        url = f"{server.url}/login"
        codes = [
            httpx.post(url, data={"token": "wrong-wrong-wrong-1"}).status_code for _ in range(3)
        ]
        assert codes == [401, 401, 401]
        assert httpx.post(url, data={"token": TOKEN}).status_code == 429  # even the right one


def test_session_cookie_expires_is_secure_over_https_and_logout_clears_it(settings):
    with exposed_app(settings, session_hours=2.0) as server:
        plain = httpx.post(f"{server.url}/login", data={"token": TOKEN})
        cookie = plain.headers["set-cookie"]
        assert plain.status_code == 303 and "Max-Age=7200" in cookie and "HttpOnly" in cookie
        assert "Secure" not in cookie and TOKEN not in cookie
        https = httpx.post(
            f"{server.url}/login", data={"token": TOKEN}, headers={"X-Forwarded-Proto": "https"}
        )
        assert "Secure" in https.headers["set-cookie"]
        with httpx.Client(base_url=server.url) as browser:
            browser.post("/login", data={"token": TOKEN})
            assert browser.post("/api/jobs", json={"kind": "noop"}).status_code == 201
            out = browser.post("/logout")
            assert out.status_code == 303 and 'clab_session=""' in out.headers["set-cookie"]
            assert browser.post("/api/jobs", json={"kind": "noop"}).status_code == 401


def test_expired_or_forged_session_is_refused():
    from app.security import session_cookie, session_ok

    s = Settings(api_token=TOKEN, data_dir="/tmp")
    cookie = session_cookie(s, now=1000.0)
    assert session_ok(s, cookie, now=1001.0)
    assert not session_ok(s, cookie, now=1000.0 + s.session_hours * 3600 + 1)
    expires = cookie.split(".")[0]
    assert not session_ok(s, f"{int(expires) + 999}.{cookie.split('.')[1]}", now=1001.0)
    other = s.model_copy(update={"api_token": "another-token-0123456"})
    assert not session_ok(other, cookie, now=1001.0)


def test_protect_reads_requires_the_token_for_reads(settings):
    with exposed_app(settings, protect_reads=True) as server:
        url = server.url
        r = httpx.get(f"{url}/api/jobs")
        assert r.status_code == 401 and r.json()["detail"][0]["type"] == "unauthorized"
        page = httpx.get(f"{url}/datasets")
        assert page.status_code == 303 and page.headers["location"] == "/login"
        ok = httpx.get(f"{url}/api/jobs", headers={"Authorization": f"Bearer {TOKEN}"})
        assert ok.status_code == 200
        assert httpx.get(f"{url}/api/health").status_code == 200  # liveness stays open
        assert httpx.get(f"{url}/login").status_code == 200


def test_tracebacks_only_for_authenticated_readers(settings, queue):
    job = queue.enqueue("noop", {})
    claimed = queue.claim("w")
    assert claimed.id == job.id
    trace = (
        'Traceback (most recent call last):\n  File "/srv/secret/x.py", line 1\nValueError: boom'
    )
    queue.fail(job.id, "w", trace)
    with exposed_app(settings) as server:
        anon = httpx.get(f"{server.url}/api/jobs/{job.id}").json()
        assert anon["error"] == "ValueError: boom"
        listed = httpx.get(f"{server.url}/api/jobs").json()["jobs"][0]
        assert "/srv/secret" not in listed["error"]
        auth = {"Authorization": f"Bearer {TOKEN}"}
        full = httpx.get(f"{server.url}/api/jobs/{job.id}", headers=auth).json()
        assert full["error"] == trace


def test_request_bodies_are_limited(live_app, rows):
    _, episodes = rows
    url = f"{live_app.url}/api/episodes/{episodes[0]}"
    big = json.dumps({"note": "x" * 2_000_000})
    r = httpx.patch(url, content=big, headers={"content-type": "application/json"})
    assert r.status_code == 413 and r.json()["detail"][0]["type"] == "too_large"

    def chunks():  # no Content-Length: the limit applies while the body streams
        for _ in range(40):
            yield b" " * 50_000
        yield b"{}"

    r = httpx.patch(url, content=chunks(), headers={"content-type": "application/json"})
    assert r.status_code == 413, r.text


def test_422_does_not_echo_large_inputs(live_app, rows):
    _, episodes = rows
    r = httpx.patch(f"{live_app.url}/api/episodes/{episodes[0]}", json={"note": "y" * 200_000})
    assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["body", "note"]
    assert len(r.content) < 2000
    small = httpx.patch(f"{live_app.url}/api/episodes/{episodes[0]}", json={"include": "maybe"})
    assert small.json()["detail"][0]["input"] == "maybe"  # small inputs are still shown


def test_worker_refuses_a_checkpoint_outside_the_data_dir(settings, queue, tmp_path):
    from worker.jobs.context import JobContext
    from worker.jobs.evaluation import _policy_factory

    outside = tmp_path / "elsewhere"
    outside.mkdir()
    with session_scope(queue.sessions) as s:
        p = Policy(name="evil", preset="smoke", config={}, checkpoint_path="../elsewhere")
        s.add(p)
        s.flush()
        policy_id = p.id
    ctx = JobContext(1, "w", queue, settings, threading.Event())
    params = JOB_KINDS["evaluate"].model_validate({"policy_id": policy_id})
    with pytest.raises(ValueError, match="outside the data dir"):
        _policy_factory(ctx, params)


# -- 6. a job that fails for good leaves no half object -----------------------------------------


def partial_dataset(queue, job_id: int, name: str) -> int:
    with session_scope(queue.sessions) as s:
        ds = Dataset(
            name=name,
            kind="scripted",
            job_id=job_id,
            store_path=f"datasets/job_{job_id:06d}/store.zarr",
        )
        s.add(ds)
        s.flush()
        s.add(Episode(dataset_id=ds.id, index=0, length=5))
        return ds.id


def test_failed_job_frees_its_dataset_name_and_the_dataset_is_deletable(live_app, queue, settings):
    job = queue.enqueue("generate_demos", {"name": "halfway"})
    queue.claim("w")
    ds_id = partial_dataset(queue, job.id, "halfway")
    store = settings.data_dir / f"datasets/job_{job.id:06d}/store.zarr"
    store.mkdir(parents=True)
    queue.fail(job.id, "w", "RuntimeError: simulated")
    url = live_app.url
    ds = httpx.get(f"{url}/api/datasets/{ds_id}").json()
    assert ds["params"]["failed_job"] == job.id and ds["name"] != "halfway"
    again = httpx.post(
        f"{url}/api/jobs", json={"kind": "generate_demos", "params": {"name": "halfway"}}
    )
    assert again.status_code == 201, again.text
    assert httpx.delete(f"{url}/api/datasets/{ds_id}").status_code == 204
    assert httpx.get(f"{url}/api/datasets/{ds_id}").status_code == 404
    assert not store.exists()


def test_lease_expiry_without_attempts_also_releases_the_dataset(queue, settings):
    job = queue.enqueue("generate_demos", {"name": "crashy"})
    with session_scope(queue.sessions) as s:
        s.get(Job, job.id).max_attempts = 1
    queue.claim("w")
    ds_id = partial_dataset(queue, job.id, "crashy")
    with session_scope(queue.sessions) as s:
        import datetime as dt

        s.get(Job, job.id).lease_expires_at = dt.datetime.now(dt.UTC) - dt.timedelta(seconds=1)
    assert queue.reap_expired() == 1
    with session_scope(queue.sessions) as s:
        assert s.get(Job, job.id).state == "failed"
        assert s.get(Dataset, ds_id).params["failed_job"] == job.id
    assert queue.enqueue("generate_demos", {"name": "crashy"}).state == "queued"


def test_only_failed_datasets_can_be_deleted(live_app, rows):
    dataset_id, _ = rows
    r = httpx.delete(f"{live_app.url}/api/datasets/{dataset_id}")
    assert r.status_code == 409 and r.json()["detail"][0]["type"] == "conflict"
    assert httpx.get(f"{live_app.url}/api/datasets/{dataset_id}").status_code == 200


def test_a_teleop_session_keeps_its_dataset_when_it_ends(queue):
    """A session ends by being cancelled (the Stop button) or may fail after recording: its
    dataset is not a half object, so it keeps its name."""
    for end in ("cancel", "fail"):
        job = queue.enqueue("teleop_session", {"dataset_name": f"kept-{end}"})
        queue.claim("w")
        ds_id = partial_dataset(queue, job.id, f"kept-{end}")
        if end == "cancel":
            queue.mark_cancelled(job.id, "w")
        else:
            queue.fail(job.id, "w", "RuntimeError: after recording")
        with session_scope(queue.sessions) as s:
            ds = s.get(Dataset, ds_id)
            assert ds.name == f"kept-{end}" and "failed_job" not in ds.params
