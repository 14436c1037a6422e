"""The teleop API over real HTTP: sessions list with the URL and status from the job's `live`
column (never from its message), replay jobs are reused per episode, unknown episodes are
422/404."""

from __future__ import annotations

import httpx


def _episode(settings) -> int:
    from control.db import make_engine, make_session_factory, session_scope
    from control.models import Dataset, Episode

    with session_scope(make_session_factory(make_engine(settings.db_url))) as s:
        ds = Dataset(name="t", kind="teleop", store_path="datasets/x/store.zarr")
        s.add(ds)
        s.flush()
        ep = Episode(dataset_id=ds.id, index=0, length=12)
        s.add(ep)
        s.flush()
        return ep.id


def test_sessions_list_reads_live_state(live_app, queue):
    job = queue.enqueue("teleop_session", {})
    assert queue.claim("w", kinds=["teleop_session"]).id == job.id
    queue.heartbeat(job.id, "w", 0.0, "viser http://127.0.0.1:9999/ | stale message")
    rows = httpx.get(f"{live_app.url}/api/teleop/sessions").json()
    assert [(r["url"], r["status"]) for r in rows] == [(None, "")]  # the message is not parsed
    live = {"url": "http://127.0.0.1:8081", "status": "ok · unlocked", "clients": 1}
    queue.heartbeat(job.id, "w", 0.0, "running", live=live)
    rows = httpx.get(f"{live_app.url}/api/teleop/sessions").json()
    assert [(r["job"]["id"], r["url"], r["status"]) for r in rows] == [
        (job.id, "http://127.0.0.1:8081", "ok · unlocked | clients 1")
    ]
    assert httpx.get(f"{live_app.url}/api/teleop/sessions?kind=nope").status_code == 422
    assert httpx.get(f"{live_app.url}/api/teleop/sessions/{job.id}").json()["url"]


def test_replay_is_reused_per_episode_and_page_renders(live_app, settings):
    eid = _episode(settings)
    a = httpx.post(f"{live_app.url}/api/teleop/replays", json={"episode_id": eid})
    b = httpx.post(f"{live_app.url}/api/teleop/replays", json={"episode_id": eid})
    assert a.status_code == b.status_code == 201
    assert a.json()["job"]["id"] == b.json()["job"]["id"]
    assert a.json()["job"]["params"]["episode_id"] == eid
    bad = httpx.post(f"{live_app.url}/api/teleop/replays", json={"episode_id": eid + 99})
    assert bad.status_code == 422 and bad.json()["detail"][0]["loc"] == ["body", "episode_id"]
    page = httpx.get(f"{live_app.url}/replay/episodes/{eid}")
    assert page.status_code == 200 and "replay-frame" in page.text
    assert "t · episode 0" in page.text and f'data-episode-id="{eid}"' in page.text
    assert httpx.get(f"{live_app.url}/replay/episodes/{eid + 99}").status_code == 404
    assert "teleop-frame" in httpx.get(f"{live_app.url}/teleop").text


def test_trial_replay_route(live_app, settings):
    from control.db import make_engine, make_session_factory, session_scope
    from control.models import EvalRun, EvalTrial

    with session_scope(make_session_factory(make_engine(settings.db_url))) as s:
        run = EvalRun(n_trials=1, baseline="scripted")
        s.add(run)
        s.flush()
        t = EvalTrial(run_id=run.id, index=0, seed=5, artifact_path="evals/x/trials/t.npz")
        s.add(t)
        s.flush()
        tid = t.id
    r = httpx.post(f"{live_app.url}/api/teleop/replays", json={"trial_id": tid})
    assert r.status_code == 201 and r.json()["job"]["params"]["trial_id"] == tid
    both = httpx.post(f"{live_app.url}/api/teleop/replays", json={"trial_id": tid, "episode_id": 1})
    assert both.status_code == 422
    page = httpx.get(f"{live_app.url}/replay/trials/{tid}")
    assert (
        page.status_code == 200 and "trial 0" in page.text and f'data-trial-id="{tid}"' in page.text
    )
