"""Write concurrency (issue 19, item 3): a burst of concurrent mixed writes against the live app
while a worker holds a running job queues instead of failing, and the heartbeat of that job
rides out a DB lock instead of failing it."""

from __future__ import annotations

import sqlite3
import threading
import time
from concurrent.futures import ThreadPoolExecutor

import httpx
import pytest

from control.db import make_engine, make_session_factory
from control.queue import JobQueue
from tests.app.test_hardening import add_rows
from tests.conftest import wait_until

BURST = 200
CONCURRENCY = 100


def test_concurrent_mixed_writes_have_no_errors_and_the_running_job_survives(
    live_app, settings, queue, workers
):
    dataset_id, episodes = add_rows(settings, n_episodes=20)
    running = queue.enqueue("noop", {"seconds": 8.0, "steps": 400})
    workers.start("--worker-id", "busy")
    wait_until(lambda: queue.get(running.id).progress > 0.05, timeout=300, what="job to run")
    url = live_app.url

    def request(i: int) -> tuple[str, int]:
        with httpx.Client(base_url=url, timeout=120) as c:
            match i % 5:
                case 0:
                    r = c.patch(f"/api/episodes/{episodes[i % 20]}", json={"note": f"n{i}"})
                case 1:
                    r = c.patch(
                        f"/api/episodes/{episodes[i % 20]}",
                        json={"tags": [f"t{i}"], "include": i % 2 == 0},
                    )
                case 2:
                    r = c.post("/api/jobs", json={"kind": "noop", "params": {"seconds": 0}})
                case 3:
                    body = {"kind": "generate_demos", "params": {"name": f"load-{i}"}}
                    r = c.post("/api/jobs", json=body)
                case _:
                    r = c.post(
                        f"/api/datasets/{dataset_id}/subset", json={"name": f"sub-{i}", "n": 2}
                    )
            return r.request.method + " " + r.request.url.path, r.status_code

    t0 = time.monotonic()
    with ThreadPoolExecutor(CONCURRENCY) as pool:
        results = list(pool.map(request, range(BURST)))
    elapsed = time.monotonic() - t0
    bad = [(what, code) for what, code in results if code not in (200, 201)]
    assert not bad, bad[:10]
    final = wait_until(
        lambda: (j := queue.get(running.id)).state not in ("queued", "running") and j,
        timeout=60,
        what="the running job to finish",
    )
    assert final.state == "succeeded" and final.attempts == 1, final.error
    print(f"{BURST} mixed writes, {CONCURRENCY} concurrent: {elapsed:.1f} s, 0 errors")


def hold_write_lock(db_path: str, seconds: float, started: threading.Event) -> None:
    conn = sqlite3.connect(db_path, timeout=0)
    conn.execute("BEGIN IMMEDIATE")
    started.set()
    time.sleep(seconds)
    conn.rollback()
    conn.close()


def short_busy_queue(settings) -> JobQueue:
    """A queue whose SQLite busy timeout is 0.1 s, so a held lock surfaces as an error fast."""
    engine = make_engine(settings.db_url, busy_timeout_s=0.1)
    return JobQueue(make_session_factory(engine), lease_seconds=3.0)


@pytest.mark.sqlite
def test_heartbeat_retries_through_a_transient_lock(settings, queue):
    job = queue.enqueue("noop", {})
    queue.claim("w")
    q = short_busy_queue(settings)
    started = threading.Event()
    db_path = settings.db_url.removeprefix("sqlite:///")
    holder = threading.Thread(target=hold_write_lock, args=(db_path, 1.0, started))
    holder.start()
    started.wait(5)
    reply = q.heartbeat(job.id, "w", 0.5, "busy")  # the lock lasts 1 s: retried, then written
    holder.join()
    assert reply.written and queue.get(job.id).progress == 0.5


@pytest.mark.sqlite
def test_heartbeat_never_raises_on_a_lock_that_outlasts_the_lease(settings, queue):
    job = queue.enqueue("noop", {})
    queue.claim("w")
    q = short_busy_queue(settings)
    started = threading.Event()
    db_path = settings.db_url.removeprefix("sqlite:///")
    holder = threading.Thread(target=hold_write_lock, args=(db_path, 4.5, started))
    holder.start()
    started.wait(5)
    reply = q.heartbeat(job.id, "w", 0.7, "busy")  # the job goes on; the next beat writes
    holder.join()
    assert not reply.written and not reply.cancel_requested
    assert q.heartbeat(job.id, "w", 0.7, "free").written
