"""PostgreSQL itself, on a real server (tests/pg.py; CLAB_TEST_DATABASE_URL's, or a throwaway
one): the claim skips rows other workers hold locked, 8 processes over 2,000 jobs claim each
exactly once, a lock timeout is retried like SQLite's busy timeout, and the dataset-name
reservation stays exclusive under concurrent submissions."""

from __future__ import annotations

import threading
from collections import Counter
from collections.abc import Iterator

import pytest
from sqlalchemy import event, select, text

from control.db import make_engine, make_session_factory, upgrade_to_head
from control.models import Job
from control.queue import JobQueue, NameTaken
from tests.pg import claim_race, enqueue_noops, fresh_database


@pytest.fixture
def pg_url(postgres_admin_url: str) -> Iterator[str]:
    """A fresh, migrated database on the server."""
    with fresh_database(postgres_admin_url) as url:
        upgrade_to_head(url)
        yield url


def pg_queue(url: str, lock_timeout_s: float = 30.0, lease_seconds: float = 30.0) -> JobQueue:
    engine = make_engine(url, busy_timeout_s=lock_timeout_s)
    return JobQueue(make_session_factory(engine), lease_seconds=lease_seconds)


def test_claim_skips_a_row_another_transaction_holds(pg_url):
    queue = pg_queue(pg_url, lock_timeout_s=0.2)
    first, second = (queue.enqueue("noop", {}).id for _ in range(2))
    statements: list[str] = []
    event.listen(
        queue.sessions.kw["bind"],
        "before_cursor_execute",
        lambda _c, _cur, sql, *_a: statements.append(sql),
    )
    holder = make_engine(pg_url).connect()
    holder.execute(text("SELECT id FROM jobs WHERE id = :i FOR UPDATE"), {"i": first})
    try:
        claimed = queue.claim("w1")  # the oldest row is locked: skipped, not waited for
    finally:
        holder.rollback()
        holder.close()
    assert claimed is not None and claimed.id == second
    assert any("FOR UPDATE OF jobs SKIP LOCKED" in sql for sql in statements)
    assert queue.claim("w2").id == first  # released: the next claim takes it


def test_eight_processes_claim_2000_jobs_each_exactly_once(pg_url):
    ids = enqueue_noops(pg_url, 2000)
    claimed, _elapsed = claim_race(pg_url, n_workers=8)  # each claims and finishes its jobs
    everything = [i for mine in claimed.values() for i in mine]
    assert len(everything) == len(set(everything))  # nobody claimed a job twice
    assert sorted(everything) == sorted(ids)  # and every job was claimed
    assert sum(1 for mine in claimed.values() if mine) >= 2  # a race, not one drainer
    owner = {i: w for w, mine in claimed.items() for i in mine}
    engine = make_engine(pg_url)
    with engine.connect() as conn:
        rows = conn.execute(select(Job.id, Job.state, Job.attempts, Job.last_worker)).all()
    engine.dispose()
    assert Counter(r.state for r in rows) == {"succeeded": 2000}
    assert all(r.attempts == 1 and r.last_worker == owner[r.id] for r in rows)


def hold_table_lock(url: str, seconds: float, started: threading.Event) -> None:
    """What SQLite's BEGIN IMMEDIATE is to the SQLite tests: every write on jobs waits."""
    engine = make_engine(url)
    with engine.connect() as conn:
        conn.execute(text("LOCK TABLE jobs IN ACCESS EXCLUSIVE MODE"))
        started.set()
        threading.Event().wait(seconds)
        conn.rollback()
    engine.dispose()


def test_heartbeat_retries_through_a_lock_timeout(pg_url):
    queue = pg_queue(pg_url)
    job = queue.enqueue("noop", {})
    queue.claim("w")
    short = pg_queue(pg_url, lock_timeout_s=0.1, lease_seconds=3.0)
    started = threading.Event()
    holder = threading.Thread(target=hold_table_lock, args=(pg_url, 1.0, started))
    holder.start()
    started.wait(5)
    reply = short.heartbeat(job.id, "w", 0.5, "busy")  # 55P03 for 1 s: retried, then written
    holder.join()
    assert reply.written and queue.get(job.id).progress == 0.5


def test_heartbeat_never_raises_on_a_lock_that_outlasts_the_lease(pg_url):
    queue = pg_queue(pg_url)
    job = queue.enqueue("noop", {})
    queue.claim("w")
    short = pg_queue(pg_url, lock_timeout_s=0.1, lease_seconds=3.0)
    started = threading.Event()
    holder = threading.Thread(target=hold_table_lock, args=(pg_url, 4.5, started))
    holder.start()
    started.wait(5)
    reply = short.heartbeat(job.id, "w", 0.7, "busy")
    holder.join()
    assert not reply.written and not reply.cancel_requested
    assert short.heartbeat(job.id, "w", 0.7, "free").written


def test_concurrent_submissions_of_one_dataset_name_let_exactly_one_through(pg_url):
    """Read committed lets two transactions both see a name as free; the advisory name lock
    makes the second wait for the first's commit and then see its job."""
    n = 8
    gate = threading.Barrier(n)
    outcomes: list[str] = []

    def submit(i: int) -> None:
        queue = pg_queue(pg_url)
        gate.wait()
        try:
            queue.enqueue("generate_demos", {"name": "Same Name"})
            outcomes.append("ok")
        except NameTaken:
            outcomes.append("taken")
        finally:
            queue.sessions.kw["bind"].dispose()

    threads = [threading.Thread(target=submit, args=(i,)) for i in range(n)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert Counter(outcomes) == {"ok": 1, "taken": n - 1}
