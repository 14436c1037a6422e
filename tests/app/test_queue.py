"""Queue semantics against a real SQLite file: lifecycle, races, leases, retries, cancel."""

from __future__ import annotations

import datetime as dt
import threading

import pytest
from pydantic import ValidationError

from control.db import make_engine, make_session_factory
from control.models import Job
from control.queue import JobQueue, LeaseLost, UnknownJobKind


def test_lifecycle_enqueue_claim_heartbeat_succeed(queue):
    job = queue.enqueue("noop", {"seconds": 0.1})
    assert job.state == "queued" and job.params["seconds"] == 0.1
    claimed = queue.claim("w1")
    assert claimed.id == job.id and claimed.state == "running" and claimed.attempts == 1
    assert queue.claim("w2") is None  # leased: nobody else gets it
    reply = queue.heartbeat(job.id, "w1", 0.5, "half way")
    assert reply.cancel_requested is False
    assert queue.get(job.id).progress == 0.5
    done = queue.succeed(job.id, "w1", {"answer": 42})
    assert done.state == "succeeded" and done.result == {"answer": 42} and done.progress == 1.0
    with pytest.raises(LeaseLost):
        queue.heartbeat(job.id, "w1", 1.0)


def test_fail_records_error(queue):
    job = queue.enqueue("noop", {})
    queue.claim("w1")
    failed = queue.fail(job.id, "w1", "Traceback: boom")
    assert failed.state == "failed" and "boom" in failed.error


def test_only_the_lease_owner_may_finish(queue):
    job = queue.enqueue("noop", {})
    queue.claim("w1")
    with pytest.raises(LeaseLost):
        queue.succeed(job.id, "intruder", {})
    assert queue.get(job.id).state == "running"


def test_unknown_kind_and_bad_params_are_rejected(queue):
    with pytest.raises(UnknownJobKind):
        queue.enqueue("no-such-kind", {})
    with pytest.raises(ValidationError) as err:
        queue.enqueue("noop", {"seconds": -1})
    assert err.value.errors()[0]["loc"] == ("seconds",)
    with pytest.raises(ValidationError):
        queue.enqueue("noop", {"secnods": 1})  # typo: extra fields are errors


def test_cancel_queued_and_running(queue):
    queued = queue.enqueue("noop", {})
    assert queue.cancel(queued.id).state == "cancelled"
    running = queue.enqueue("noop", {})
    queue.claim("w1")
    flagged = queue.cancel(running.id)
    assert flagged.state == "running" and flagged.cancel_requested
    assert queue.heartbeat(running.id, "w1").cancel_requested
    assert queue.mark_cancelled(running.id, "w1").state == "cancelled"


def _expire_lease(queue: JobQueue, job_id: int) -> None:
    with queue.sessions() as s:
        job = s.get(Job, job_id)
        job.lease_expires_at = dt.datetime.now(dt.UTC) - dt.timedelta(seconds=1)
        s.commit()


def test_expired_lease_is_retried_then_failed_when_attempts_run_out(queue):
    job = queue.enqueue("noop", {})
    for attempt in range(1, queue.max_attempts + 1):
        claimed = queue.claim(f"w{attempt}")
        assert claimed is not None and claimed.id == job.id and claimed.attempts == attempt
        _expire_lease(queue, job.id)
    assert queue.claim("late") is None
    final = queue.get(job.id)
    assert final.state == "failed" and "lease expired" in final.error


def test_release_requeues_without_counting_an_attempt(queue):
    job = queue.enqueue("noop", {})
    queue.claim("w1")
    released = queue.release(job.id, "w1")
    assert released.state == "queued" and released.attempts == 0
    assert queue.claim("w2").id == job.id


def test_threads_racing_on_separate_connections_never_share_a_job(settings):
    seed_engine = make_engine(settings.db_url)
    seed_queue = JobQueue(make_session_factory(seed_engine), 60, 3)
    ids = {seed_queue.enqueue("noop", {}).id for _ in range(60)}
    claimed: dict[str, list[int]] = {}
    errors: list[BaseException] = []

    def grab(name: str) -> None:
        engine = make_engine(settings.db_url)
        q = JobQueue(make_session_factory(engine), 60, 3)
        mine: list[int] = []
        try:
            while (job := q.claim(name)) is not None:
                mine.append(job.id)
        except BaseException as err:  # noqa: BLE001 - surfaced below
            errors.append(err)
        claimed[name] = mine
        engine.dispose()

    threads = [threading.Thread(target=grab, args=(f"t{i}",)) for i in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors
    all_claims = [i for ids_ in claimed.values() for i in ids_]
    assert sorted(all_claims) == sorted(ids)  # every job once, none twice
    seed_engine.dispose()
