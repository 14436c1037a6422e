"""Job dependencies: claim order, inputs from results, blocked on failure, cancel, resume."""

from __future__ import annotations

from control import dag
from control.db import session_scope
from control.models import Job, JobState


def _add(queue, kind="noop", params=None, deps=(), inputs=None, study_id=None):  # noqa: ANN001
    with session_scope(queue.sessions) as s:
        job = Job(kind=kind, params=params or {"seconds": 0}, inputs=inputs, study_id=study_id,
                  max_attempts=1)  # fmt: skip
        s.add(job)
        s.flush()
        dag.add_dependencies(s, job.id, list(deps))
        return job.id


def test_a_dependant_is_claimed_only_after_its_dependency_succeeded(queue):
    a = _add(queue)
    b = _add(queue, deps=[a])
    first = queue.claim("w1")
    assert first.id == a
    assert queue.claim("w2") is None  # b waits although it is queued
    queue.succeed(a, "w1", {"dataset_id": 7})
    assert queue.claim("w2").id == b


def test_inputs_are_filled_from_dependency_results_at_claim(queue):
    a = _add(queue)
    b = _add(queue, kind="analyze_run", params={"n_boot": 100}, deps=[a],
             inputs={"run_id": {"job": a, "path": "out.run"}})  # fmt: skip
    queue.claim("w1")
    queue.succeed(a, "w1", {"out": {"run": 42}})
    job = queue.claim("w1")
    assert job.id == b and job.params == {"n_boot": 100, "run_id": 42}


def test_missing_input_blocks_with_the_producers_reason(queue):
    a = _add(queue)
    b = _add(queue, deps=[a], inputs={"dataset_id": {"job": a, "path": "cells.200/L3"}})
    queue.claim("w1")
    queue.succeed(
        a,
        "w1",
        {"cells": {"200/L3": None}, "reasons": {"cells.200/L3": "cell 200/L3 is short: 150 < 200"}},
    )
    assert queue.claim("w1") is None
    job = queue.get(b)
    assert job.state == JobState.blocked.value and "short: 150 < 200" in job.message


def test_failure_blocks_every_dependant_transitively(queue):
    a = _add(queue)
    b = _add(queue, deps=[a])
    c = _add(queue, deps=[b])
    other = _add(queue)
    queue.claim("w1", job_id=a)
    queue.fail(a, "w1", "boom")
    assert queue.claim("w1").id == other  # the sweep runs first, then the free job is taken
    assert queue.get(b).state == queue.get(c).state == JobState.blocked.value
    assert queue.get(b).message == f"blocked: job {a} failed"
    assert queue.get(c).message == f"blocked: job {b} blocked"


def test_cancelled_dependency_blocks(queue):
    a = _add(queue)
    b = _add(queue, deps=[a])
    queue.cancel(a)
    assert queue.claim("w1") is None
    assert queue.get(b).state == JobState.blocked.value
