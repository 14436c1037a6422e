"""The job queue, in the DB: enqueue, claim under a lease, heartbeat, finish, cancel, retry.

Claiming is a conditional UPDATE (`... WHERE id = :id AND <still claimable>`): the database
applies it atomically, so of two workers racing for a job exactly one sees rowcount 1. On
SQLite (one writer at a time) the candidate is a plain SELECT and a loser tries the next row.
On PostgreSQL the candidate is `SELECT ... FOR UPDATE SKIP LOCKED`: concurrent workers lock
different rows instead of all aiming at the oldest one, so none loses a race and none waits.

Kinds can be kept apart: `claim` takes kinds to include and kinds to exclude, so `app serve`
runs the interactive kinds (control/job_kinds.py) on their own session workers and a batch
worker never takes one. `waiting` says in words why a queued job has not started.

A session's page proves it is still open through `page_seen` (a counter under `live["page"]`
that the worker's heartbeat keeps while it rewrites the rest of `live`); the worker reads it
with `page_state` and ends a session whose page went away (worker/jobs/teleop.py).

Every method is one short transaction, retried with backoff when the DB reports a transient
lock (SQLite's busy timeout ran out under a burst of writers; PostgreSQL's lock timeout, a
deadlock or a serialization failure); a heartbeat that still cannot write gives up quietly (the
next one extends the lease), so a lock never fails a job.
"""

from __future__ import annotations

import datetime as dt
import logging
import time
from collections.abc import Callable, Collection
from dataclasses import dataclass
from typing import Any, TypeVar

from pydantic import ValidationError
from sqlalchemy import and_, func, or_, select, update
from sqlalchemy.exc import OperationalError
from sqlalchemy.orm import Session, sessionmaker

from control import dag
from control.db import session_scope
from control.job_kinds import INTERACTIVE_KINDS, JOB_KINDS
from control.models import Dataset, Episode, EvalRun, EvalTrial, Job, JobState, Policy, utcnow

TABLES = {
    "datasets": Dataset,
    "episodes": Episode,
    "policies": Policy,
    "eval_runs": EvalRun,
    "eval_trials": EvalTrial,
    "jobs": Job,
}
ACTIVE_STATES = (JobState.queued.value, JobState.running.value)
FAILED_KEY = "failed_job"  # a dataset's params carry it once the job that made it failed for good
RETRY_BUDGET_S = 120.0
PAGE_KEY = "page"  # live["page"]: {"beats": n, "closed": n or None}, written by the app only
log = logging.getLogger("control.queue")
T = TypeVar("T")


class UnknownJobKind(ValueError):
    """The kind has no parameter schema."""


class InvalidReference(ValueError):
    """A param names a row that does not exist (or a name that is taken)."""

    def __init__(self, field: str, message: str) -> None:
        super().__init__(message)
        self.field = field


class NameTaken(InvalidReference):
    """A dataset-creating job names a dataset that exists or that a pending job reserved."""


class LeaseLost(RuntimeError):
    """The worker no longer owns the job (its lease expired and someone else took it)."""


class JobNotFound(LookupError):
    pass


def validate_params(kind: str, params: dict[str, Any]) -> dict[str, Any]:
    """Validate params against the kind's schema; raises UnknownJobKind or ValidationError."""
    schema = JOB_KINDS.get(kind)
    if schema is None:
        raise UnknownJobKind(f"unknown job kind {kind!r}; known: {sorted(JOB_KINDS)}")
    return schema.model_validate(params).model_dump(mode="json")


# PostgreSQL SQLSTATEs after which the same transaction, run again, succeeds: serialization
# failure, deadlock detected (one of the two is rolled back), lock timeout
TRANSIENT_SQLSTATES = ("40001", "40P01", "55P03")
NAME_LOCK = 0x636C6162  # the advisory lock that serializes dataset-name reservations ("clab")


def is_transient(err: OperationalError) -> bool:
    """A lock or busy error: the same statement succeeds once the other writer is done."""
    if getattr(err.orig, "sqlstate", None) in TRANSIENT_SQLSTATES:
        return True
    text = str(err.orig).lower()
    return "locked" in text or "busy" in text


def on_postgres(s: Session) -> bool:
    """The session's DB is PostgreSQL (SKIP LOCKED, advisory locks); else SQLite."""
    return s.get_bind().dialect.name == "postgresql"


def retrying(op: Callable[[], T], budget_s: float = RETRY_BUDGET_S) -> T:
    """`op()`, again with exponential backoff (50 ms to 2 s) while the DB reports a transient
    lock and `budget_s` has not run out; other errors and the last lock error propagate."""
    deadline = time.monotonic() + budget_s
    delay = 0.05
    while True:
        try:
            return op()
        except OperationalError as err:
            if not is_transient(err) or time.monotonic() + delay > deadline:
                raise
            log.warning("transient DB lock (%s); retrying in %.2f s", err.orig, delay)
            time.sleep(delay)
            delay = min(delay * 2, 2.0)


def name_key(name: str) -> str:
    """Dataset names are unique regardless of case (surrounding spaces never reach here)."""
    return name.strip().casefold()


def dataset_name_taken(
    s: Session, name: str, except_job: int | None = None, except_dataset: int | None = None
) -> bool:
    """A dataset has this name, or a queued/running job will create one with it (the job or
    dataset being created is not counted against itself). On PostgreSQL the check first takes
    a transaction-scoped advisory lock: two concurrent reservations of one name (which read
    committed would both let pass) run one after the other, as SQLite's write lock makes them."""
    if on_postgres(s):
        s.execute(select(func.pg_advisory_xact_lock(NAME_LOCK)))
    key = name_key(name)
    rows = s.execute(
        select(Dataset.id, Dataset.name).where(func.lower(Dataset.name) == name.lower())
    )
    if any(name_key(n) == key and i != except_dataset for i, n in rows):
        return True
    creating = [k for k, schema in JOB_KINDS.items() if schema.creates_dataset]
    pending = s.execute(
        select(Job.id, Job.params).where(Job.kind.in_(creating), Job.state.in_(ACTIVE_STATES))
    )
    return any(
        jid != except_job and name_key(str((p or {}).get("name", ""))) == key for jid, p in pending
    )


def check_references(
    s: Session, kind: str, params: dict[str, Any], job_id: int | None = None
) -> None:
    """Ids in params must exist; a dataset-creating job's name must be free (of datasets and
    of the names pending jobs reserved). Run it after the job's INSERT: SQLite then holds the
    write lock (PostgreSQL the name lock), so two racing submissions of one name cannot both
    pass."""
    schema = JOB_KINDS[kind]
    for field, table in schema.references.items():
        value = params.get(field)
        if value is None:
            continue
        model = TABLES[table]
        if s.get(model, value) is None:
            raise InvalidReference(field, f"{table} has no row with id {value}")
    if schema.creates_dataset and dataset_name_taken(s, params["name"], except_job=job_id):
        raise NameTaken("name", f"a dataset named {params['name']!r} exists or is being made")


@dataclass(frozen=True)
class HeartbeatReply:
    cancel_requested: bool
    written: bool = True  # False: the DB stayed locked; the lease was not extended this time


def release_failed_datasets(s: Session, job_id: int) -> None:
    """A dataset-creating job that failed for good leaves no half object: its partial dataset
    is marked failed (deletable through the API) and renamed, so the name is free for a new
    submission. Other kinds keep their datasets: a teleop session ends by being cancelled and
    its recorded episodes are the point."""
    job = s.get(Job, job_id)
    if job is None or not getattr(JOB_KINDS.get(job.kind), "creates_dataset", False):
        return
    for ds in s.scalars(select(Dataset).where(Dataset.job_id == job_id)):
        if FAILED_KEY in (ds.params or {}):
            continue
        ds.params = {**(ds.params or {}), FAILED_KEY: job_id, "requested_name": ds.name}
        ds.name = f"{ds.name[:160]} (failed job {job_id})"


class JobQueue:
    """All queue operations; each method is one short transaction."""

    def __init__(
        self,
        sessions: sessionmaker[Session],
        lease_seconds: float = 30.0,
        max_attempts: int = 3,
    ) -> None:
        self.sessions = sessions
        self.lease_seconds = lease_seconds
        self.max_attempts = max_attempts

    # -- producers ---------------------------------------------------------------------------
    def enqueue(self, kind: str, params: dict[str, Any] | None = None) -> Job:
        clean = validate_params(kind, params or {})

        def op() -> Job:
            with session_scope(self.sessions) as s:
                job = Job(kind=kind, params=clean, max_attempts=self.max_attempts)
                s.add(job)
                s.flush()  # the INSERT takes SQLite's write lock before the name check
                check_references(s, kind, clean, job_id=job.id)
                s.refresh(job)
                return job

        return retrying(op)

    def get(self, job_id: int) -> Job:
        with session_scope(self.sessions) as s:
            job = s.get(Job, job_id)
            if job is None:
                raise JobNotFound(f"job {job_id} not found")
            return job

    def list(
        self, state: str | None = None, kind: str | None = None, limit: int = 100, offset: int = 0
    ) -> list[Job]:
        with session_scope(self.sessions) as s:
            stmt = select(Job).order_by(Job.id.desc()).limit(limit).offset(offset)
            if state:
                stmt = stmt.where(Job.state == state)
            if kind:
                stmt = stmt.where(Job.kind == kind)
            return list(s.scalars(stmt))

    def count(self, state: str | None = None, kind: str | None = None) -> int:
        with session_scope(self.sessions) as s:
            stmt = select(func.count(Job.id))
            if state:
                stmt = stmt.where(Job.state == state)
            if kind:
                stmt = stmt.where(Job.kind == kind)
            return int(s.scalar(stmt) or 0)

    def cancel(self, job_id: int) -> Job:
        """Queued jobs are cancelled at once; running ones are flagged and stop at their next
        heartbeat; finished jobs are left as they are."""

        def op() -> Job:
            with session_scope(self.sessions) as s:
                job = s.get(Job, job_id)
                if job is None:
                    raise JobNotFound(f"job {job_id} not found")
                if job.state == JobState.queued.value:
                    job.state = JobState.cancelled.value
                    job.finished_at = utcnow()
                    job.message = "cancelled before start"
                elif job.state == JobState.running.value:
                    job.cancel_requested = True
                s.flush()
                s.refresh(job)
                return job

        return retrying(op)

    # -- consumers (workers) -----------------------------------------------------------------
    def _claimable(self, now: dt.datetime):  # noqa: ANN202 - SQL expression
        expired = and_(Job.state == JobState.running.value, Job.lease_expires_at < now)
        return or_(Job.state == JobState.queued.value, expired)

    def reap_expired(self) -> int:
        """Fail running jobs whose lease expired and that used all their attempts."""
        now = utcnow()
        dead = and_(
            Job.state == JobState.running.value,
            Job.lease_expires_at < now,
            Job.attempts >= Job.max_attempts,
        )

        def op() -> int:
            with session_scope(self.sessions) as s:
                reaped = 0
                for job_id in list(s.scalars(select(Job.id).where(dead))):
                    res = s.execute(
                        update(Job)
                        .where(Job.id == job_id, dead)
                        .values(
                            state=JobState.failed.value,
                            error="lease expired: the worker died or hung; no attempts left",
                            finished_at=now,
                            lease_owner=None,
                        )
                        .execution_options(synchronize_session=False)
                    )
                    if res.rowcount == 1:
                        release_failed_datasets(s, job_id)
                        reaped += 1
                return reaped

        return retrying(op)

    def claim(
        self,
        worker_id: str,
        kinds: Collection[str] | None = None,
        job_id: int | None = None,
        exclude: Collection[str] | None = None,
    ) -> Job | None:
        """Take the oldest claimable job (queued, or running with an expired lease and attempts
        left) of `kinds` (all when None) and not of `exclude`, and lease it to `worker_id`;
        `job_id` restricts the claim to that job (the CLI's --inline runs). Returns None when
        there is nothing to do."""
        self.reap_expired()
        retrying(self._block_dependants)
        return retrying(lambda: self._claim_once(worker_id, kinds, job_id, exclude))

    def _block_dependants(self) -> int:
        with session_scope(self.sessions) as s:
            return dag.block_dependants(s)

    def _claim_once(
        self,
        worker_id: str,
        kinds: Collection[str] | None,
        job_id: int | None,
        exclude: Collection[str] | None = None,
    ) -> Job | None:
        for _ in range(20):
            now = utcnow()
            with session_scope(self.sessions) as s:
                stmt = (
                    select(Job.id)
                    .where(self._claimable(now), Job.attempts < Job.max_attempts, dag.ready())
                    .order_by(Job.id)
                    .limit(1)
                )
                if on_postgres(s):  # lock the candidate; rows other workers hold are skipped
                    stmt = stmt.with_for_update(skip_locked=True, of=Job)
                if kinds is not None:  # an empty collection claims nothing
                    stmt = stmt.where(Job.kind.in_(sorted(kinds)))
                if exclude:
                    stmt = stmt.where(Job.kind.not_in(sorted(exclude)))
                if job_id is not None:
                    stmt = stmt.where(Job.id == job_id)
                found = s.scalar(stmt)
                if found is None:
                    return None
                res = s.execute(
                    update(Job)
                    .where(
                        Job.id == found,
                        self._claimable(now),
                        Job.attempts < Job.max_attempts,
                    )
                    .values(
                        state=JobState.running.value,
                        lease_owner=worker_id,
                        last_worker=worker_id,
                        lease_expires_at=now + dt.timedelta(seconds=self.lease_seconds),
                        attempts=Job.attempts + 1,
                        started_at=now,
                    )
                    .execution_options(synchronize_session=False)
                )
                if res.rowcount == 1:
                    s.flush()
                    job = s.get(Job, found)
                    if not job.inputs:
                        return job
                    params, why = dag.resolve_inputs(s, job)
                    if why is None:
                        job.params = params
                        s.flush()
                        return job
                    job.state, job.message = JobState.blocked.value, f"blocked: {why}"
                    job.finished_at, job.lease_owner, job.lease_expires_at = utcnow(), None, None
                    continue
            # someone else won the race for that row: try the next one
        return None

    def _owned(self, s: Session, job_id: int, worker_id: str) -> Job:
        job = s.get(Job, job_id, with_for_update=True)
        if job is None:
            raise JobNotFound(f"job {job_id} not found")
        if job.lease_owner != worker_id or job.state != JobState.running.value:
            raise LeaseLost(f"job {job_id} is no longer leased to {worker_id}")
        return job

    def heartbeat(
        self,
        job_id: int,
        worker_id: str,
        progress: float | None = None,
        message: str | None = None,
        live: dict[str, Any] | None = None,
    ) -> HeartbeatReply:
        """Extend the lease and record progress (and the job's live state, e.g. a teleop
        session's URL); tells the worker whether to stop. A DB that stays locked for a whole
        lease is reported as `written=False`, never raised: the job goes on."""
        now = utcnow()
        values: dict[str, Any] = {
            "lease_expires_at": now + dt.timedelta(seconds=self.lease_seconds),
            "updated_at": now,
        }
        if progress is not None:
            values["progress"] = min(max(float(progress), 0.0), 1.0)
        if message is not None:
            values["message"] = message[:2000]
        if live is not None:
            values["live"] = live

        def op() -> HeartbeatReply:
            with session_scope(self.sessions) as s:
                res = s.execute(
                    update(Job)
                    .where(
                        Job.id == job_id,
                        Job.lease_owner == worker_id,
                        Job.state == JobState.running.value,
                    )
                    .values(**{k: v for k, v in values.items() if k != "live"})
                    .execution_options(synchronize_session=False)
                )
                if res.rowcount != 1:
                    raise LeaseLost(f"job {job_id} is no longer leased to {worker_id}")
                # the UPDATE holds the row (SQLite: the write lock), so this read-merge-write
                # of `live` cannot lose a page beat written in between
                cancel, old = s.execute(
                    select(Job.cancel_requested, Job.live).where(Job.id == job_id)
                ).one()
                if live is not None:
                    page = (old or {}).get(PAGE_KEY)
                    new = {**live, PAGE_KEY: page} if page is not None else live
                    s.execute(
                        update(Job)
                        .where(Job.id == job_id)
                        .values(live=new)
                        .execution_options(synchronize_session=False)
                    )
                return HeartbeatReply(cancel_requested=bool(cancel))

        try:
            return retrying(op, budget_s=self.lease_seconds)
        except OperationalError as err:
            if not is_transient(err):
                raise
            log.warning("heartbeat of job %s skipped: DB still locked (%s)", job_id, err.orig)
            return HeartbeatReply(cancel_requested=False, written=False)

    # -- session pages ---------------------------------------------------------------------
    def page_seen(self, job_id: int, closing: bool = False) -> Job:
        """A session's page is open (one more beat) or, `closing`, is going away (the close
        names the last beat, so a later beat from another page of the job supersedes it).
        A finished job is returned as it is."""

        def op() -> Job:
            with session_scope(self.sessions) as s:
                res = s.execute(  # first a write: it holds the row before the read below
                    update(Job)
                    .where(Job.id == job_id, Job.state.in_(ACTIVE_STATES))
                    .values(updated_at=utcnow())
                    .execution_options(synchronize_session=False)
                )
                if res.rowcount == 1:
                    live = dict(s.scalar(select(Job.live).where(Job.id == job_id)) or {})
                    beats = int((live.get(PAGE_KEY) or {}).get("beats", 0)) + (not closing)
                    live[PAGE_KEY] = {"beats": beats, "closed": beats if closing else None}
                    s.execute(
                        update(Job)
                        .where(Job.id == job_id)
                        .values(live=live)
                        .execution_options(synchronize_session=False)
                    )
                job = s.get(Job, job_id)
                if job is None:
                    raise JobNotFound(f"job {job_id} not found")
                return job

        return retrying(op)

    def page_state(self, job_id: int) -> dict[str, Any] | None:
        """`live["page"]` of the job: None while no page has ever sent a beat."""

        def op() -> dict[str, Any] | None:
            with session_scope(self.sessions) as s:
                return s.scalar(select(Job.live).where(Job.id == job_id))

        page = (retrying(op, budget_s=self.lease_seconds) or {}).get(PAGE_KEY)
        return dict(page) if isinstance(page, dict) else None

    def waiting(self, jobs: Collection[Job], session_slots: int | None = None) -> dict[int, str]:
        """Why each queued job of `jobs` has not started, in words (job id -> text): an
        interactive one waits for a session slot, a batch one for a worker, one with
        unfinished dependencies for them. One query per group, none without queued jobs."""
        queued = [j for j in jobs if j.state == JobState.queued.value]
        if not queued:
            return {}
        with session_scope(self.sessions) as s:
            running = s.execute(
                select(Job.kind, func.count(Job.id))
                .where(Job.state == JobState.running.value)
                .group_by(Job.kind)
            ).all()
            ready = set(
                s.scalars(select(Job.id).where(Job.id.in_([j.id for j in queued]), dag.ready()))
            )
        sessions = sum(n for kind, n in running if kind in INTERACTIVE_KINDS)
        batch = sum(n for kind, n in running if kind not in INTERACTIVE_KINDS)
        of = f" of {session_slots}" if session_slots else ""
        out: dict[int, str] = {}
        for j in queued:
            if j.id not in ready:
                out[j.id] = "waiting for the jobs it depends on"
            elif j.kind in INTERACTIVE_KINDS:
                out[j.id] = f"waiting for a session slot: {sessions}{of} in use"
            else:
                out[j.id] = f"waiting for a worker: {batch} batch job(s) running"
        return out

    def _finish(self, job_id: int, worker_id: str, **values: Any) -> Job:
        def op() -> Job:
            with session_scope(self.sessions) as s:
                job = self._owned(s, job_id, worker_id)
                for key, value in values.items():
                    setattr(job, key, value)
                job.finished_at = utcnow()
                job.live = None  # nothing runs any more
                job.lease_owner = None
                job.lease_expires_at = None
                if job.state in (JobState.failed.value, JobState.cancelled.value):
                    release_failed_datasets(s, job_id)
                s.flush()
                s.refresh(job)
                return job

        return retrying(op)

    def succeed(self, job_id: int, worker_id: str, result: dict[str, Any] | None = None) -> Job:
        return self._finish(
            job_id,
            worker_id,
            state=JobState.succeeded.value,
            result=result or {},
            progress=1.0,
            message="done",
        )

    def fail(self, job_id: int, worker_id: str, error: str) -> Job:
        return self._finish(job_id, worker_id, state=JobState.failed.value, error=error[:20000])

    def mark_cancelled(self, job_id: int, worker_id: str, result: dict[str, Any] | None = None):
        return self._finish(
            job_id, worker_id, state=JobState.cancelled.value, result=result, message="cancelled"
        )

    def release(self, job_id: int, worker_id: str, reason: str = "worker shut down") -> Job:
        """Give a job back (graceful shutdown): queued again, and the attempt is not counted."""

        def op() -> Job:
            with session_scope(self.sessions) as s:
                job = self._owned(s, job_id, worker_id)
                job.state = JobState.queued.value
                job.lease_owner = None
                job.lease_expires_at = None
                job.attempts = max(job.attempts - 1, 0)
                job.message = f"released: {reason}"
                s.flush()
                s.refresh(job)
                return job

        return retrying(op)


def format_validation_error(err: ValidationError) -> list[dict[str, Any]]:
    """Pydantic errors as FastAPI-style detail entries that name the field."""
    return [
        {"loc": ["body", "params", *map(str, e["loc"])], "msg": e["msg"], "type": e["type"]}
        for e in err.errors()
    ]
