"""/api/jobs: create, list, get, cancel."""

from __future__ import annotations

from fastapi import APIRouter, HTTPException, Query
from pydantic import ValidationError

from app.deps import QueueDep
from app.schemas import JobCreate, JobList, JobPublic
from control.queue import InvalidReference, JobNotFound, UnknownJobKind, format_validation_error

router = APIRouter(prefix="/api/jobs", tags=["jobs"])
STATE_PATTERN = "^(queued|running|succeeded|failed|cancelled)$"


@router.post("", response_model=JobPublic, status_code=201)
def create_job(body: JobCreate, queue: QueueDep) -> JobPublic:
    try:
        job = queue.enqueue(body.kind, body.params)
    except UnknownJobKind as err:
        raise HTTPException(
            422, [{"loc": ["body", "kind"], "msg": str(err), "type": "value_error"}]
        ) from err
    except ValidationError as err:
        raise HTTPException(422, format_validation_error(err)) from err
    except InvalidReference as err:
        detail = [{"loc": ["body", "params", err.field], "msg": str(err), "type": "value_error"}]
        raise HTTPException(422, detail) from err
    return JobPublic.model_validate(job)


@router.get("", response_model=JobList)
def list_jobs(
    queue: QueueDep,
    state: str | None = Query(default=None, pattern=STATE_PATTERN),
    kind: str | None = None,
    limit: int = Query(default=50, ge=1, le=1000),
    offset: int = Query(default=0, ge=0),
) -> JobList:
    jobs = queue.list(state=state, kind=kind, limit=limit, offset=offset)
    return JobList(jobs=[JobPublic.model_validate(j) for j in jobs], total=queue.count(state))


@router.get("/{job_id}", response_model=JobPublic)
def get_job(job_id: int, queue: QueueDep) -> JobPublic:
    try:
        return JobPublic.model_validate(queue.get(job_id))
    except JobNotFound as err:
        raise HTTPException(404, str(err)) from err


@router.post("/{job_id}/cancel", response_model=JobPublic)
def cancel_job(job_id: int, queue: QueueDep) -> JobPublic:
    try:
        return JobPublic.model_validate(queue.cancel(job_id))
    except JobNotFound as err:
        raise HTTPException(404, str(err)) from err
