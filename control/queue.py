"""The job queue, in the DB: enqueue, claim under a lease, heartbeat, finish, cancel, retry.

Claiming is an optimistic conditional UPDATE (`... WHERE id = :id AND <still claimable>`): the
database applies it atomically, so of two workers racing for a job exactly one sees rowcount 1.
This works the same on SQLite and PostgreSQL without table locks.
"""

from __future__ import annotations

import datetime as dt
from dataclasses import dataclass
from typing import Any

from pydantic import ValidationError
from sqlalchemy import and_, func, or_, select, update
from sqlalchemy.orm import Session, sessionmaker

from control.db import session_scope
from control.job_kinds import JOB_KINDS
from control.models import Dataset, EvalRun, Job, JobState, Policy, utcnow

TABLES = {"datasets": Dataset, "policies": Policy, "eval_runs": EvalRun, "jobs": Job}


class UnknownJobKind(ValueError):
    """The kind has no parameter schema."""


class InvalidReference(ValueError):
    """A param names a row that does not exist (or a name that is taken)."""

    def __init__(self, field: str, message: str) -> None:
        super().__init__(message)
        self.field = field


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


def check_references(s: Session, kind: str, params: dict[str, Any]) -> None:
    """Ids in params must exist; a dataset-creating job's name must be free."""
    schema = JOB_KINDS[kind]
    for field, table in schema.references.items():
        value = params.get(field)
        if value is None:
            continue
        model = TABLES[table]
        if s.get(model, value) is None:
            raise InvalidReference(field, f"{table} has no row with id {value}")
    if schema.creates_dataset:
        name = params["name"]
        if s.scalar(select(Dataset.id).where(Dataset.name == name)) is not None:
            raise InvalidReference("name", f"a dataset named {name!r} already exists")


@dataclass(frozen=True)
class HeartbeatReply:
    cancel_requested: bool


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
        with session_scope(self.sessions) as s:
            check_references(s, kind, clean)
            job = Job(kind=kind, params=clean, max_attempts=self.max_attempts)
            s.add(job)
            s.flush()
            s.refresh(job)
            return job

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

    def count(self, state: str | None = None) -> int:
        with session_scope(self.sessions) as s:
            stmt = select(func.count(Job.id))
            if state:
                stmt = stmt.where(Job.state == state)
            return int(s.scalar(stmt) or 0)

    def cancel(self, job_id: int) -> Job:
        """Queued jobs are cancelled at once; running ones are flagged and stop at their next
        heartbeat; finished jobs are left as they are."""
        now = utcnow()
        with session_scope(self.sessions) as s:
            job = s.get(Job, job_id)
            if job is None:
                raise JobNotFound(f"job {job_id} not found")
            if job.state == JobState.queued.value:
                job.state = JobState.cancelled.value
                job.finished_at = now
                job.message = "cancelled before start"
            elif job.state == JobState.running.value:
                job.cancel_requested = True
            s.flush()
            s.refresh(job)
            return job

    # -- consumers (workers) -----------------------------------------------------------------
    def _claimable(self, now: dt.datetime):  # noqa: ANN202 - SQL expression
        expired = and_(Job.state == JobState.running.value, Job.lease_expires_at < now)
        return or_(Job.state == JobState.queued.value, expired)

    def reap_expired(self) -> int:
        """Fail running jobs whose lease expired and that used all their attempts."""
        now = utcnow()
        with session_scope(self.sessions) as s:
            res = s.execute(
                update(Job)
                .where(
                    Job.state == JobState.running.value,
                    Job.lease_expires_at < now,
                    Job.attempts >= Job.max_attempts,
                )
                .values(
                    state=JobState.failed.value,
                    error="lease expired: the worker died or hung; no attempts left",
                    finished_at=now,
                    lease_owner=None,
                )
                .execution_options(synchronize_session=False)
            )
            return res.rowcount or 0

    def claim(
        self, worker_id: str, kinds: list[str] | None = None, job_id: int | None = None
    ) -> Job | None:
        """Take the oldest claimable job (queued, or running with an expired lease and attempts
        left) and lease it to `worker_id`; `job_id` restricts the claim to that job (the CLI's
        --inline runs). Returns None when there is nothing to do."""
        self.reap_expired()
        for _ in range(20):
            now = utcnow()
            with session_scope(self.sessions) as s:
                stmt = (
                    select(Job.id)
                    .where(self._claimable(now), Job.attempts < Job.max_attempts)
                    .order_by(Job.id)
                    .limit(1)
                )
                if kinds:
                    stmt = stmt.where(Job.kind.in_(kinds))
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
                    return s.get(Job, found)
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
        session's URL); tells the worker whether to stop."""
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
        with session_scope(self.sessions) as s:
            res = s.execute(
                update(Job)
                .where(
                    Job.id == job_id,
                    Job.lease_owner == worker_id,
                    Job.state == JobState.running.value,
                )
                .values(**values)
                .execution_options(synchronize_session=False)
            )
            if res.rowcount != 1:
                raise LeaseLost(f"job {job_id} is no longer leased to {worker_id}")
            cancel = s.scalar(select(Job.cancel_requested).where(Job.id == job_id))
            return HeartbeatReply(cancel_requested=bool(cancel))

    def _finish(self, job_id: int, worker_id: str, **values: Any) -> Job:
        with session_scope(self.sessions) as s:
            job = self._owned(s, job_id, worker_id)
            for key, value in values.items():
                setattr(job, key, value)
            job.finished_at = utcnow()
            job.live = None  # nothing runs any more
            job.lease_owner = None
            job.lease_expires_at = None
            s.flush()
            s.refresh(job)
            return job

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


def format_validation_error(err: ValidationError) -> list[dict[str, Any]]:
    """Pydantic errors as FastAPI-style detail entries that name the field."""
    return [
        {"loc": ["body", "params", *map(str, e["loc"])], "msg": e["msg"], "type": e["type"]}
        for e in err.errors()
    ]
