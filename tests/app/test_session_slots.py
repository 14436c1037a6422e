"""Interactive sessions on their own slots: the queue keeps batch and interactive claims apart
(SQLite here, PostgreSQL under `python -m tests.pg run`), a queued job says why it waits, page
beats survive the worker's heartbeats, and `app serve` runs a replay and a second session
while its only batch worker is busy with a long job."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import httpx
import pytest

from tests.app.test_worker import pid_gone
from tests.conftest import REPO, free_port, serving, wait_until, worker_env

PORTS = (18460, 18479)


def synthetic_episodes(settings, n: int = 1) -> list[int]:
    """`n` synthetic episodes (worker/data/synthetic.py) in a store and the DB: the ids."""
    import numpy as np

    from control.db import make_engine, make_session_factory, session_scope
    from control.models import Dataset, Episode
    from worker.data.store import EpisodeStore
    from worker.data.synthetic import episode

    rel = "datasets/synthetic/store.zarr"
    store = EpisodeStore.create(Path(settings.data_dir) / rel, {"kind": "teleop"})
    for i in range(n):
        data, attrs = episode(np.random.default_rng(i))
        store.append_episode(data, {**attrs, "outcome": {"outcome": "I"}})  # as a recording has
    engine = make_engine(settings.db_url)
    try:
        with session_scope(make_session_factory(engine)) as s:
            ds = Dataset(name="synthetic", kind="teleop", store_path=rel)
            s.add(ds)
            s.flush()
            eps = [Episode(dataset_id=ds.id, index=i, length=60) for i in range(n)]
            s.add_all(eps)
            s.flush()
            return [e.id for e in eps]
    finally:
        engine.dispose()


def test_batch_and_interactive_claims_never_cross(queue):
    from control.job_kinds import INTERACTIVE_KINDS

    assert {"teleop_session", "teleop_replay", "hardware_session"} == INTERACTIVE_KINDS
    noop = queue.enqueue("noop", {"seconds": 0})
    tele = queue.enqueue("teleop_session", {})
    hw = queue.enqueue("hardware_session", {"simulated": True})
    noop2 = queue.enqueue("noop", {"seconds": 0})
    # the batch pool (interactive kinds excluded) takes the noops, oldest first, and then nothing
    got = [queue.claim("batch", exclude=INTERACTIVE_KINDS) for _ in range(3)]
    assert [j and j.id for j in got] == [noop.id, noop2.id, None]
    # the session pool (interactive kinds only) takes the sessions, never a batch job
    queue.enqueue("noop", {"seconds": 0})
    got = [queue.claim("session", kinds=INTERACTIVE_KINDS) for _ in range(3)]
    assert [j and j.id for j in got] == [tele.id, hw.id, None]
    assert queue.claim("nobody", kinds=()) is None  # an empty include list claims nothing
    assert queue.get(tele.id).lease_owner == "session"
    assert queue.get(noop.id).lease_owner == "batch"


def test_worker_pools_partition_the_handlers():
    from control.job_kinds import INTERACTIVE_KINDS
    from worker.runner import HANDLERS, pool_kinds

    batch, interactive = set(pool_kinds("batch")), set(pool_kinds("interactive"))
    assert interactive == INTERACTIVE_KINDS and not batch & interactive
    assert batch | interactive == set(HANDLERS) == set(pool_kinds("all"))


def test_queued_jobs_say_why_they_wait(queue):
    a = queue.enqueue("teleop_session", {})
    b = queue.enqueue("teleop_session", {})
    n = queue.enqueue("noop", {"seconds": 0})
    assert queue.claim("s1", kinds=["teleop_session"]).id == a.id
    jobs = [queue.get(i) for i in (a.id, b.id, n.id)]
    assert queue.waiting(jobs) == {
        b.id: "waiting for a session slot: 1 in use",
        n.id: "waiting for a worker: 0 batch job(s) running",
    }
    assert queue.waiting(jobs, session_slots=2)[b.id] == "waiting for a session slot: 1 of 2 in use"


def test_page_beats_survive_the_workers_heartbeats(queue):
    job = queue.enqueue("teleop_session", {})
    assert queue.page_state(job.id) is None  # no page yet: the worker never ends it for that
    queue.page_seen(job.id)  # a page opened while it was queued
    assert queue.claim("w", kinds=["teleop_session"]).id == job.id
    queue.page_seen(job.id)
    queue.heartbeat(job.id, "w", 0.0, "running", live={"url": "http://x/", "status": "ok"})
    assert queue.page_state(job.id) == {"beats": 2, "closed": None}
    assert queue.get(job.id).live["url"] == "http://x/"
    queue.page_seen(job.id, closing=True)
    queue.heartbeat(job.id, "w", 0.0, "running", live={"url": "http://x/", "status": "ok 2"})
    assert queue.page_state(job.id) == {"beats": 2, "closed": 2}
    queue.page_seen(job.id)  # another page (or a reload) beats after the close
    assert queue.page_state(job.id) == {"beats": 3, "closed": None}
    queue.succeed(job.id, "w", {"stopped": "closed: page gone"})
    assert queue.page_seen(job.id).live is None  # a finished job is left as it is


def children_by_pool(pid: int) -> dict[int, str]:
    """Live child processes of `pid` -> the pool on their command line."""
    out = subprocess.run(["pgrep", "-P", str(pid)], capture_output=True, text=True)
    pools = {}
    for child in map(int, out.stdout.split()):
        try:
            argv = Path(f"/proc/{child}/cmdline").read_bytes().split(b"\0")
            state = Path(f"/proc/{child}/stat").read_text().split()[2]
        except FileNotFoundError:
            continue
        if state != "Z" and b"--pool" in argv:
            pools[child] = argv[argv.index(b"--pool") + 1].decode()
    return pools


@pytest.fixture
def serve(data_dir, settings):
    """`app serve --workers 1` (default session slots) on a free port; stopped by SIGTERM."""
    port = free_port()
    env = worker_env(
        data_dir, CLAB_PORT=str(port), CLAB_TELEOP_PORT_RANGE=f"[{PORTS[0]}, {PORTS[1]}]"
    )
    log = (data_dir / "serve.log").open("w")
    proc = subprocess.Popen(
        [sys.executable, "-m", "app", "serve", "--workers", "1"], cwd=REPO, env=env,
        stdout=subprocess.DEVNULL, stderr=log,
    )  # fmt: skip
    url = f"http://127.0.0.1:{port}"

    def up() -> bool:
        assert proc.poll() is None, (data_dir / "serve.log").read_text()
        return serving(url)

    try:
        wait_until(up, timeout=300, what="app to serve")
        yield proc, url
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGTERM)
            try:
                proc.wait(timeout=60)
            except subprocess.TimeoutExpired:
                proc.kill()
        log.close()


def test_sessions_run_beside_a_long_batch_job(serve, settings, queue):
    proc, url = serve
    wait_until(lambda: sorted(children_by_pool(proc.pid).values()) == ["batch", "interactive",
               "interactive"], timeout=60, what="1 batch and 2 session workers")  # fmt: skip
    ep1, ep2, ep3 = synthetic_episodes(settings, 3)
    long = httpx.post(f"{url}/api/jobs", json={"kind": "noop", "params": {"seconds": 600}})
    long_id = long.json()["id"]
    wait_until(lambda: queue.get(long_id).state == "running", timeout=60, what="the long job")
    # a second batch job waits for the busy batch worker, and says so
    queued = httpx.post(f"{url}/api/jobs", json={"kind": "noop", "params": {"seconds": 0}})
    queued_id = queued.json()["id"]
    got = httpx.get(f"{url}/api/jobs/{queued_id}").json()
    assert got["waiting"] == "waiting for a worker: 1 batch job(s) running"

    def replay(eid: int) -> int:
        r = httpx.post(f"{url}/api/teleop/replays", json={"episode_id": eid})
        assert r.status_code == 201, r.text
        return r.json()["job"]["id"]

    def serving(job_id: int):  # noqa: ANN202
        s = httpx.get(f"{url}/api/teleop/sessions/{job_id}").json()
        assert s["job"]["state"] in ("queued", "running"), s
        return s["url"] and "| step" in s["status"] and s  # the replay is built and beating

    first, second = replay(ep1), replay(ep2)
    a = wait_until(lambda: serving(first), timeout=180, what="the first replay to serve")
    b = wait_until(lambda: serving(second), timeout=180, what="the second replay to serve")
    assert a["url"] != b["url"]  # two viser servers side by side
    assert "viser" in httpx.get(a["url"], timeout=10).text.lower()
    assert queue.get(long_id).state == "running"  # the batch job is still going
    assert queue.get(queued_id).state == "queued"
    # both slots are taken: a third session waits and says why
    third = replay(ep3)
    s = httpx.get(f"{url}/api/teleop/sessions/{third}").json()
    assert s["job"]["state"] == "queued"
    assert s["status"] == s["job"]["waiting"] == "waiting for a session slot: 2 of 2 in use"
    listed = httpx.get(f"{url}/api/jobs?state=queued").json()["jobs"]
    assert {j["id"]: j["waiting"] for j in listed}[third] == s["status"]
    # closing one session frees its slot for the third
    httpx.post(f"{url}/api/jobs/{first}/cancel")
    wait_until(lambda: serving(third), timeout=180, what="the third replay to take the slot")
    closed = queue.get(first)
    assert closed.state == "cancelled", closed.error
    assert queue.get(long_id).state == "running"


def test_a_killed_session_worker_is_restarted_in_its_pool(serve):
    proc, _ = serve
    pools = wait_until(lambda: len(c := children_by_pool(proc.pid)) == 3 and c, timeout=60,
                       what="three workers")  # fmt: skip
    victim = next(pid for pid, pool in pools.items() if pool == "interactive")
    os.kill(victim, signal.SIGKILL)
    wait_until(
        lambda: (
            victim not in (c := children_by_pool(proc.pid))
            and sorted(c.values()) == ["batch", "interactive", "interactive"]
        ),
        timeout=60,
        what="a new session worker",
    )
    children = list(children_by_pool(proc.pid))
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(timeout=60) == 0
    wait_until(lambda: all(pid_gone(c) for c in children), timeout=30, what="workers to exit")
